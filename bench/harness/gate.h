// The CI performance gate: compares the figures of a results folder that are stable on a noisy,
// shared machine against a committed baseline, with stated tolerances.
//   speedup_vs_brute  = the record's speedup_vs_brute_interleaved when it has one (config key
//                       interleave_brute: brute and the method timed slice by slice on the same
//                       queries, median over rounds; "interleaved"), else qps_cpu / qps_cpu of `brute`
//                       on the same dataset and query set IN THE SAME RESULTS ("separate": 1-thread
//                       batches, best of repetitions, CPU time of the searching thread). Machine speed
//                       cancels out; interleaving also cancels the load of other tenants, which moves
//                       separately timed ratios by more than the tolerance between runs on a shared VM.
//                       OK if now >= baseline * (1 - speedup_rel_drop); a baseline timed one way
//                       compared with results timed the other way is a regression (not comparable).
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
  double speedup_rel_drop_other_cpu = 0.5;  ///< ... 50% on a CPU the baseline was not recorded on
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
  bool informational = false;  ///< shown, never failing
  std::string label;           ///< an informational row's verdict: "new" (not in the baseline) or "shown"
};

struct GateResult {
  std::vector<GateRow> rows;
  int regressions = 0;
  std::string note;  ///< why some rows are held to other tolerances (a CPU not in the baseline); "" = none
  bool passed() const { return regressions == 0; }
};

/// The gated figures of every record: [{dataset, query_set, entry, spec, method, status, speedup_vs_brute,
/// recall_at_k, mean_dist_ratio, guarantee_held?}]. speedup_vs_brute is null when the results
/// hold no ok `brute` record for that dataset and query set.
nlohmann::json gate_figures(const std::vector<nlohmann::json>& records);

/// A baseline file: {"schema_version", "kind": "gate-baseline", "tolerances", "environments": [machine],
/// "entries": gate_figures(records)}. `machine`: the environment the records were measured on (a run
/// file's "environment"); null = this process's. Throws if a record failed.
nlohmann::json make_baseline(const std::vector<nlohmann::json>& records, const GateTolerances& tol,
                             const nlohmann::json& machine = nullptr);

/// `fresh` with, per entry, the weaker of its figure and `old_baseline`'s (lower speed-up and recall,
/// higher distance ratio; speed-ups only when timed the same way), and both files' environments.
/// Entries only in `old_baseline` are dropped: the fresh run defines what is gated.
nlohmann::json merge_baselines(const nlohmann::json& old_baseline, const nlohmann::json& fresh);

/// Whether `machine` (an environment: cpu_signature and simd) is one the baseline was recorded on.
bool machine_in_baseline(const nlohmann::json& baseline, const nlohmann::json& machine);

/// Compares records with a baseline (tolerances from the baseline file). `machine`: the environment
/// the records were measured on; when the baseline was not recorded on that CPU, our methods'
/// speed-ups are held to speedup_rel_drop_other_cpu and peers' speed-ups are informational (their
/// libraries pick kernels per CPU). null = treat as recorded (strict).
GateResult compare_with_baseline(const nlohmann::json& baseline, const std::vector<nlohmann::json>& records,
                                 const nlohmann::json& machine = nullptr);

/// An aligned text table: entry, metric, baseline, now, tolerance, OK / REGRESSED / new; then a verdict line.
std::string format_gate_table(const GateResult& result);

}  // namespace posebench::bench
