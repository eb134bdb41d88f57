// `posebench transitions`' run, in process: the options resolved into the pipeline's settings, the
// database and the methods built, the scenarios drawn, each scenario simulated to its hand-off and then
// finished by every method (or its record reused by --resume when the run's fingerprint matches), the
// records, traces and streams stored as they are made (transition_store.h), and the summary document
// written last (summary.json, schema_version 2, docs/transitions.md). Every method is scored against
// brute force on the same hand-off, so brute always runs, first.
// Progress goes to stderr ("[transitions] ..." lines) unless quiet; one summary line per method to stdout.
// Threads: one run at a time per output folder.
#pragma once

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "bench/pipeline/transition_types.h"
#include "datasets_tools/database.h"

namespace posebench::pipeline {

struct TransitionRunOptions {
  std::string dataset = "deepmimic";  ///< the pose database searched (its rows the ragdoll can play: TransitionContext)
  std::vector<std::string> methods;   ///< search specs or rank(r=R); empty: default_transition_methods()
  int scenarios = 200;                ///< drawn from the grid (<= 0: the whole grid)
  std::uint64_t seed = 1;
  std::string out = "RESULTS/transitions";
  int traces = 3;                     ///< traces of N scenarios spread over the kinds (traced_scenarios), plus one
                                      ///< scenario per failure reason no traced scenario showed yet (N > 0)
  bool docking = false;
  double rate = 30.0;                 ///< database frame rate (Hz)
  std::vector<std::string> kinds;     ///< scenario kinds; empty: all, equal shares
  double push_scale = 1.0;
  bool assist = true;
  double external_budget = TransitionConfig{}.external_budget;  ///< × body weight (external.h)
  bool resume = false;
  bool dock_playing = false;
  bool offset_blend = true;
  bool blend_velocity = true;         ///< TransitionConfig::blend_velocity
  bool stepping = true;               ///< TransitionConfig::stepping.enabled (--no-stepping: false)
  int window = 1;
  double rerank_velocity = 0.0;       ///< TransitionConfig::rerank_velocity (s)
  double velocity_weight = 0.0;       ///< > 0: the database (and so the query) gets velocity features
  double keyframe_tau = 0.0;          ///< > 0: a keyframe-reduced database (the seed's data reduction)
  std::optional<double> handoff_dist; ///< unset: the config's default (TransitionConfig::handoff_dist_used)
  double handoff_hz = TransitionConfig{}.handoff_search_hz;
  /// Tunables (tunables.h) as "NAME=VALUE", each with where it came from (an option or a config file),
  /// applied in order after the defaults and before handoff_dist.
  std::vector<std::pair<std::string, std::string>> set;
  /// "in-loop": the method under test answers the hand-off searches, its latency charged in frames;
  /// "shared": brute decides one hand-off every method finishes from (on time).
  std::string handoff = "in-loop";
  int characters = 1;                 ///< characters sharing the per-frame search budget
  double frame_budget_us = 1000.0;    ///< search budget per 60 Hz frame, shared by the characters (µs)
  std::map<std::string, double> latency_us;  ///< fixed latencies by spec (µs); the others are measured
  std::map<std::string, double> latency_file_us;  ///< an earlier run's (--latency-file): used for the specs it has
  /// Run only the scenarios whose index (in the seed's full draw of `scenarios`) % shard_count ==
  /// shard_index; `posebench results merge` puts the shards back together (bench/cli/merge_transitions.h).
  /// The draw, the traced set and each record do not depend on the shard.
  int shard_index = 0, shard_count = 1;
  /// Build the methods, charge (measure) their latencies into OUT/latency.json and stop: one measurement
  /// for every shard of a sharded run to charge (--latency-file), so their records agree.
  bool latency_only = false;
  std::string data_dir;               ///< the resolved mocap data directory
  bool quiet = false;
  nlohmann::json environment;         ///< recorded as summary.json's "environment"
};

/// Which of `scenarios` leave traces for --traces n: the kinds in turn (in the order they first appear),
/// each time the earliest not yet chosen scenario of that kind, until n are chosen; so a run with a fall
/// kind pictures a fall even when the draw puts falls last. Returns one flag per scenario.
std::vector<bool> traced_scenarios(const std::vector<Scenario>& scenarios, int n);

/// A failure reason's kind, for "one trace per failure reason": the text before ':' with each number as '#'
/// and spaces collapsed ("" for none), as the report groups reasons (reports/fig_transitions.py).
std::string failure_kind(const std::string& reason);

/// brute, kdtree, bbd(eps=0.2), decoupled, lsh(w=4): those of them that are registered.
std::vector<std::string> default_transition_methods();
/// The pipeline's settings for these options.
TransitionConfig transition_config(const TransitionRunOptions& o);
/// The database these options search (every clip in the base: the getup clips must be findable).
data::DatabaseSpec transition_database_spec(const TransitionRunOptions& o);
/// Validates the options (unknown kinds or specs, negative or non-finite numbers: std::runtime_error /
/// search::SearchError before any work), runs, and returns the summary document it wrote.
nlohmann::json run_transitions(const TransitionRunOptions& o);

}  // namespace posebench::pipeline
