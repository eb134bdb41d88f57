// Warm-started exact streams for the tree methods (kdtree, bbd(eps=0)): see StreamSearch in index.h for
// the contract, docs/streams.md for the method and its figures.
//
// The idea: consecutive poses of a stream are close, so the neighbours of query t are near those of
// query t-1. The stream keeps a CANDIDATE SET: every base point whose projected distance to a centre c
// (the query at which the set was gathered) is at most R, gathered with one range walk of the tree.
// For a later query q:
//   1. seeds: the previous answer's ids and their successors (row id+1, the next frame of a clip when
//      the base stores clips in order; any other row is still a valid candidate) are measured exactly;
//      their k-th distance bounds the new k-th distance from above and prunes the scan;
//   2. the candidate set is scanned (partial distances over the p principal coordinates filter, exact
//      distances on the base rows decide, ties by smaller id as in TopK);
//   3. proof: let r = the k-th distance found and s = |q - c|. Every point outside the set is farther
//      than R from c, so farther than R - s from q by the triangle inequality. If r + s <= R (with a
//      relative safety margin for float rounding), no outside point can enter or tie the top k: the
//      answer is exact and the query counts as warm.
//   4. otherwise the set is gathered again around q with R = (k-th seed distance) + margin, which
//      contains the whole answer by construction; margin = margin_steps x (running mean step length).
// The first query of a stream (and the one after reset() or a failed query) is answered cold through
// the index's own search(); with StreamOptions::warm = false every query is.
// Results are bit-identical to the index's cold search(): both return the k smallest (squared
// distance, id) pairs under the same distance kernel (search/common.h).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>

#include "search/index.h"
#include "search/projection.h"

namespace posebench::search::detail {

/// What a tree method lends its warm streams. Implementations are const and reentrant.
class StreamTree {
 public:
  using LeafVisitor = std::function<void(std::int64_t start, std::int64_t count)>;
  virtual const Projection& stream_projection() const = 0;
  virtual const BlockStore& stream_store() const = 0;
  virtual MatrixView stream_base() const = 0;
  /// Calls visit(start, count) for every leaf (a slot range of stream_store()) whose cell's squared
  /// distance bound to the projected query qr is <= r2; nodes touched are counted in st.
  virtual void stream_leaves_within(const float* qr, float r2, const LeafVisitor& visit, SearchStats& st) const = 0;
  /// The method's own exact search of one query q (projected: qr) into `top`, which the caller has
  /// filled with k placeholder entries (squared bound B, ids above every real id): the walk prunes at
  /// B from the start, and every real point at or under B displaces a placeholder.
  virtual void stream_search_bounded(const float* q, const float* qr, TopK& top, SearchStats& st) const = 0;

 protected:
  ~StreamTree() = default;
};

/// A warm stream over `tree`, answering cold through `index.search` (the same object) when it must.
/// Both must outlive the stream; `params` too.
std::unique_ptr<StreamSearch> make_tree_stream(const Index& index, const StreamTree& tree, int k,
                                               const QueryParams* params, const StreamOptions& options);

}  // namespace posebench::search::detail
