// Shared building blocks of our search methods: input validation, the SIMD squared-distance kernels,
// the bounded top-k selector and the OpenMP batch loop. Every method file uses these instead of its
// own copy, so a fix to (say) NaN handling or tie order lands everywhere at once.
//
// Distances: everything here works on SQUARED Euclidean distances (cheaper, same order); TopK::write
// converts to true distances when results leave the index.
// Threads: all functions are reentrant; TopK is per-query state owned by one thread.
#pragma once

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <limits>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "search/cost.h"
#include "search/index.h"
#include "search/registry.h"
#include "search/simd.h"

namespace posebench::search::detail {

// ---------------------------------------------------------------------------------------------
// Validation (throws SearchError naming the matrix, row and column).

/// Largest |value| build() and search() accept in a d-column matrix. Two rows at +m and -m in every
/// column are 4 m^2 d apart squared, and every squared distance must stay finite in float, or it
/// comes out +inf and the neighbour looks like padding (id -1, +inf). Kept 4x inside FLT_MAX for the
/// trees' pruning slack and the rounding of their bounds. Real features (metres) are far below it.
inline double max_abs_value(std::int64_t d) {
  return std::sqrt(static_cast<double>(std::numeric_limits<float>::max()) /
                   (16.0 * static_cast<double>(std::max<std::int64_t>(d, 1))));
}

/// Throws unless every value of `m` is finite and within max_abs_value(m.cols). `what` names the matrix
/// and the method ("brute: base row", "brute: query").
inline void check_values(MatrixView m, const std::string& what) {
  const float limit = static_cast<float>(max_abs_value(m.cols));
  for (std::int64_t i = 0; i < m.rows; ++i) {
    const float* r = m.row(i);
    for (std::int64_t j = 0; j < m.cols; ++j) {
      if (std::fabs(r[j]) <= limit) continue;  // false for NaN too
      const std::string where = what + " " + std::to_string(i) + ", column " + std::to_string(j) + " is ";
      if (!std::isfinite(r[j]))
        throw SearchError(where + (std::isnan(r[j]) ? "NaN" : "infinite") + "; only finite values can be searched");
      char value[32], lim[32];
      std::snprintf(value, sizeof value, "%g", static_cast<double>(r[j]));
      std::snprintf(lim, sizeof lim, "%.2g", static_cast<double>(limit));
      throw SearchError(where + value + "; magnitudes above " + lim + " would overflow float squared distances (d = " +
                        std::to_string(m.cols) + ")");
    }
  }
}

/// build() precondition: a non-empty n × d matrix with d >= 1, every value finite and within
/// max_abs_value(d). `method` names the index.
inline void validate_base(MatrixView base, const std::string& method) {
  if (base.rows <= 0) throw SearchError(method + ": cannot build over an empty base (0 rows)");
  if (base.cols <= 0) throw SearchError(method + ": base has no columns (d = " + std::to_string(base.cols) + ")");
  if (base.data == nullptr) throw SearchError(method + ": base data pointer is null");
  check_values(base, method + ": base row");
}

/// search() precondition: the index is built, queries have the base's dimension, k >= 1, every value
/// finite and within max_abs_value(d), and the output buffers exist when there is anything to write.
inline void validate_queries(MatrixView q, std::int64_t built_rows, std::int64_t dim, int k,
                             const void* ids, const void* dists, const std::string& method) {
  if (built_rows <= 0) throw SearchError(method + ": search() called before build()");
  if (k <= 0) throw SearchError(method + ": k must be at least 1, got " + std::to_string(k));
  if (q.rows < 0) throw SearchError(method + ": negative query count " + std::to_string(q.rows));
  if (q.rows == 0) return;
  if (q.cols != dim)
    throw SearchError(method + ": query dimension " + std::to_string(q.cols) + " differs from the base's " +
                      std::to_string(dim));
  if (q.data == nullptr || ids == nullptr || dists == nullptr)
    throw SearchError(method + ": null query or output buffer");
  check_values(q, method + ": query");
}

/// Query-parameter map for `method`: names checked against its registered Query parameters (an unknown
/// or build-time name is an error listing the valid ones), missing ones filled with their defaults.
inline ParamMap query_params_with_defaults(const std::string& method, const ParamMap& given) {
  const MethodInfo& info = method_info(method);
  ParamMap out;
  std::string valid;
  for (const auto& p : info.params)
    if (p.kind == ParamInfo::Kind::Query) {
      out[p.name] = p.default_value;
      valid += (valid.empty() ? "" : ", ") + p.name + "=" + p.default_value;
    }
  for (const auto& [k, v] : given) {
    if (!out.count(k))
      throw SearchError("unknown query parameter '" + k + "' for method '" + method +
                        "'; valid query parameters: " + (valid.empty() ? "(none)" : valid));
    out[k] = v;
  }
  return out;
}

/// Casts `params` to the index's own QueryParams type; nullptr yields `defaults`. Parameters made by
/// another index are an error naming `method`.
template <class P>
const P& params_or(const QueryParams* params, const P& defaults, const std::string& method) {
  if (!params) return defaults;
  const auto* p = dynamic_cast<const P*>(params);
  if (!p) throw SearchError(method + ": query parameters were made by another index");
  return *p;
}

/// The "threads" query parameter of every method that batches over OpenMP (ours and the peers'):
/// 0 = the OpenMP default. Its default is the method's QueryParams struct's (the one home of a query
/// default), e.g. threads_param(KdQueryParams{}.threads).
inline ParamInfo threads_param(int default_threads) {
  return ParamInfo{"threads", param_text(default_threads), ParamInfo::Kind::Query,
                   "threads for a batch (0: OpenMP default, i.e. OMP_NUM_THREADS / omp_set_num_threads)"};
}

/// Reads and checks the "threads" value of a filled-in query map; a negative value names `method`.
inline int parse_threads(const ParamMap& p, const std::string& method) {
  const int t = param_int(p, "threads");
  if (t < 0) throw SearchError(method + ": threads must be >= 0 (0 = OpenMP default), got " + std::to_string(t));
  return t;
}

// ---------------------------------------------------------------------------------------------
// Squared Euclidean distance: the kernels of the active SIMD path (search/simd.h: AVX-512, AVX2 or
// scalar, chosen at run time). Any d, no alignment needed. In loops, take simd::kernels() once and call
// through it rather than these per-call wrappers.

inline float l2sq(const float* a, const float* b, std::int64_t d) { return simd::kernels().l2sq(a, b, d); }

/// Squared distances from q to 16 rows (row r at rows + r * stride), into out[16], bit-identical to 16
/// calls of l2sq(q, row, d) (on the same path), so brute force's 16-row scan and every exact method's
/// one-row measurements agree to the bit.
inline void l2sq_rows16(const float* q, const float* rows, std::int64_t stride, std::int64_t d, float* out) {
  simd::kernels().l2sq_rows16(q, rows, stride, d, out);
}

/// Asks for the cache lines of a d-float row ahead of use. Candidate rows (tree leaves, LSH buckets,
/// composite unions) sit at random places in a base larger than L2, so measuring them one after the
/// other waits on one L3/DRAM miss at a time; prefetching a batch first overlaps those misses.
inline void prefetch_row(const float* row, std::int64_t d) {
  const char* p = reinterpret_cast<const char*>(row);
  const char* end = reinterpret_cast<const char*>(row + d);
  for (; p < end; p += 64) __builtin_prefetch(p, 0, 3);  // read, keep in every cache level (x86: T0)
  __builtin_prefetch(end - 1, 0, 3);
}


// ---------------------------------------------------------------------------------------------
// Bounded k-selection.

/// Keeps the k best (smallest squared distance) candidates seen so far in a max-heap, O(log k) per
/// accepted push and one comparison per rejected one. Ties are broken by the smaller id, so the
/// result is deterministic whatever the visiting order. Pushing the same id twice is the caller's
/// bug (composites deduplicate before pushing).
class TopK {
 public:
  explicit TopK(int k) : k_(k) { heap_.reserve(static_cast<std::size_t>(k)); }

