// Shared plumbing of the peer-library adapters (bench/peers/*.cpp). Only posebench types appear here:
// each peer's own types stay inside its adapter file, so nothing outside bench/peers ever includes a
// peer header.
//
// Validation reuses the search core's helpers (search/common.h), so a peer rejects exactly the inputs
// our methods reject, with the same wording. The helpers below turn a peer's answer (library ids and
// SQUARED distances, in the library's id type) into the Index contract: true Euclidean distances,
// ascending, padded with kNoId / +inf.
//
// Threads: everything here is reentrant. SoleCallProbe is the one piece of shared state, and it is
// atomic.
#pragma once

#include <omp.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "search/common.h"
#include "search/index.h"
#include "search/registry.h"

namespace posebench::peers {

using search::kNoDistance;
using search::kNoId;
using search::MatrixView;
using search::ParamInfo;
using search::ParamMap;
using search::QueryParams;
using search::SearchError;
using search::SearchStats;

// The "threads" query parameter every peer shares with our methods (search/common.h): 0 = OpenMP
// default, e.g. threads_param(HnswQueryParams{}.threads).
using search::detail::parse_threads;
using search::detail::threads_param;
using search::detail::params_or;

/// Writes one query's answer from `found` library results (ids in any integer type, SQUARED
/// distances) into k output slots as TRUE distances. A negative library id (FAISS's "no result")
/// ends the list. Slightly negative squared distances (rounding in |x|^2 - 2xy + |y|^2 forms) are
/// clamped to 0. The library's order is kept: each peer returns its k results sorted ascending.
template <class Id, class D>
void write_squared(int k, int found, const Id* lib_ids, const D* lib_d2, std::int64_t* ids, float* dists) {
  int i = 0;
  for (; i < std::min(k, found); ++i) {
    if (lib_ids[i] < 0) break;
    ids[i] = static_cast<std::int64_t>(lib_ids[i]);
    dists[i] = std::sqrt(static_cast<float>(std::max<D>(lib_d2[i], D(0))));
  }
  for (; i < k; ++i) {
    ids[i] = kNoId;
    dists[i] = kNoDistance;
  }
}

/// Re-ranks candidate ids exactly against the base (squared distances by the search core's SIMD
/// kernel, ties broken by the smaller id) and writes the best k as true distances, padded. Used where a
/// peer's own distances are not Euclidean (FAISS LSH: Hamming) or not precise enough (FAISS flat's
/// BLAS path). Negative ids and duplicates are skipped. Returns the number of distance evaluations.
inline std::uint64_t rerank_exact(MatrixView base, const float* query, const std::int64_t* cand, int n_cand, int k,
                                  std::int64_t* ids, float* dists) {
  search::detail::TopK top(k);
  std::uint64_t evals = 0;
  std::vector<std::int64_t> seen;
  seen.reserve(static_cast<std::size_t>(n_cand));
  for (int i = 0; i < n_cand; ++i) {
    const std::int64_t id = cand[i];
    if (id < 0 || id >= base.rows) continue;
    if (std::find(seen.begin(), seen.end(), id) != seen.end()) continue;  // FAISS never repeats; be safe
    seen.push_back(id);
    top.push(search::detail::l2sq(query, base.row(id), base.cols), id);
    ++evals;
  }
  top.write(ids, dists);
  return evals;
}

/// Some peers count distance evaluations in ONE counter per index or per process (hnswlib's
/// metric_distance_computations, FAISS's hnsw_stats / indexIVF_stats), shared by every concurrent
/// search. A before/after difference of such a counter is this call's count only if no other search
/// of the same adapter ran meanwhile. SoleCallProbe tells: enter() at the start of a search, and
/// sole() at the end is true iff no other search overlapped this one. Overlapping calls then report
/// no counter figures rather than someone else's.
class SoleCallProbe {
 public:
  struct Ticket {
    bool alone_at_start;
    std::uint64_t started_before;
  };
  Ticket enter() {
    const bool alone = active_.fetch_add(1) == 0;
    return Ticket{alone, started_.fetch_add(1)};
  }
  /// Ends the call; true iff nothing else ran while it did.
  bool leave(const Ticket& t) {
    const bool none_started = started_.load() == t.started_before + 1;
    active_.fetch_sub(1);
    return t.alone_at_start && none_started;
  }

 private:
  std::atomic<int> active_{0};
  std::atomic<std::uint64_t> started_{0};
};

/// Runs `call` with OpenMP's thread count for this thread set to `threads` (0: leave it), restoring it
/// afterwards. omp_set_num_threads only changes the calling thread's setting, so this is thread-safe.
/// Used around FAISS, which parallelises its batch searches itself.
template <class F>
void with_omp_threads(int threads, F&& call) {
  if (threads <= 0) {
    call();
    return;
  }
  const int before = omp_get_max_threads();
  omp_set_num_threads(threads);
  try {
    call();
  } catch (...) {
    omp_set_num_threads(before);
    throw;
  }
  omp_set_num_threads(before);
}

/// Parses a build parameter that must be a positive integer, naming the method in the error.
inline int positive_int(const ParamMap& p, const std::string& name, const std::string& method) {
  const int v = search::param_int(p, name);
  if (v <= 0) throw SearchError(method + ": " + name + " must be a positive integer, got " + std::to_string(v));
  return v;
}

/// Parses a non-negative number (eps and the like), naming the method in the error.
inline double nonnegative_double(const ParamMap& p, const std::string& name, const std::string& method) {
  const double v = search::param_double(p, name);
  if (!(v >= 0.0) || !std::isfinite(v))
    throw SearchError(method + ": " + name + " must be a finite number >= 0, got " + search::param_string(p, name));
  return v;
}

}  // namespace posebench::peers
