// Shared building blocks of our search methods: input validation, the SIMD squared-distance kernel,
// the bounded top-k selector and the OpenMP batch loop. Every method file uses these instead of its
// own copy, so a fix to (say) NaN handling or tie order lands everywhere at once.
//
// Distances: everything here works on SQUARED Euclidean distances (cheaper, same order); TopK::write
// converts to true distances when results leave the index.
// Threads: all functions are reentrant; TopK is per-query state owned by one thread.
#pragma once

#include <immintrin.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <exception>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "search/index.h"
#include "search/registry.h"

namespace posebench::search::detail {

// ---------------------------------------------------------------------------------------------
// Validation (throws SearchError naming the matrix, row and column).

/// Throws unless every value of `m` is finite. `what` names the matrix ("base", "query").
inline void check_finite(MatrixView m, const std::string& what) {
  for (std::int64_t i = 0; i < m.rows; ++i) {
    const float* r = m.row(i);
    for (std::int64_t j = 0; j < m.cols; ++j)
      if (!std::isfinite(r[j]))
        throw SearchError(what + " " + std::to_string(i) + ", column " + std::to_string(j) + " is " +
                          (std::isnan(r[j]) ? "NaN" : "infinite") + "; only finite values can be searched");
  }
}

/// build() precondition: a non-empty, finite n × d matrix with d >= 1. `method` names the index.
inline void validate_base(MatrixView base, const std::string& method) {
  if (base.rows <= 0) throw SearchError(method + ": cannot build over an empty base (0 rows)");
  if (base.cols <= 0) throw SearchError(method + ": base has no columns (d = " + std::to_string(base.cols) + ")");
  if (base.data == nullptr) throw SearchError(method + ": base data pointer is null");
  check_finite(base, method + ": base row");
}

/// search() precondition: the index is built, queries have the base's dimension, k >= 1, all finite,
/// and the output buffers exist when there is anything to write.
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
  check_finite(q, method + ": query");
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

// ---------------------------------------------------------------------------------------------
// Squared Euclidean distance. AVX-512 with a masked tail when compiled with -march=native on this
// machine (avx512f), AVX2+FMA otherwise, scalar as the portable fallback. Any d, no alignment needed.

#if defined(__AVX512F__)
/// Horizontal sum of 16 floats, in exactly the order l2sq_rows16's transpose-reduce uses (pairs within
/// each 128-bit lane, then the lanes as (L0+L1)+(L2+L3)), so l2sq and l2sq_rows16 return bit-identical
/// values and every exact method reports the same distances as brute force. (Built from permutes and
/// masked shuffles: GCC 12's _mm512_reduce_add_ps and unmasked shuffles trip -Wmaybe-uninitialized.)
inline float hsum512(__m512 v) {
  const __m512 t = _mm512_add_ps(v, _mm512_maskz_permute_ps(0xFFFF, v, _MM_SHUFFLE(1, 0, 3, 2)));
  const __m512 u = _mm512_add_ps(t, _mm512_maskz_permute_ps(0xFFFF, t, _MM_SHUFFLE(2, 3, 0, 1)));
  const __m512 w = _mm512_add_ps(u, _mm512_maskz_shuffle_f32x4(0xFFFF, u, u, _MM_SHUFFLE(2, 3, 0, 1)));
  const __m512 z = _mm512_add_ps(w, _mm512_maskz_shuffle_f32x4(0xFFFF, w, w, _MM_SHUFFLE(1, 0, 3, 2)));
  return _mm_cvtss_f32(_mm512_maskz_extractf32x4_ps(0xF, z, 0));
}
#endif

inline float l2sq(const float* a, const float* b, std::int64_t d) {
#if defined(__AVX512F__)
  // One accumulator, chunks in column order, (b - a)^2: the same operations per lane as l2sq_rows16.
  __m512 acc = _mm512_setzero_ps();
  std::int64_t j = 0;
  for (; j + 16 <= d; j += 16) {
    const __m512 x = _mm512_sub_ps(_mm512_loadu_ps(b + j), _mm512_loadu_ps(a + j));
    acc = _mm512_fmadd_ps(x, x, acc);
  }
  if (j < d) {
    const __mmask16 m = static_cast<__mmask16>((1u << (d - j)) - 1u);
    const __m512 x = _mm512_sub_ps(_mm512_maskz_loadu_ps(m, b + j), _mm512_maskz_loadu_ps(m, a + j));
    acc = _mm512_fmadd_ps(x, x, acc);
  }
  return hsum512(acc);
#elif defined(__AVX2__) && defined(__FMA__)
  __m256 acc0 = _mm256_setzero_ps(), acc1 = _mm256_setzero_ps();
  std::int64_t j = 0;
  for (; j + 16 <= d; j += 16) {
    const __m256 x0 = _mm256_sub_ps(_mm256_loadu_ps(a + j), _mm256_loadu_ps(b + j));
    const __m256 x1 = _mm256_sub_ps(_mm256_loadu_ps(a + j + 8), _mm256_loadu_ps(b + j + 8));
    acc0 = _mm256_fmadd_ps(x0, x0, acc0);
    acc1 = _mm256_fmadd_ps(x1, x1, acc1);
  }
  for (; j + 8 <= d; j += 8) {
    const __m256 x = _mm256_sub_ps(_mm256_loadu_ps(a + j), _mm256_loadu_ps(b + j));
    acc0 = _mm256_fmadd_ps(x, x, acc0);
  }
  __m256 s = _mm256_add_ps(acc0, acc1);
  __m128 h = _mm_add_ps(_mm256_castps256_ps128(s), _mm256_extractf128_ps(s, 1));
  h = _mm_add_ps(h, _mm_movehl_ps(h, h));
  h = _mm_add_ss(h, _mm_movehdup_ps(h));
  float r = _mm_cvtss_f32(h);
  for (; j < d; ++j) {
    const float x = a[j] - b[j];
    r += x * x;
  }
  return r;
#else
  float r = 0.f;
  for (std::int64_t j = 0; j < d; ++j) {
    const float x = a[j] - b[j];
    r += x * x;
  }
  return r;
#endif
}

/// Squared distances from q to 16 rows (row r at rows + r * stride), into out[16], bit-identical to 16
/// calls of l2sq(q, row, d). The 16 per-row accumulators are reduced together by one transpose (about 3
/// instructions per row instead of a horizontal sum each), which is what makes brute force's scan fast.
inline void l2sq_rows16(const float* q, const float* rows, std::int64_t stride, std::int64_t d, float* out) {
#if defined(__AVX512F__)
  __m512 acc[16];
  for (int r = 0; r < 16; ++r) acc[r] = _mm512_setzero_ps();
  std::int64_t j = 0;
  for (; j + 16 <= d; j += 16) {
    const __m512 qv = _mm512_loadu_ps(q + j);
    for (int r = 0; r < 16; ++r) {
      const __m512 x = _mm512_sub_ps(_mm512_loadu_ps(rows + r * stride + j), qv);
      acc[r] = _mm512_fmadd_ps(x, x, acc[r]);
    }
  }
  if (j < d) {
    const __mmask16 m = static_cast<__mmask16>((1u << (d - j)) - 1u);
    const __m512 qv = _mm512_maskz_loadu_ps(m, q + j);
    for (int r = 0; r < 16; ++r) {
      const __m512 x = _mm512_sub_ps(_mm512_maskz_loadu_ps(m, rows + r * stride + j), qv);
      acc[r] = _mm512_fmadd_ps(x, x, acc[r]);
    }
  }
  // Transpose-reduce: 16 vectors -> one vector of their 16 sums.
  __m512 w[8];
  for (int i = 0; i < 8; ++i)
    w[i] = _mm512_add_ps(_mm512_maskz_unpacklo_ps(0xFFFF, acc[2 * i], acc[2 * i + 1]), _mm512_maskz_unpackhi_ps(0xFFFF, acc[2 * i], acc[2 * i + 1]));
  __m512 x4[4];
  for (int i = 0; i < 4; ++i) {
    const __m512d a = _mm512_castps_pd(w[2 * i]), b = _mm512_castps_pd(w[2 * i + 1]);
    x4[i] = _mm512_add_ps(_mm512_castpd_ps(_mm512_maskz_unpacklo_pd(0xFF, a, b)), _mm512_castpd_ps(_mm512_maskz_unpackhi_pd(0xFF, a, b)));
  }
  const __m512 s01 = _mm512_add_ps(_mm512_maskz_shuffle_f32x4(0xFFFF, x4[0], x4[1], 0x88),
                                   _mm512_maskz_shuffle_f32x4(0xFFFF, x4[0], x4[1], 0xDD));
  const __m512 s23 = _mm512_add_ps(_mm512_maskz_shuffle_f32x4(0xFFFF, x4[2], x4[3], 0x88),
                                   _mm512_maskz_shuffle_f32x4(0xFFFF, x4[2], x4[3], 0xDD));
  _mm512_storeu_ps(out, _mm512_add_ps(_mm512_maskz_shuffle_f32x4(0xFFFF, s01, s23, 0x88),
                                      _mm512_maskz_shuffle_f32x4(0xFFFF, s01, s23, 0xDD)));
#else
  for (int r = 0; r < 16; ++r) out[r] = l2sq(q, rows + r * stride, d);
#endif
}

/// Asks for the cache lines of a d-float row ahead of use. Candidate rows (tree leaves, LSH buckets,
/// composite unions) sit at random places in a base larger than L2, so measuring them one after the
/// other waits on one L3/DRAM miss at a time; prefetching a batch first overlaps those misses.
inline void prefetch_row(const float* row, std::int64_t d) {
  const char* p = reinterpret_cast<const char*>(row);
  const char* end = reinterpret_cast<const char*>(row + d);
  for (; p < end; p += 64) _mm_prefetch(p, _MM_HINT_T0);
  _mm_prefetch(end - 1, _MM_HINT_T0);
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
  for (std::size_t i = 0; i < std::min(count, kAhead); ++i) prefetch_row(base.row(cand[i]), base.cols);
  for (std::size_t i = 0; i < count; ++i) {
    if (i + kAhead < count) prefetch_row(base.row(cand[i + kAhead]), base.cols);
    top.push(l2sq(q, base.row(cand[i]), base.cols), static_cast<std::int64_t>(cand[i]));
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
/// stats into *stats. An exception from any query is rethrown on the calling thread.
template <class F>
void for_each_query(std::int64_t m, int threads, SearchStats* stats, F&& per_query) {
  if (m <= 0) return;
  const int t = batch_threads(m, threads);
  if (t == 1) {
    SearchStats local;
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