  /// Squared distance a candidate must beat to enter; +inf until k candidates are held.
  float worst() const { return full() ? heap_.front().first : kNoDistance; }
  bool full() const { return static_cast<int>(heap_.size()) == k_; }
  int size() const { return static_cast<int>(heap_.size()); }
  int capacity() const { return k_; }

  void push(float d2, std::int64_t id) {
    if (!full()) {
      heap_.emplace_back(d2, id);
      std::push_heap(heap_.begin(), heap_.end());
    } else if (Entry{d2, id} < heap_.front()) {
      std::pop_heap(heap_.begin(), heap_.end());
      heap_.back() = {d2, id};
      std::push_heap(heap_.begin(), heap_.end());
    }
  }

  void clear() { heap_.clear(); }

  /// Ascending (d2, id) pairs; leaves the selector empty.
  std::vector<std::pair<float, std::int64_t>> take_sorted() {
    std::sort_heap(heap_.begin(), heap_.end());
    return std::move(heap_);
  }

  /// Writes k ids and TRUE distances (sqrt of the held squared ones) ascending, padding with
  /// kNoId / kNoDistance. Leaves the selector empty.
  void write(std::int64_t* ids, float* dists) {
    std::sort_heap(heap_.begin(), heap_.end());
    int i = 0;
    for (; i < static_cast<int>(heap_.size()); ++i) {
      ids[i] = heap_[i].second;
      dists[i] = std::sqrt(heap_[i].first);
    }
    for (; i < k_; ++i) {
      ids[i] = kNoId;
      dists[i] = kNoDistance;
    }
    heap_.clear();
  }

