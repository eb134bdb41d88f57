// Principal-axis projection and the SIMD leaf store shared by the tree methods (kdtree, bbd).
//
// Why: pose features (d = 48) have low intrinsic dimension (95% of the variance in ~10 principal
// components, 99% in 16-17). Rotating by the PCA basis is orthonormal, so for any point x and query q
//   |R(q - mu) - R(x - mu)|^2 = |q - x|^2,
// and the squared distance over the first p rotated coordinates is a LOWER BOUND of the true squared
// distance. The trees therefore split along principal axes and keep only a p-column rotated copy of
// the base (p = 16 by default: a third of the data's size), laid out leaf by leaf in SoA blocks of 16
// points so one AVX-512 FMA per coordinate yields 16 partial distances. A point whose partial
// distance beats the current k-th best is then measured exactly on the ORIGINAL base row, so every
// reported distance is bit-identical to brute force's.
//
// Rounding: the rotated bound and the true distance are computed differently in float, so a bound
// can exceed the true value by a few ulps. Pruning compares against worst * kPruneSlack (1e-4
// relative), which keeps every point whose true distance ties or beats the k-th best.
// Threads: immutable after construction; all methods are const and reentrant.
#pragma once

#include <cstdint>
#include <vector>

#include "search/common.h"
#include "search/index.h"

namespace posebench::search::detail {

constexpr float kPruneSlack = 1.0f + 1e-4f;
constexpr int kLanes = 16;  // points per SoA block: one AVX-512 register of floats

/// x -> R (x - mean), R the a leading principal axes (rows, orthonormal, descending variance), and
/// optionally one more coordinate: the residual norm |x - mean - R^T R (x - mean)|, the length of
/// what the a axes do not see. The map x -> (R (x - mean), |residual|) shrinks distances too: for
/// any x, q the residual of q - x is at least the difference of the two residual norms (reverse
/// triangle inequality in the subspace orthogonal to the axes), so squared distances over all p
/// output coordinates remain lower bounds of true squared distances, and every bound the trees
/// build over projected coordinates stays valid. Far (out-of-distribution) queries carry most of
/// their distance outside the leading axes; the residual coordinate is what lets a tree see it.
struct Projection {
  std::int64_t d = 0;
  int p = 0;                    ///< output coordinates: axes rows, plus 1 with the residual coordinate
  std::vector<float> mean;      ///< d
  std::vector<float> axes;      ///< a × d (a = p, or p - 1 with the residual), row r = r-th principal axis
  std::vector<double> variance; ///< d eigenvalues of the covariance, descending (m^2)

  /// Fits on `base` with `a` axes (clamped to [1, d]); residual = true appends the residual-norm
  /// coordinate (dropped when a = d: nothing is left over). pca = false keeps the original axes
  /// (identity rotation, first a columns), which exists only to measure what the rotation buys.
  static Projection fit(MatrixView base, int a, bool pca, bool residual = false);

  /// Rows of `axes`.
  int axis_count() const { return d > 0 ? static_cast<int>(static_cast<std::int64_t>(axes.size()) / d) : 0; }
  /// True when the last output coordinate is the residual norm.
  bool residual() const { return axis_count() < p; }

  /// out[0..p) = R (x - mean), then the residual norm when residual().
  void apply(const float* x, float* out) const;
  /// |x - mean - Σ_{r < axes_used} y[r]·axis_r| (x: d values, y: the first axes_used coordinates of x
  /// as apply() rounds them), in double: the residual coordinate, and the bound other methods use.
  float residual_norm(const float* x, const float* y, int axes_used) const;

  /// Cost pass: records the reads apply() makes of the projection (mean and axes) into st.trace.
  void touch(const SearchStats& st) const;

  /// Fraction of the total variance on the p kept axes.
  double kept_variance() const;
  std::size_t memory_bytes() const { return bytes_of(mean) + bytes_of(axes) + bytes_of(variance); }
};

/// The projected base in tree (leaf) order, packed in SoA blocks of kLanes points: slot s (the s-th
/// point appended) has coordinate j at values[((s / kLanes) * p + j) * kLanes + s % kLanes] and id
/// ids[s]. A leaf is a slot range [start, start + count); leaves need not start on a block boundary
/// (the kd-tree's leaf-aligned splits make them do so, the bbd-tree's do not), so no memory is spent
/// on padding except in the last block. Padding slots hold id -1 and coordinates kPad.
struct BlockStore {
  static constexpr float kPad = 1e18f;
  int p = 0;
  std::int64_t slots = 0;
  std::vector<float> values;
  std::vector<std::int32_t> ids;

  /// Optional half-precision copy of `values` (make_halves), read by scan() instead of them: the same
  /// layout at 2 bytes a coordinate, so a leaf scan reads half the bytes. half_err[b] bounds, for every
  /// point of block b, the distance (over the p coordinates) between its decoded halves and its stored
  /// floats, so that by the triangle inequality sqrt(partial over halves) - half_err[b] is still a lower
  /// bound of the true distance: the scan keeps a point when its half partial is within
  /// (sqrt(bound) + half_err[b])^2, and every answer stays exact.
  std::vector<std::uint16_t> halves;
  std::vector<float> half_err;

  /// Appends the points order[0, count) (ids into `base`); returns the slot of the first one.
  std::int64_t append(const Projection& proj, MatrixView base, const std::int32_t* order, std::int64_t count,
                      std::vector<float>& scratch);
  std::size_t memory_bytes() const { return bytes_of(values) + bytes_of(ids) + bytes_of(halves) + bytes_of(half_err); }
  /// Fills `halves` and `half_err` from `values` (after the last append). Returns false, leaving them
  /// empty (scans then read the floats), when some stored coordinate is beyond the half range (65504).
  bool make_halves();

  /// Partial squared distances of the 16 slots of block b to the projected query qr, in out[16].
  void partial16(std::int64_t b, const float* qr, float* out) const;

  /// Scans slots [start, start + count): every point whose partial distance times `factor` is below
  /// worst*kPruneSlack is measured exactly on the original base (q is the unprojected query) and
  /// offered to `top`. factor = 1 is exact; factor = (1+eps)^2 skips points that cannot be closer than
  /// worst/(1+eps) in true distance (the bbd guarantee, see bbd.cpp).
  /// Counts one bound per slot of the range in stats.bound_evals and one distance per measured point
  /// in stats.dist_evals; with stats.trace set (the cost pass) it records its reads (the blocks, ids and
  /// measured base rows) on a path compiled apart from the timed one.
  void scan(std::int64_t start, std::int64_t count, const float* qr, const float* q, MatrixView base, TopK& top,
            SearchStats& stats, float factor = 1.f) const;

  /// The cost oracle's leaf (search/cost.h): counts in stats.bound_evals one bound per slot of
  /// [start, start + count) and in stats.dist_evals the points whose partial distance is at most
  /// `bound` (squared), recording the reads a scan would make (blocks, ids, those points' base rows).
  void count_within(std::int64_t start, std::int64_t count, const float* qr, float bound, MatrixView base,
                    SearchStats& stats) const;
};

/// What a tree build in the principal-axis frame starts from: the base validated (errors name `method`),
/// the fitted projection, every row projected (n × p, build-time scratch) and the identity order.
struct ProjectedBase {
  Projection proj;
  std::vector<float> coords;         ///< n × proj.p, row i = proj.apply(base.row(i))
  std::vector<std::int32_t> order;   ///< 0 .. n-1, permuted by the tree build
};
ProjectedBase project_base(MatrixView base, int pcs, bool pca, const char* method, bool residual = false);

}  // namespace posebench::search::detail
