// Warm-started exact streams for the tree methods (kdtree, bbd(eps=0)): see StreamSearch in index.h for
// the contract, docs/streams.md for the method.
//
// The idea: consecutive poses of a stream are close, so most of the base stays far from query after
// query. The stream keeps KINETIC lower bounds, in its own projection on more principal axes than
// the tree's (the extra axes prune most of the exact measurements the tree's 16-axis bound lets
// through): a box hierarchy over its own kd split of the base in that projection (block of 64 points;
// group of 32 consecutive blocks; supergroup of 32 groups; each a subtree of the split, so its box
// holds near points only), each block's points as 8-bit codes on a grid of one step from its box's
// corner with a bound of the coding error, and per node a key =
// (lower bound of its points' distance to the query when last measured) + (path length then).
// Every bound used (box distance, decoded distance minus the coding error) is a distance to a fixed
// set in the projected space, so it changes by at most the query's displacement, which is at most the
// path length since: key - (path length now) stays a valid lower bound however many queries pass.
// For a query q:
//   1. seeds: the previous answer's ids and their successors (row id+1, the next frame of a clip when
//      the base stores clips in order; any row is still a valid candidate) are measured exactly;
//      their k-th distance is an upper bound of the new one;
//   2. top-down over the hierarchy, a node whose key shows it farther than the current k-th best is
//      skipped without touching its data; otherwise its box is measured again (unless its bound
//      plus the path since is still inside the k-th distance, which no measurement could prune),
//      and blocks whose box passes are scanned: 64 lower bounds measured on the block's integer grid
//      (integer multiply-adds), exact distances for points
//      within the k-th best; every measured node's key is renewed;
//   3. every point was measured or is covered by a lower bound above the final k-th distance (keys
//      only grow stale downwards), so the answer is exact: the query counts as warm.
// The first query of a stream (after reset() or a failed query), and a step longer than twice the
// previous k-th distance (a jump: most bounds would be measured again), are answered cold through
// the index's own search(); the bounds stay valid across them. With StreamOptions::warm = false every
// query is cold; with kinetic = false every warm query is the tree's own walk seeded with step 1's bound.
// Results are bit-identical to the index's cold search(): both return the k smallest (squared
// distance, id) pairs under the same distance kernel (search/common.h), ties to the smaller id.
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>

#include "search/index.h"
#include "search/projection.h"

namespace posebench::search::detail {

struct StreamBounds;  // stream.cpp: the projection, order, boxes and codes every warm stream reads

/// What a tree method lends its warm streams. Implementations are const and reentrant.
class StreamTree {
 public:
  virtual const Projection& stream_projection() const = 0;
  virtual MatrixView stream_base() const = 0;
  /// The bounds the tree's warm streams share (most of a stream's memory: about 35 bytes per base
  /// point at d = 48), built by the first stream opened and kept until forget_stream_bounds().
  /// Thread-safe: streams may be opened on several threads; the bounds are read-only once built.
  std::shared_ptr<const StreamBounds> stream_bounds() const;
  /// The method's own exact search of one query q (projected: qr) into `top`, which the caller has
  /// filled with k placeholder entries (squared bound B, ids above every real id): the walk prunes at
  /// B from the start, and every real point at or under B displaces a placeholder.
  virtual void stream_search_bounded(const float* q, const float* qr, TopK& top, SearchStats& st) const = 0;

 protected:
  ~StreamTree() = default;
  /// The tree's build(): the base changed. (Streams opened before keep theirs alive, but they borrow
  /// the index, which must outlive them unchanged: see StreamSearch.)
  void forget_stream_bounds();

 private:
  mutable std::mutex stream_mutex_;
  mutable std::shared_ptr<const StreamBounds> stream_bounds_;
};

/// A warm stream over `tree`, answering cold through `index.search` (the same object) when it must.
/// Both must outlive the stream; `params` too.
std::unique_ptr<StreamSearch> make_tree_stream(const Index& index, const StreamTree& tree, int k,
                                               const QueryParams* params, const StreamOptions& options);

}  // namespace posebench::search::detail
