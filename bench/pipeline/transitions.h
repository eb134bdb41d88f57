// Mocap -> simulation -> mocap transitions (the seed talk's hybrid system) and their scores, per search
// method: the driver. Depends only on the search interface (search/index.h, any registry spec, or the
// pipeline's own rank(r=R) and ratio(eps=E) ladders in rank_method.h) and the pose database (datasets_tools/database.h).
//
// A transition's data goes through these rooms, in order (docs/transitions.md, "Where things live"):
//   transition_types.h    the data: settings, scenarios, methods under test, the hand-off, results
//   scenarios.h           the scenario kinds and the seeded draw
//   transition_context.h  what every step reads: searched rows, character, joint map, clips
//   handoff.h             impact -> hand-off (shared by every method)
//   settle_blend.h        per method: settle toward the matched frame, blend into placed mocap
//   scores.h              the score table, the success test, records and traces as JSON
//   transition_summary.h  per-method summaries and paired deltas against brute
//   transition_store.h    the output folder (records, traces, streams, summary.json)
//   transition_run.h      the run loop `posebench transitions` calls
// Per method (finish): the ragdoll's 16 canonical joint positions (and velocities, if the database has
// them) go through data::pose_features, the database's own feature function, and the method finds the
// nearest frame (k = 1), timed over latency_repeats; then settle, blend and the success test.
// Determinism: scenarios come from a seed (std::mt19937_64); the simulation reads no clock; only the
// latency fields vary between runs.
// Threads: a TransitionRunner is not thread-safe (its clip cache); indexes are used const.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "bench/pipeline/handoff.h"
#include "bench/pipeline/scenarios.h"
#include "bench/pipeline/scores.h"
#include "bench/pipeline/settle_blend.h"
#include "bench/pipeline/transition_context.h"
#include "bench/pipeline/transition_types.h"

namespace posebench::pipeline {

class TransitionRunner {
 public:
  using Handoff = pipeline::Handoff;
  /// `db`: a pose database (kept by reference; must outlive the runner); see TransitionContext.
  TransitionRunner(const data::PoseDatabase& db, const std::string& data_dir, TransitionConfig config = {});

  const TransitionContext& context() const { return *ctx_; }
  const TransitionConfig& config() const { return ctx_->config; }
  const data::deepmimic::Character& character() const { return ctx_->character; }
  /// The rows searched: n × (window · d) float32, row-major.
  search::MatrixView rows() const { return ctx_->searched(); }
  /// Width of a searched row / query (window · feature_dim()) and of one pose's features.
  int dim() const { return ctx_->dim; }
  int feature_dim() const { return ctx_->feat_dim; }
  std::int64_t row_count() const { return ctx_->row_count(); }
  double body_mass() const { return ctx_->body_mass(); }
  std::vector<int> row_clips() const { return ctx_->row_clips(); }
  std::vector<double> row_times_s() const { return ctx_->row_times_s(); }
  std::pair<int, int> row_source(std::int64_t row) const { return ctx_->row_source(row); }
  const std::string& clip_path(int clip) const { return ctx_->clip_paths[static_cast<std::size_t>(clip)]; }

  /// Builds `spec` over rows(): a registry spec, rank(r=R) or ratio(eps=E) (rank_method.h). Unknown specs throw
  /// search::SearchError before any work.
  MethodUnderTest make_method(const std::string& spec) const;
  Handoff simulate_to_handoff(const Scenario& s, const HandoffSearch& search = {}) const {
    return pipeline::simulate_to_handoff(*ctx_, s, search);
  }
  /// `m` answering the hand-off searches (the distance to the frame it returns), `delay_frames` late.
  /// `m` must outlive the result.
  HandoffSearch in_loop_search(const MethodUnderTest& m, int delay_frames) const;
  Handoff handoff_from_mocap(const std::string& clip, double time) const {
    return pipeline::handoff_from_mocap(*ctx_, clip, time);
  }
  /// Method `m` from hand-off `h`: search, settle, blend, success test.
  ScenarioResult finish(const Scenario& s, const Handoff& h, const MethodUnderTest& m) const;

 private:
  std::unique_ptr<TransitionContext> ctx_;
};

}  // namespace posebench::pipeline
