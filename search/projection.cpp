#include "search/projection.h"

#include "search/simd.h"

// GCC 12's own AVX-512 intrinsic headers (_mm512_extractf64x4_pd etc., as Eigen's packet math inlines
// them under -march=native) raise false -Wmaybe-uninitialized warnings on their `__Y = __Y`
// placeholders; only that warning is silenced, only in this file.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <string>

namespace posebench::search::detail {

Projection Projection::fit(MatrixView base, int a, bool pca, bool residual) {
  Projection out;
  out.d = base.cols;
  const int axes = static_cast<int>(std::clamp<std::int64_t>(a, 1, base.cols));
  out.p = axes;
  const std::int64_t n = base.rows, d = base.cols;
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(d);
  for (std::int64_t i = 0; i < n; ++i)
    for (std::int64_t j = 0; j < d; ++j) mean[j] += base.row(i)[j];
  mean /= static_cast<double>(n);
  // Covariance accumulated in double over row blocks (n can be ~400k).
  Eigen::MatrixXd cov = Eigen::MatrixXd::Zero(d, d);
  constexpr std::int64_t kChunk = 4096;
  Eigen::MatrixXd chunk(kChunk, d);
  for (std::int64_t i0 = 0; i0 < n; i0 += kChunk) {
    const std::int64_t rows = std::min(kChunk, n - i0);
    for (std::int64_t i = 0; i < rows; ++i)
      for (std::int64_t j = 0; j < d; ++j) chunk(i, j) = base.row(i0 + i)[j] - mean[j];
    cov.selfadjointView<Eigen::Lower>().rankUpdate(chunk.topRows(rows).transpose());
  }
  cov = cov.selfadjointView<Eigen::Lower>();
  cov /= static_cast<double>(std::max<std::int64_t>(1, n));

  out.mean.assign(static_cast<std::size_t>(d), 0.f);
  for (std::int64_t j = 0; j < d; ++j) out.mean[j] = static_cast<float>(mean[j]);
  out.axes.assign(static_cast<std::size_t>(axes * d), 0.f);
  out.variance.assign(static_cast<std::size_t>(d), 0.0);
  if (residual && axes < d) out.p = axes + 1;
  if (!pca) {
    for (int r = 0; r < axes; ++r) out.axes[r * d + r] = 1.f;
    std::vector<double> v(d);
    for (std::int64_t j = 0; j < d; ++j) v[j] = cov(j, j);
    out.variance = v;  // per original axis, in column order (not sorted: these are the axes used)
    return out;
  }
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(cov);
  // Eigen sorts eigenvalues ascending: take them from the end.
  for (std::int64_t r = 0; r < d; ++r) out.variance[r] = std::max(0.0, eig.eigenvalues()[d - 1 - r]);
  for (int r = 0; r < axes; ++r)
    for (std::int64_t j = 0; j < d; ++j) out.axes[r * d + j] = static_cast<float>(eig.eigenvectors()(j, d - 1 - r));
  return out;
}

namespace {
// Per-call scratch of d values: on the stack for the usual dimensions (searches call this per query,
// so no allocation), on the heap beyond them.
constexpr std::int64_t kStackDims = 512;
template <class T>
T* scratch(T (&stack)[kStackDims], std::vector<T>& heap, std::int64_t d) {
  if (d <= kStackDims) return stack;
  heap.resize(static_cast<std::size_t>(d));
  return heap.data();
}
}  // namespace

void Projection::apply(const float* x, float* outp) const {
  // Centre first (in float, like the stored copy) so query and base are rounded the same way.
  float centred[kStackDims];
  std::vector<float> heap;
  float* c = scratch(centred, heap, d);
  for (std::int64_t j = 0; j < d; ++j) c[j] = x[j] - mean[j];
  const int na = axis_count();
  for (int r = 0; r < na; ++r) {
    const float* a = axes.data() + r * d;
    float s = 0.f;
#pragma omp simd reduction(+ : s)
    for (std::int64_t j = 0; j < d; ++j) s += a[j] * c[j];
    outp[r] = s;
  }
  if (na == p) return;
  outp[na] = residual_norm(x, outp, na);
}

float Projection::residual_norm(const float* x, const float* y, int axes_used) const {
  // Residual c - R^T y of the rounded coordinates y, formed in double from x itself (not as
  // sqrt(|c|^2 - |y|^2), which cancels for points near the axes' span): query and base points get
  // the same arithmetic, so equal inputs give equal coordinates. Axis by axis over contiguous rows.
  double v[kStackDims];
  std::vector<double> vheap;
  double* res = scratch(v, vheap, d);
  for (std::int64_t j = 0; j < d; ++j) res[j] = static_cast<double>(x[j]) - static_cast<double>(mean[j]);
  for (int r = 0; r < axes_used; ++r) {
    const float* a = axes.data() + r * d;
    const double yr = y[r];
    for (std::int64_t j = 0; j < d; ++j) res[j] -= static_cast<double>(a[j]) * yr;
  }
  double r2 = 0;
  for (std::int64_t j = 0; j < d; ++j) r2 += res[j] * res[j];
  return static_cast<float>(std::sqrt(r2));
}

void Projection::touch(const SearchStats& st) const {
  detail::touch(st, mean.data(), sizeof(float) * mean.size());
  detail::touch(st, axes.data(), sizeof(float) * axes.size());
}

double Projection::kept_variance() const {
  const double total = std::accumulate(variance.begin(), variance.end(), 0.0);
  double kept = 0;
  for (int r = 0; r < axis_count() && r < static_cast<int>(variance.size()); ++r) kept += variance[r];
  return total > 0 ? kept / total : 1.0;
}

std::int64_t BlockStore::append(const Projection& proj, MatrixView base, const std::int32_t* order,
                                std::int64_t count, std::vector<float>& scratch) {
  const std::int64_t first = slots;
  slots += count;
  const std::int64_t nblocks = (slots + kLanes - 1) / kLanes;
  values.resize(static_cast<std::size_t>(nblocks * p * kLanes), kPad);
  ids.resize(static_cast<std::size_t>(nblocks * kLanes), -1);
  scratch.resize(static_cast<std::size_t>(p));
  for (std::int64_t i = 0; i < count; ++i) {
    const std::int64_t s = first + i, b = s / kLanes, lane = s % kLanes;
    proj.apply(base.row(order[i]), scratch.data());
    for (int j = 0; j < p; ++j) values[static_cast<std::size_t>((b * p + j) * kLanes + lane)] = scratch[j];
    ids[static_cast<std::size_t>(s)] = order[i];
  }
  return first;
}

static_assert(kLanes == 16, "the SIMD kernels' partial16 measures blocks of 16 points");

void BlockStore::partial16(std::int64_t b, const float* qr, float* out) const {
  simd::kernels().partial16(values.data() + b * p * kLanes, p, qr, out);
}

bool BlockStore::make_halves() {
  halves.clear();
  half_err.clear();
  const std::int64_t nblocks = static_cast<std::int64_t>(ids.size()) / kLanes;
  std::vector<std::uint16_t> h(values.size());
  std::vector<float> err(static_cast<std::size_t>(nblocks), 0.f);
  for (std::int64_t b = 0; b < nblocks; ++b) {
    double worst = 0;
    for (int l = 0; l < kLanes; ++l) {
      if (ids[static_cast<std::size_t>(b * kLanes + l)] < 0) {  // padding: never passes a bound
        for (int j = 0; j < p; ++j) h[static_cast<std::size_t>((b * p + j) * kLanes + l)] = 0x7C00u;
        continue;
      }
      double e2 = 0;
      for (int j = 0; j < p; ++j) {
        const std::size_t at = static_cast<std::size_t>((b * p + j) * kLanes + l);
        if (!(std::abs(values[at]) <= 65504.f)) return false;
        h[at] = simd::float_to_half(values[at]);
        const double e = static_cast<double>(simd::half_to_float(h[at])) - values[at];
        e2 += e * e;
      }
      worst = std::max(worst, std::sqrt(e2));
    }
    // Rounded up past float's own error in the scan's threshold arithmetic (kPruneSlack covers the partials').
    err[static_cast<std::size_t>(b)] = static_cast<float>(worst * (1.0 + 1e-5)) + std::numeric_limits<float>::min();
  }
  halves = std::move(h);
  half_err = std::move(err);
  return true;
}

namespace {
// A half partial passes when it is within (sqrt(bound / factor) + err)^2 (see BlockStore::halves).
inline float half_threshold(float bound, float factor, float err) {
  if (!(bound < std::numeric_limits<float>::infinity())) return bound;
  const float r = std::sqrt(bound / factor) + err;
  return r * r;
}

// The leaf scan; kTrace (the cost pass) records the reads, on an instantiation of its own; kHalf reads the
// half-precision copy (BlockStore::halves) instead of the floats.
template <bool kTrace, bool kHalf>
void scan_blocks(const BlockStore& s, std::int64_t start, std::int64_t count, const float* qr, const float* q,
                 MatrixView base, TopK& top, SearchStats& stats, float factor) {
  alignas(64) float part[kLanes];
  const simd::Kernels& kern = simd::kernels();
  const std::int64_t end = start + count;
  const int p = s.p;
  for (std::int64_t b = start / kLanes; b * kLanes < end; ++b) {
    const std::int64_t at = b * p * kLanes;
    if constexpr (kHalf) kern.partial16_f16(s.halves.data() + at, p, qr, part);
    else kern.partial16(s.values.data() + at, p, qr, part);
    const int l0 = static_cast<int>(std::max<std::int64_t>(start - b * kLanes, 0));
    const int l1 = static_cast<int>(std::min<std::int64_t>(end - b * kLanes, kLanes));
    const std::int32_t* bid = s.ids.data() + b * kLanes;
    const float err = kHalf ? s.half_err[static_cast<std::size_t>(b)] : 0.f;
    if constexpr (kTrace) {
      if constexpr (kHalf) {
        stats.trace->touch(s.halves.data() + at, sizeof(std::uint16_t) * p * kLanes);
        stats.trace->touch(&s.half_err[static_cast<std::size_t>(b)], sizeof(float));
      } else {
        stats.trace->touch(s.values.data() + at, sizeof(float) * p * kLanes);
      }
      stats.trace->touch(bid + l0, sizeof(std::int32_t) * (l1 - l0));
    }
    stats.bound_evals += static_cast<std::uint64_t>(l1 - l0);
    // Whether a lane can still beat the current k-th best (re-read per point: it tightens as candidates are
    // accepted). Over halves the threshold's square root is taken once per value of the k-th best, not per point.
    float seen_worst = std::numeric_limits<float>::quiet_NaN(), threshold = 0.f;
    const auto passes = [&](float partial, float worst) {
      if constexpr (kHalf) {
        if (worst != seen_worst) seen_worst = worst, threshold = half_threshold(worst * kPruneSlack, factor, err);
        return partial <= threshold;
      } else {
        return partial * factor <= worst * kPruneSlack;
      }
    };
    // Lanes under the bound first, their base rows prefetched together, then measured.
    int pass[kLanes];
    int np = 0;
    const float worst = top.worst();
    for (int l = l0; l < l1; ++l)
      if (passes(part[l], worst)) {
        pass[np++] = l;
        prefetch_row(base.row(bid[l]), base.cols);
      }
    for (int i = 0; i < np; ++i) {
      const int l = pass[i];
      if (!passes(part[l], top.worst())) continue;
      top.push(kern.l2sq(q, base.row(bid[l]), base.cols), bid[l]);
      ++stats.dist_evals;
      if constexpr (kTrace) stats.trace->touch(base.row(bid[l]), sizeof(float) * base.cols);
    }
  }
}
}  // namespace

void BlockStore::scan(std::int64_t start, std::int64_t count, const float* qr, const float* q, MatrixView base,
                      TopK& top, SearchStats& stats, float factor) const {
  const bool half = !halves.empty();
  if (stats.trace && half) scan_blocks<true, true>(*this, start, count, qr, q, base, top, stats, factor);
  else if (stats.trace) scan_blocks<true, false>(*this, start, count, qr, q, base, top, stats, factor);
  else if (half) scan_blocks<false, true>(*this, start, count, qr, q, base, top, stats, factor);
  else scan_blocks<false, false>(*this, start, count, qr, q, base, top, stats, factor);
}

void BlockStore::count_within(std::int64_t start, std::int64_t count, const float* qr, float bound, MatrixView base,
                              SearchStats& stats) const {
  alignas(64) float part[kLanes];
  const simd::Kernels& kern = simd::kernels();
  const std::int64_t end = start + count;
  for (std::int64_t b = start / kLanes; b * kLanes < end; ++b) {
    kern.partial16(values.data() + b * p * kLanes, p, qr, part);
    const int l0 = static_cast<int>(std::max<std::int64_t>(start - b * kLanes, 0));
    const int l1 = static_cast<int>(std::min<std::int64_t>(end - b * kLanes, kLanes));
    const std::int32_t* bid = ids.data() + b * kLanes;
    touch(stats, values.data() + b * p * kLanes, sizeof(float) * p * kLanes);
    touch(stats, bid + l0, sizeof(std::int32_t) * (l1 - l0));
    stats.bound_evals += static_cast<std::uint64_t>(l1 - l0);
    for (int l = l0; l < l1; ++l)
      if (part[l] <= bound) {
        ++stats.dist_evals;
        touch(stats, base.row(bid[l]), sizeof(float) * base.cols);
      }
  }
}

ProjectedBase project_base(MatrixView base, int pcs, bool pca, const char* method, bool residual) {
  validate_base(base, method);
  if (base.rows > std::numeric_limits<std::int32_t>::max())
    throw SearchError(std::string(method) + ": at most 2^31-1 points, got " + std::to_string(base.rows));
  ProjectedBase out;
  out.proj = Projection::fit(base, pcs, pca, residual);
  const int p = out.proj.p;
  out.coords.assign(static_cast<std::size_t>(base.rows * p), 0.f);
  for (std::int64_t i = 0; i < base.rows; ++i) out.proj.apply(base.row(i), out.coords.data() + i * p);
  out.order.resize(static_cast<std::size_t>(base.rows));
  std::iota(out.order.begin(), out.order.end(), 0);
  return out;
}

}  // namespace posebench::search::detail
