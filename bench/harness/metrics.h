// Accuracy and timing metrics of one query sweep, computed from raw results (the ids a method
// returned, per-query latencies) against exact ground truth, as ann-benchmarks does.
//
// Shapes: `ids` m × k (int64, -1 = no result), `gt_dists` m × g true distances ascending (g >= k;
//         query sets store g = 100), `base` n × d, `queries` m × d, all row-major.
// Distances: TRUE Euclidean distances. The metrics never trust the distances a method reports: they
//         recompute the distance from each returned id to its query (double precision), so a method
//         that reports squared or stale distances is scored on what it actually returned. The reported
//         distances are compared to the recomputed ones (max_reported_dist_error).
// Tolerance: recall@k is search/recall.h's tie-tolerant recall (one definition, one tolerance).
// Threads: pure functions.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "search/index.h"
#include "search/recall.h"

namespace posebench::bench {

using search::kRecallAbsTol;
using search::kRecallRelTol;

/// Distances below this (metres) count as zero: a distance ratio against a zero true distance is
/// undefined, so such pairs are left out of the ratio (they are still scored by recall).
constexpr double kZeroDistance = 1e-9;

struct AccuracyMetrics {
  double recall_at_1 = 0;       ///< tie-tolerant recall with k = 1 (first returned vs true nearest distance)
  double recall_at_k = 0;       ///< mean over queries of |{returned within d_k tolerance}| / k, ids deduplicated
  double exact_nn_rate = 0;     ///< fraction of queries whose first returned id IS the stored true nearest id
  double mean_dist_ratio = 0;   ///< mean over (query, i) of returned i-th / true i-th distance (true > 0)
  double max_dist_ratio = 0;    ///< max of the same ratios
  std::int64_t ratio_pairs = 0;       ///< pairs that entered the ratio
  std::int64_t zero_true_pairs = 0;   ///< pairs left out because the true i-th distance is zero
  std::int64_t missing_results = 0;   ///< returned slots holding -1 (or an out-of-range id) while k <= n
  double max_reported_dist_error = 0; ///< max |reported - recomputed| distance over valid results
};

/// Recomputes the true distance from `query` (d floats) to base row `id` in double precision.
double true_distance(const search::MatrixView& base, const float* query, std::int64_t id);

/// All accuracy metrics of one sweep. `reported_dists` may be nullptr (then max_reported_dist_error = 0).
/// Throws std::invalid_argument when shapes disagree (k > g, m mismatch).
AccuracyMetrics accuracy_metrics(const search::MatrixView& base, const search::MatrixView& queries,
                                 const std::int64_t* ids, const float* reported_dists, int k,
                                 const std::int64_t* gt_ids, const float* gt_dists, int gt_cols);

/// Tie-tolerant recall@k from distances alone: `returned` m × k recomputed distances (+inf for missing,
/// duplicates already removed by the caller), `gt_dists` m × gt_cols. Exposed for tests.
double tie_tolerant_recall(const std::vector<double>& returned, std::int64_t m, int k,
                           const float* gt_dists, int gt_cols);

/// (1+eps) guarantee of approximate k-NN (Arya et al.): for every query and every i < k, the sorted
/// recomputed i-th returned distance <= (1 + eps) * true i-th distance (small float slack: 1e-5 relative
/// + 1e-6 absolute). Returns the number of violating queries (0 = held); `worst` gets the largest
/// returned/true ratio seen over pairs with a non-zero true distance.
std::int64_t guarantee_violations(const search::MatrixView& base, const search::MatrixView& queries,
                                  const std::int64_t* ids, int k, const float* gt_dists, int gt_cols,
                                  double eps, double* worst = nullptr);

/// Percentile p in [0, 100] with linear interpolation between order statistics (numpy's default):
/// position p/100 * (n - 1) in the sorted values. Throws std::invalid_argument on an empty input.
double percentile(std::vector<double> values, double p);

double mean(const std::vector<double>& values);

}  // namespace posebench::bench
