// Tie-tolerant recall@k, the one definition every C++ caller uses (harness metrics, micro-benchmarks,
// recall-floor tests); reports/metrics.py mirrors it with the same tolerances.
//
// A returned neighbour counts when its id is a real row (>= 0) and its TRUE distance is at most
// d_k * (1 + kRecallRelTol) + kRecallAbsTol, d_k being the true k-th distance: every point tied with the
// k-th is a correct answer, and the slack absorbs float rounding (the absolute part matches exact
// duplicates at distance 0). When the base holds fewer than k points the true distances past n are
// +inf: those slots are not counted, and d_k is the last finite true distance.
// Shapes: `dists` and `ids` m × k, `true_dists` m × true_cols (true_cols >= k), row-major, ascending.
// Threads: a pure function.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>

namespace posebench::search {

inline constexpr double kRecallRelTol = 1e-4;
inline constexpr double kRecallAbsTol = 1e-6;  // metres

/// The largest distance that still counts as a hit against true k-th distance `kth`.
inline double recall_threshold(double kth) { return kth * (1.0 + kRecallRelTol) + kRecallAbsTol; }

/// Mean over queries of hits / counted slots (1 for a query with no finite true distance). `ids` may be
/// nullptr when missing results already carry +inf distances.
template <class D, class T>
double tie_tolerant_recall(const D* dists, const std::int64_t* ids, std::int64_t m, int k, const T* true_dists,
                           int true_cols) {
  if (k > true_cols) throw std::invalid_argument("k exceeds the ground-truth width");
  if (m == 0) return 0;
  double sum = 0;
  for (std::int64_t q = 0; q < m; ++q) {
    const T* truth = true_dists + q * true_cols;
    int counted = 0;
    while (counted < k && std::isfinite(static_cast<double>(truth[counted]))) ++counted;
    if (counted == 0) {
      sum += 1.0;
      continue;
    }
    const double thr = recall_threshold(static_cast<double>(truth[counted - 1]));
    int hits = 0;
    for (int i = 0; i < k; ++i) {
      const std::int64_t s = q * k + i;
      if ((ids == nullptr || ids[s] >= 0) && static_cast<double>(dists[s]) <= thr) ++hits;
    }
    sum += static_cast<double>(std::min(hits, counted)) / counted;
  }
  return sum / static_cast<double>(m);
}

}  // namespace posebench::search
