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

#include "bench/pipeline/scores.h"

namespace posebench::pipeline {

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
/// same scenario_id (both scores finite); without a reference method they are null. The scores are
/// `scores`' rows (a win is a difference beyond the row's tie in its better direction).
nlohmann::json summarise_methods(const nlohmann::json& records, const std::vector<std::string>& specs,
                                 const std::vector<bool>& exact, const std::vector<std::string>& kinds,
                                 const std::string& reference = "brute", int resamples = 10000,
                                 std::uint64_t seed = 12, const ScoreTable& scores = transition_scores());

}  // namespace posebench::pipeline
