// The score table: every per-scenario score a transition gets, named once. A row gives the record
// field's name, its unit and label, which direction is better, the |Δ| below which a paired difference
// against brute is a tie, the success threshold (if the score is a success test) and how to read the
// value off a finished ScenarioResult. The records (ScenarioResult::to_json), the success test
// (judge), the summary (transition_summary.h: means and paired deltas), summary.json's "scores" array,
// the CLI's summary lines and the report (reports/load.py reads "scores") all read this table, so adding
// a score is one row here plus its computation.
// Threads: the built-in table is built once (thread-safe) and immutable.
#pragma once

#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "bench/pipeline/transition_types.h"

namespace posebench::pipeline {

enum class Better { lower, higher };

struct ScoreDef {
  std::string name;   ///< the record field, e.g. "settle_residual_cm"
  std::string unit;   ///< "cm", "s", "m", "J", or "" for a ratio
  std::string label;  ///< for figures and tables, without the unit: "settle residual"
  Better better = Better::lower;
  double tie = 0;     ///< |Δ| against brute below which a paired difference is a tie (score units)
  /// The success threshold from the run's settings: a value worse than it, or not finite, fails the
  /// transition. Empty: the score is not a success test.
  std::function<double(const TransitionConfig&)> threshold;
  /// The failure message's name for the score ("settle residual 6.10 cm over 5.00 cm"); empty: label.
  std::string failure_name;
  /// The score of a finished result (NaN where the transition did not get that far).
  std::function<double(const ScenarioResult&)> value;
  /// The summary also gives the largest value (`<name>_max`), where the worst case matters.
  bool summary_max = false;
};
using ScoreTable = std::vector<ScoreDef>;

/// The built-in scores (docs/transitions.md): settle_residual_cm, blend_jump_cm, foot_skate_cm,
/// jerk_ratio, time_to_mocap_s, settle_path_m, penetration_cm, and the external forces' figures
/// external_work_j, external_peak_bw, external_impulse_ns, external_up_impulse_ns,
/// external_oppose_ratio, assist_peak_n. Ties: 0.1 cm, 0.01 s (issue 12); 0.001 m for the path, 0.01
/// for ratios, 0.1 J, 0.1 N·s and 1 N (below what they resolve).
const ScoreTable& transition_scores();

/// The success test: every thresholded score of `table` in table order, then "fell where no fall was
/// expected" and "not back on mocap". Fills res.failures, res.failure_reason (if empty) and res.success.
void judge(const TransitionConfig& config, ScenarioResult& res, const ScoreTable& table = transition_scores());

/// The record of a result: the scenario, the search, the outcome and every score of `table` by name
/// (non-finite values as null). ScenarioResult::to_json() is this with the built-in table.
nlohmann::json record_json(const ScenarioResult& res, const ScoreTable& table);

/// summary.json's "scores": [{name, unit, label, better ("lower" | "higher"), tie, threshold (number,
/// or null when the score is no success test)}], thresholds from `config`.
nlohmann::json scores_json(const TransitionConfig& config, const ScoreTable& table = transition_scores());

/// Trace file content (kind "transition-trace", schema_version 2): joints, phases, every frame's
/// canonical joints rounded to 0.1 mm, and per frame for the body and for the clip it joins ("body",
/// "clip"): root_velocity (m/s, forward difference; null where unknown), root_height and lowest (m).
nlohmann::json trace_json(const ScenarioResult& r, double fps);

}  // namespace posebench::pipeline
