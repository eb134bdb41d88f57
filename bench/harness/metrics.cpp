#include "bench/harness/metrics.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>

namespace posebench::bench {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Recomputed, deduplicated, sorted distances of query q's returned ids, padded with +inf to k.
// Counts invalid slots into *missing (only the first min(k, n) slots must hold a result).
std::vector<double> returned_distances(const search::MatrixView& base, const float* query,
                                       const std::int64_t* ids, int k, std::int64_t* missing) {
  std::vector<double> out;
  std::vector<std::int64_t> seen;
  out.reserve(k);
  const std::int64_t must_fill = std::min<std::int64_t>(k, base.rows);
  for (int i = 0; i < k; ++i) {
    const std::int64_t id = ids[i];
    if (id < 0 || id >= base.rows) {
      if (i < must_fill && missing) ++*missing;
      continue;
    }
    if (std::find(seen.begin(), seen.end(), id) != seen.end()) {
      if (missing) ++*missing;  // a repeated id is a slot that holds no new neighbour
      continue;
    }
    seen.push_back(id);
    out.push_back(true_distance(base, query, id));
  }
  std::sort(out.begin(), out.end());
  out.resize(k, kInf);
  return out;
}

double threshold(double true_dist) { return search::recall_threshold(true_dist); }

}  // namespace

double true_distance(const search::MatrixView& base, const float* query, std::int64_t id) {
  const float* p = base.row(id);
  double s = 0;
  for (std::int64_t j = 0; j < base.cols; ++j) {
    const double diff = static_cast<double>(p[j]) - static_cast<double>(query[j]);
    s += diff * diff;
  }
  return std::sqrt(s);
}

double tie_tolerant_recall(const std::vector<double>& returned, std::int64_t m, int k, const float* gt_dists,
                           int gt_cols) {
  if (static_cast<std::int64_t>(returned.size()) != m * k)
    throw std::invalid_argument("returned distances must be m * k");
  return search::tie_tolerant_recall(returned.data(), nullptr, m, k, gt_dists, gt_cols);
}

AccuracyMetrics accuracy_metrics(const search::MatrixView& base, const search::MatrixView& queries,
                                 const std::int64_t* ids, const float* reported_dists, int k,
                                 const std::int64_t* gt_ids, const float* gt_dists, int gt_cols) {
  if (k <= 0) throw std::invalid_argument("k must be positive");
  if (k > gt_cols)
    throw std::invalid_argument("k = " + std::to_string(k) + " exceeds the ground truth's " +
                                std::to_string(gt_cols) + " neighbours");
  if (base.cols != queries.cols) throw std::invalid_argument("base and query dimensions differ");
  AccuracyMetrics a;
  const std::int64_t m = queries.rows;
  if (m == 0) return a;
  std::vector<double> all(static_cast<std::size_t>(m * k));
  double ratio_sum = 0;
  std::int64_t nn_hits = 0, exact_hits = 0;
  for (std::int64_t q = 0; q < m; ++q) {
    const float* query = queries.row(q);
    const std::int64_t* qids = ids + q * k;
    const float* gt = gt_dists + q * gt_cols;
    std::vector<double> r = returned_distances(base, query, qids, k, &a.missing_results);
    std::copy(r.begin(), r.end(), all.begin() + q * k);
    if (r[0] <= threshold(gt[0])) ++nn_hits;
    if (qids[0] == gt_ids[q * gt_cols]) ++exact_hits;
    for (int i = 0; i < k; ++i) {
      if (!std::isfinite(r[i])) continue;  // missing: scored by recall and missing_results
      if (gt[i] <= kZeroDistance) {
        ++a.zero_true_pairs;
        continue;
      }
      const double ratio = r[i] / gt[i];
      ratio_sum += ratio;
      a.max_dist_ratio = std::max(a.max_dist_ratio, ratio);
      ++a.ratio_pairs;
    }
    if (reported_dists) {
      for (int i = 0; i < k; ++i) {
        const std::int64_t id = qids[i];
        if (id < 0 || id >= base.rows) continue;
        const double err = std::abs(static_cast<double>(reported_dists[q * k + i]) -
                                    true_distance(base, query, id));
        a.max_reported_dist_error = std::max(a.max_reported_dist_error, std::isnan(err) ? kInf : err);
      }
    }
  }
  a.recall_at_k = tie_tolerant_recall(all, m, k, gt_dists, gt_cols);
  a.recall_at_1 = static_cast<double>(nn_hits) / static_cast<double>(m);
  a.exact_nn_rate = static_cast<double>(exact_hits) / static_cast<double>(m);
  a.mean_dist_ratio = a.ratio_pairs ? ratio_sum / static_cast<double>(a.ratio_pairs) : 1.0;
  if (a.ratio_pairs == 0) a.max_dist_ratio = 1.0;
  return a;
}

std::int64_t guarantee_violations(const search::MatrixView& base, const search::MatrixView& queries,
                                  const std::int64_t* ids, int k, const float* gt_dists, int gt_cols,
                                  double eps, double* worst) {
  if (k > gt_cols) throw std::invalid_argument("k exceeds the ground-truth width");
  std::int64_t violations = 0;
  double worst_ratio = 0;
  for (std::int64_t q = 0; q < queries.rows; ++q) {
    std::vector<double> r = returned_distances(base, queries.row(q), ids + q * k, k, nullptr);
    const float* gt = gt_dists + q * gt_cols;
    bool held = true;
    for (int i = 0; i < std::min<std::int64_t>(k, base.rows); ++i) {
      const double bound = (1.0 + eps) * gt[i] * (1.0 + 1e-5) + 1e-6;
      if (!(r[i] <= bound)) held = false;  // also catches a missing (+inf) neighbour
      if (gt[i] > kZeroDistance && std::isfinite(r[i])) worst_ratio = std::max(worst_ratio, r[i] / gt[i]);
    }
    if (!held) ++violations;
  }
  if (worst) *worst = worst_ratio;
  return violations;
}

double percentile(std::vector<double> values, double p) {
  if (values.empty()) throw std::invalid_argument("percentile of an empty set");
  if (p < 0 || p > 100) throw std::invalid_argument("percentile must be in [0, 100]");
  std::sort(values.begin(), values.end());
  const double pos = p / 100.0 * static_cast<double>(values.size() - 1);
  const std::size_t lo = static_cast<std::size_t>(std::floor(pos));
  const std::size_t hi = std::min(lo + 1, values.size() - 1);
  const double frac = pos - static_cast<double>(lo);
  return values[lo] + (values[hi] - values[lo]) * frac;
}

double mean(const std::vector<double>& values) {
  if (values.empty()) return 0;
  return std::accumulate(values.begin(), values.end(), 0.0) / static_cast<double>(values.size());
}

}  // namespace posebench::bench
