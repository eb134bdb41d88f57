// The CI performance gate: compares the figures of a results folder that are stable on a noisy,
// shared machine against a committed baseline, with stated tolerances.
//   speedup_vs_brute  = qps_cpu / qps_cpu of `brute` on the same dataset and query set IN THE SAME
//                       RESULTS (1-thread batches, best of repetitions, CPU time of the searching
//                       thread; qps when a record has no qps_cpu): machine speed cancels out, and CPU
//                       time leaves out time spent descheduled by other processes.
//                       OK if now >= baseline * (1 - speedup_rel_drop).
//   recall_at_k       OK if now >= baseline - recall_abs_drop.
//   mean_dist_ratio   OK if now <= baseline + dist_ratio_abs_rise.
//   guarantee         OK if held now whenever it held in the baseline (methods whose traits bound
//                     their distances; older files call it bbd_guarantee_held).
//   status            a failed (or missing) record is a regression.
// Records are matched by (dataset, query_set, entry), entry = the spec as the config wrote it plus the
// query point ("bbd [eps=0.2]"); results absent from the baseline are listed as "new" and do not fail
// the gate.
// Threads: pure functions.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace posebench::bench {

struct GateTolerances {
  double speedup_rel_drop = 0.35;    ///< speed-up over brute may drop by at most 35%
  double recall_abs_drop = 0.01;     ///< recall@k may drop by at most 0.01
  double dist_ratio_abs_rise = 0.01; ///< mean distance ratio may rise by at most 0.01
  nlohmann::json to_json() const;
  static GateTolerances from_json(const nlohmann::json& j);
};

struct GateRow {
  std::string entry;      ///< "dataset/query_set spec"
  std::string metric;
  std::string baseline;   ///< formatted
  std::string now;
  std::string tolerance;
  bool ok = true;
  bool informational = false;  ///< "new" rows: shown, never failing
};

struct GateResult {
  std::vector<GateRow> rows;
  int regressions = 0;
  bool passed() const { return regressions == 0; }
};

/// The gated figures of every record: [{dataset, query_set, entry, spec, method, status, speedup_vs_brute,
/// recall_at_k, mean_dist_ratio, guarantee_held?}]. speedup_vs_brute is null when the results
/// hold no ok `brute` record for that dataset and query set.
nlohmann::json gate_figures(const std::vector<nlohmann::json>& records);

/// A baseline file: {"schema_version": 1, "kind": "gate-baseline", "tolerances", "environment",
/// "created_utc", "entries": gate_figures(records)}. Throws if a record failed.
nlohmann::json make_baseline(const std::vector<nlohmann::json>& records, const GateTolerances& tol);

/// Compares records with a baseline (tolerances from the baseline file).
GateResult compare_with_baseline(const nlohmann::json& baseline, const std::vector<nlohmann::json>& records);

/// An aligned text table: entry, metric, baseline, now, tolerance, OK / REGRESSED / new; then a verdict line.
std::string format_gate_table(const GateResult& result);

}  // namespace posebench::bench