 private:
  using Entry = std::pair<float, std::int64_t>;
  int k_;
  std::vector<Entry> heap_;
};

/// Exact squared distances of candidate ids (distinct) to q, offered to `top`: prefetched in chunks of
/// 16 rows, then measured. Counts one distance evaluation per candidate in stats.
template <class Id>
void rerank(const float* q, MatrixView base, const Id* cand, std::size_t count, TopK& top, SearchStats& stats) {
  constexpr std::size_t kAhead = 16;
  const simd::Kernels& kern = simd::kernels();
  for (std::size_t i = 0; i < std::min(count, kAhead); ++i) prefetch_row(base.row(cand[i]), base.cols);
  for (std::size_t i = 0; i < count; ++i) {
    if (i + kAhead < count) prefetch_row(base.row(cand[i + kAhead]), base.cols);
    top.push(kern.l2sq(q, base.row(cand[i]), base.cols), static_cast<std::int64_t>(cand[i]));
  }
  if (stats.trace) {
    stats.trace->touch(cand, count * sizeof(Id));
    for (std::size_t i = 0; i < count; ++i) stats.trace->touch(base.row(cand[i]), sizeof(float) * base.cols);
  }
  stats.dist_evals += count;
}

// ---------------------------------------------------------------------------------------------
// Batch loop.

/// Threads a batch search would use: `requested` > 0 wins, else OpenMP's default (OMP_NUM_THREADS /
/// omp_set_num_threads), never more than there are queries.
inline int batch_threads(std::int64_t m, int requested) {
  const int t = requested > 0 ? requested : omp_get_max_threads();
  return static_cast<int>(std::max<std::int64_t>(1, std::min<std::int64_t>(t, m)));
}

/// Runs per_query(q, local_stats) for q in [0, m) over `threads` OpenMP threads (1: inline, no
/// parallel region, so single-query latency carries no fork/join cost), then adds the per-thread
/// stats into *stats. An exception from any query is rethrown on the calling thread. stats->trace
/// (the cost pass) is handed to the queries only on one thread: a trace belongs to one thread.
template <class F>
void for_each_query(std::int64_t m, int threads, SearchStats* stats, F&& per_query) {
  if (m <= 0) return;
  const int t = batch_threads(m, threads);
  if (t == 1) {
    SearchStats local;
    if (stats) local.trace = stats->trace;
    for (std::int64_t q = 0; q < m; ++q) per_query(q, local);
    if (stats) *stats += local;
    return;
  }
  std::exception_ptr error;
  std::mutex mu;
#pragma omp parallel num_threads(t)
  {
    SearchStats local;
#pragma omp for schedule(dynamic, 16)
    for (std::int64_t q = 0; q < m; ++q) {
      try {
        per_query(q, local);
      } catch (...) {
        std::lock_guard<std::mutex> lock(mu);
        if (!error) error = std::current_exception();
      }
    }
    std::lock_guard<std::mutex> lock(mu);
    if (stats) *stats += local;
  }
  if (error) std::rethrow_exception(error);
}

/// Capacity-based byte count of a vector, for memory_bytes().
template <class T>
std::size_t bytes_of(const std::vector<T>& v) {
  return v.capacity() * sizeof(T);
}

}  // namespace posebench::search::detail
