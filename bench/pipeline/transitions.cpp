#include "bench/pipeline/transitions.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>

#include "bench/pipeline/rank_method.h"
#include "search/registry.h"

namespace posebench::pipeline {

namespace {

constexpr int kRerankCandidates = 16;  // the k: enough near poses to hold a better-moving one

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The result's fields every method shares: the scenario and the hand-off.
ScenarioResult start_result(const Scenario& s, const Handoff& h, const MethodUnderTest& m) {
  ScenarioResult res;
  res.method = m.spec;
  res.scenario = s;
  res.trace = h.trace;
  res.fell = h.fell;
  res.rest_detected = h.rest_detected;
  res.fall_time_s = h.fall_time;
  res.fall_reason = h.fall_reason;
  res.steps = h.steps;
  res.first_step_s = h.first_step_s;
  res.step_error_max_m = h.step_error_max_m;
  res.external = h.external;
  res.hit_impulse = h.hit_impulse;
  res.time_to_search_s = h.time_since_impact;
  res.handoff_reason = h.reason;
  res.handoff_exact_dist = h.exact_dist;
  res.handoff_delay_frames = h.delay_frames;
  return res;
}

void record_penetration(ScenarioResult& res, const Penetration& pen) {
  res.penetration_all_cm = std::max(0.0, -100.0 * std::min(pen.lowest, pen.lowest_sim));
  res.penetration_cm = std::max(0.0, -100.0 * pen.lowest_sim);
}

// rerank_velocity: of the k candidates (ids, dists), the one of least dist + W · |root-velocity mismatch|
// against the ragdoll's at the hand-off; res gets that mismatch and whether another than the nearest won.
int rerank_by_velocity(const TransitionContext& ctx, const Handoff& h, const std::int64_t* ids, const float* dists, int k,
                       ScenarioResult& res) {
  Ragdoll r(ctx.character, ctx.config.ragdoll);
  r.set_link_states(h.state);
  const Eigen::Vector3d v = ragdoll_root_velocity(ctx, r);
  int best = -1;
  double best_score = 0, best_mismatch = NAN;
  for (int i = 0; i < k; ++i) {
    if (ids[i] < 0) continue;
    const auto [clip, frame] = ctx.row_source(ids[i]);
    const ClipPlayer& player = ctx.player(ctx.clip_paths[static_cast<std::size_t>(clip)]);
    const double mismatch = (clip_root_velocity(ctx, player, frame) - v).norm();
    const double score = dists[i] + ctx.config.rerank_velocity * mismatch;
    if (best < 0 || score < best_score) best = i, best_score = score, best_mismatch = mismatch;
  }
  res.root_velocity_mismatch_mps = best_mismatch;
  res.reranked = best > 0;
  return std::max(best, 0);
}

// The method's timed search (k = 1, or 16 to re-rank; latency_repeats times) and the frame it found. False:
// no answer. The re-rank itself is not timed (a game keeps each frame's root velocity beside its features).
bool search_match(const TransitionContext& ctx, const Handoff& h, const MethodUnderTest& m, ScenarioResult& res) {
  const search::MatrixView q{h.query.data(), 1, ctx.dim};
  const bool rerank = ctx.config.rerank_velocity > 0 && !is_ladder_spec(m.spec);
  const int k = rerank ? static_cast<int>(std::min<std::int64_t>(kRerankCandidates, ctx.row_count())) : 1;
  std::vector<std::int64_t> ids(static_cast<std::size_t>(k), -1);
  std::vector<float> dists(static_cast<std::size_t>(k), 0.0f);
  const int reps = std::max(1, ctx.config.latency_repeats);
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < reps; ++i) m.index->search(q, k, ids.data(), dists.data(), m.params.get(), nullptr);
  res.search_s = seconds_since(t0);
  res.latency_us = 1e6 * res.search_s / reps;
  const int pick = rerank ? rerank_by_velocity(ctx, h, ids.data(), dists.data(), k, res) : 0;
  const std::int64_t id = ids[static_cast<std::size_t>(pick)];
  const float dist = dists[static_cast<std::size_t>(pick)];
  if (id < 0) {
    res.failure_reason = "search returned no result (the method found no candidate)";
    res.failures.push_back(res.failure_reason);
    return false;
  }
  res.match_dist = dist;
  res.match_ratio = (dist + 1e-6) / (h.exact_dist + 1e-6);
  const auto [clip, frame] = ctx.row_source(id);
  res.matched_clip = ctx.clip_paths[static_cast<std::size_t>(clip)];
  res.matched_frame = frame;
  return true;
}

}  // namespace

TransitionRunner::TransitionRunner(const data::PoseDatabase& db, const std::string& data_dir, TransitionConfig config)
    : ctx_(std::make_unique<TransitionContext>(db, data_dir, config)) {}

MethodUnderTest TransitionRunner::make_method(const std::string& spec) const {
  MethodUnderTest m;
  m.spec = spec;
  if (is_ratio_spec(spec)) {
    const double eps = parse_ratio_spec(spec);
    m.index = RankIndex::ratio(eps, row_clips(), row_times_s());
    m.exact = eps == 0;
  } else if (is_rank_spec(spec)) {
    const int r = parse_rank_spec(spec);
    m.index = std::make_unique<RankIndex>(r, row_clips(), row_times_s());
    m.exact = r == 1;
  } else {
    const search::ParsedSpec parsed = search::parse_spec(spec);
    m.exact = search::is_exact(parsed);
    m.index = search::make_index(spec);
  }
  const auto t0 = std::chrono::steady_clock::now();
  m.index->build(rows());
  m.build_s = seconds_since(t0);
  if (!is_ladder_spec(spec)) m.params = m.index->make_query_params(search::parse_spec(spec).query);
  return m;
}

HandoffSearch TransitionRunner::in_loop_search(const MethodUnderTest& m, int delay_frames) const {
  const TransitionContext* ctx = ctx_.get();
  HandoffSearch s;
  s.delay_frames = delay_frames;
  s.distance = [ctx, &m](const std::vector<float>& q) {
    std::int64_t id = -1;
    float dist = 0;
    m.index->search(search::MatrixView{q.data(), 1, ctx->dim}, 1, &id, &dist, m.params.get(), nullptr);
    return row_distance(*ctx, q, id);
  };
  return s;
}

ScenarioResult TransitionRunner::finish(const Scenario& s, const Handoff& h, const MethodUnderTest& m) const {
  const TransitionContext& ctx = *ctx_;
  ScenarioResult res = start_result(s, h, m);
  res.body_weight_n = ctx.body_mass() * std::abs(ctx.config.ragdoll.gravity);
  Penetration pen{h.penetration, h.sim_penetration};
  if (!h.failure.empty()) {
    res.failure_reason = h.failure;
    res.failures.push_back(h.failure);
    record_penetration(res, pen);
    return res;
  }
  if (!search_match(ctx, h, m, res)) return res;
  Match match = load_match(ctx, res);
  const std::clock_t cpu0 = std::clock();
  Ragdoll r(ctx.character, ctx.config.ragdoll);
  r.set_link_states(h.state);
  const bool settled_ok = settle(ctx, r, match, res, pen);
  if (settled_ok) {
    const double blend_s = blend_into_mocap(ctx, r, match, res, pen);
    res.time_to_mocap_s = h.time_since_impact + res.sim_seconds + blend_s;
  }
  record_penetration(res, pen);
  res.cpu_s = static_cast<double>(std::clock() - cpu0) / CLOCKS_PER_SEC;
  if (settled_ok) judge(ctx.config, res);
  else res.failures.push_back(res.failure_reason);
  return res;
}

}  // namespace posebench::pipeline
