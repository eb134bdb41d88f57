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

/// x -> R (x - mean), R the p leading principal axes (rows, orthonormal, descending variance).
struct Projection {
  std::int64_t d = 0;
  int p = 0;
  std::vector<float> mean;      ///< d
  std::vector<float> axes;      ///< p × d, row r = r-th principal axis
  std::vector<double> variance; ///< d eigenvalues of the covariance, descending (m^2)

  /// Fits on `base`. pca = false keeps the original axes (identity rotation, first p columns), which
  /// exists only to measure what the rotation buys. p is clamped to [1, d].
  static Projection fit(MatrixView base, int p, bool pca);

  /// out[0..p) = R (x - mean).
  void apply(const float* x, float* out) const;

  /// Fraction of the total variance on the p kept axes.
  double kept_variance() const;
  std::size_t memory_bytes() const { return bytes_of(mean) + bytes_of(axes) + bytes_of(variance); }
};

/// The projected base, permuted into leaves, each leaf starting at a new block of kLanes points.
/// Block b holds values[(b * p + j) * kLanes + lane] = coordinate j of point ids[b * kLanes + lane];
/// padding lanes have id -1 and coordinates kPad, so their partial distance is huge and never passes.
struct BlockStore {
  static constexpr float kPad = 1e18f;
  int p = 0;
  std::vector<float> values;
  std::vector<std::int32_t> ids;

  /// Appends the points order[begin, end) as one leaf; returns its first block.
  std::int32_t append_leaf(const Projection& proj, MatrixView base, const std::int32_t* order, std::int64_t count,
                           std::vector<float>& scratch);
  std::int64_t blocks() const { return static_cast<std::int64_t>(ids.size()) / kLanes; }
  std::size_t memory_bytes() const { return bytes_of(values) + bytes_of(ids); }

  /// Partial squared distances of the 16 points of block b to the projected query qr, in out[16].
  void partial16(std::int64_t b, const float* qr, float* out) const;

  /// Scans blocks [b0, b1): every point whose partial distance is below worst*kPruneSlack is measured
  /// exactly on the original base (q is the unprojected query) and offered to `top`.
  void scan(std::int64_t b0, std::int64_t b1, const float* qr, const float* q, MatrixView base, TopK& top,
            SearchStats& stats) const;
};

}  // namespace posebench::search::detail
