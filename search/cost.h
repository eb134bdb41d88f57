// Cost accounting of single queries, for the harness's counting pass and the report's roofline table
// (docs/search.md, "Cost counters"): which cache lines a query reads (CostTrace), and the least work an
// exact k-NN query needs with the kd-tree's bounds (CostOracle).
//
// Timed calls never pay for this: a method records into a trace only when SearchStats::trace is set,
// on a code path instantiated apart (kdtree, BlockStore::scan) or behind one pointer test per node,
// bucket, block or re-ranked batch elsewhere.
// Units: cache lines of 64 bytes; the oracle's radius is a TRUE Euclidean distance; its bounds are
//        compared squared, as the trees compare them.
// Threads: a CostTrace belongs to one thread and records one query at a time (clear() between
//          queries). CostOracle is immutable after construction; count() is const and reentrant.
// Lifetime: CostTrace and CostOracle borrow the base they are given (kept alive, unchanged, by the caller).
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "search/index.h"

namespace posebench::search {

inline constexpr std::uintptr_t kCacheLineBytes = 64;

/// The distinct cache lines read while it is attached to SearchStats::trace, split into the base's
/// (reads inside the base matrix) and the index's (every other read a method records: nodes, boxes,
/// projected leaf blocks, ids, hash tables, the projection). Reads of per-query scratch (the query,
/// its projection, the top-k heap) are not recorded: they stay in L1.
class CostTrace {
 public:
  /// Lines inside [base.data, base.data + rows × cols floats) are the base's. A default (empty) base
  /// counts every read as the index's.
  explicit CostTrace(MatrixView base = {});

  /// Records a read of `bytes` bytes at `p`: every 64-byte line the range overlaps. bytes = 0 records nothing.
  void touch(const void* p, std::size_t bytes) {
    if (bytes == 0) return;
    const auto a = reinterpret_cast<std::uintptr_t>(p);
    spans_.emplace_back(a / kCacheLineBytes, (a + bytes - 1) / kCacheLineBytes);
  }

  struct Lines {
    std::uint64_t index = 0;  ///< distinct lines outside the base
    std::uint64_t base = 0;   ///< distinct lines of the base
  };
  /// Distinct lines recorded since the last clear(), each counted once however often it was read.
  /// Sorts the recorded spans (O(s log s) in the number of touch() calls).
  Lines distinct();
  /// True when nothing was recorded since the last clear() (a method that does not trace).
  bool empty() const { return spans_.empty(); }
  void clear() { spans_.clear(); }

 private:
  std::uintptr_t base_first_ = 1, base_last_ = 0;  // line numbers of the base; empty range by default
  std::vector<std::pair<std::uintptr_t, std::uintptr_t>> spans_;  // [first line, last line]
};

/// The minimum work of an exact k-NN query, given its true k-th nearest distance r: the work the
/// default kd-tree (kdtree: leaf 64, 16 principal coordinates plus the residual-norm coordinate, box
/// bounds) cannot avoid even if r were known before the query starts.
///  - dist_evals: the points whose leaf-filter bound, the squared distance between the projected query
///    and the projected point over those 17 coordinates (a lower bound of the true squared distance,
///    search/projection.h), is at most r² × kPruneSlack. This includes the k answers (their bound is at
///    most their distance): "the k answers plus the points whose bound is below the k-th distance".
///  - nodes_visited: the nodes whose bounding box (over the same coordinates) is within r² × kPruneSlack
///    of the projected query, reached from the root through such nodes (the root always counts).
///  - bound_evals: the bounds visiting those nodes computes: two per internal node (its children's
///    boxes) and one per point of a visited leaf (its filter bound).
///  - with st.trace set: the lines those visits read (nodes, boxes, leaf blocks, measured base rows).
class CostOracle {
 public:
  /// Builds the default kd-tree over `base` (single-threaded, about as long as kdtree's build).
  explicit CostOracle(MatrixView base);
  ~CostOracle();
  CostOracle(const CostOracle&) = delete;
  CostOracle& operator=(const CostOracle&) = delete;

  /// Adds the minimum work of query `q` (the base's dimension) with true k-th distance `kth_dist`
  /// (metres, >= 0; +inf counts the whole tree) to `st`. Throws SearchError on a NaN or negative radius.
  void count(const float* q, float kth_dist, SearchStats& st) const;

 private:
  std::unique_ptr<Index> tree_;
};

namespace detail {
/// The oracle walk over a built `kdtree` index (defined in kdtree.cpp, where the tree's layout lives).
/// Throws SearchError when `kdtree` is not a box-bounded kdtree.
void kdtree_oracle(const Index& kdtree, const float* q, float kth_dist, SearchStats& st);

/// Records a read into st.trace when one is attached (the cost pass); nothing otherwise.
inline void touch(const SearchStats& st, const void* p, std::size_t bytes) {
  if (st.trace) st.trace->touch(p, bytes);
}
}  // namespace detail

}  // namespace posebench::search
