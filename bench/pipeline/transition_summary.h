// Summaries of transition records (ScenarioResult::to_json objects) per method and scenario kind, with
// paired deltas against brute force (the "methods" object of OUT/summary.json, schema_version 2;
// docs/transitions.md documents every field). Works on the JSON records so a resumed run summarises
// records read back from disk exactly like fresh ones.
// Threads: pure functions, no shared state.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace posebench::pipeline {

/// The per-scenario scores (record fields), all "lower is better", and the |Δ| below which a paired
/// difference is a tie: 0.1 cm, 0.01 s (issue 12); 0.001 m for the path, 0.01 for the jerk ratio and
/// 0.1 J for the work (same spirit: below what the scores resolve).
struct ScoreDef {
  const char* name;
  double tie;
};
const std::vector<ScoreDef>& transition_scores();

struct BootstrapCI {
  double mean = 0, lo = 0, hi = 0;
  int n = 0;
};
/// Mean of `deltas` and its percentile bootstrap 95% interval: `resamples` resamples of n with
/// replacement drawn by std::mt19937_64(seed) (index = draw % n), their means sorted, lo = the
/// floor(0.025 B)-th, hi = the (ceil(0.975 B) - 1)-th (0-based). Empty input: NaNs, n = 0.
BootstrapCI bootstrap_mean_ci(const std::vector<double>& deltas, int resamples = 10000, std::uint64_t seed = 12);

/// The "methods" object: {spec: {"exact": bool, "kinds": {kind | "all": {...}}}} for `specs` (in that
/// order; `exact[i]` per spec) over `records`. Deltas pair each record with `reference`'s record of the
/// same scenario_id (both scores finite); without a reference method they are null.
nlohmann::json summarise_methods(const nlohmann::json& records, const std::vector<std::string>& specs,
                                 const std::vector<bool>& exact, const std::vector<std::string>& kinds,
                                 const std::string& reference = "brute", int resamples = 10000,
                                 std::uint64_t seed = 12);

}  // namespace posebench::pipeline
