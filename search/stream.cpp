// Index::open_stream, the cold default stream, and the warm tree stream (tree_stream.h explains it).
#include <algorithm>
#include <cmath>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "search/common.h"
#include "search/simd.h"
#include "search/tree_stream.h"

#if defined(__x86_64__) || defined(__i386__)
#define POSEBENCH_STREAM_X86 1
#include <immintrin.h>
#else
#define POSEBENCH_STREAM_X86 0
#endif

namespace posebench::search {
namespace {

/// Every query through the index's own search(): what a method without a warm start does.
class ColdStream final : public StreamSearch {
 public:
  ColdStream(const Index& index, int k, const QueryParams* params) : index_(index), k_(k), params_(params) {}
  void next(const float* query, std::int64_t* ids, float* dists, SearchStats* stats) override {
    index_.search({query, 1, index_.dim()}, k_, ids, dists, params_, stats);
  }
  void reset() override {}

 private:
  const Index& index_;
  int k_;
  const QueryParams* params_;
};

}  // namespace

std::unique_ptr<StreamSearch> Index::open_stream(int k, const QueryParams* params, const StreamOptions& options) const {
  if (size() <= 0) throw SearchError(spec() + ": open_stream() called before build()");
  if (k <= 0) throw SearchError(spec() + ": stream k must be at least 1, got " + std::to_string(k));
  if (k > size())
    throw SearchError(spec() + ": stream k = " + std::to_string(k) + " exceeds the " + std::to_string(size()) +
                      " points of the base; a stream answers exactly k neighbours");
  return make_stream(k, params, options);
}

std::unique_ptr<StreamSearch> Index::make_stream(int k, const QueryParams* params, const StreamOptions&) const {
  return std::make_unique<ColdStream>(*this, k, params);
}

namespace detail {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
// Points per block of the stream's hierarchy (a multiple of 8: one AVX register of lanes each). Larger
// blocks than the trees' 16 mean fewer boxes to measure and scans to start, each scan decoding more
// lanes per axis; 32 and 64 do better than 16, 128 worse (the boxes get loose).
constexpr int kBlock = 64;
static_assert(kBlock % 8 == 0 && kBlock <= 64,
              "a block's lanes are decoded 8 to a register and listed from a 64-bit mask");
// Blocks per group and groups per supergroup of the box hierarchy (16, 32 and 64 perform alike: with tight
// blocks the upper levels are a small part of the work).
constexpr std::int64_t kGroup = 32;
// A step longer than this many previous k-th distances is a jump: the bounds kept then say little
// about the new query, and a cold search is cheaper than measuring most of them again.
constexpr double kJump = 2.0;
// Blocks of a group due for a box measurement from which measuring all the group's blocks at once
// (group_dist2, one pass over their coordinate-major boxes) is cheaper than measuring them one by one.
constexpr int kGroupMeasure = 8;
static_assert(kGroup % 8 == 0 && kGroup <= 64,
              "group_dist2 measures 8 blocks per AVX register; due() lists from a 64-bit mask");
// Axes after which a block scan stops when no point of the block can be within the k-th distance:
// a looser key (a partial sum) for two thirds of the work. Checking after 8 or 12 axes stops more
// scans but brings their blocks back sooner. A multiple of 8 (the stream's axes come 8 to a register).
constexpr std::size_t kEarlyAxes = 16;
static_assert(kEarlyAxes % 8 == 0, "the scan's head is whole registers of axes");
// Principal axes the stream's own bounds keep (at least the tree's; at most d). Fewer let many more
// points through to an exact distance; more cost each block scan more than they prune.
constexpr int kStreamPcs = 24;
// Bases of at most this many columns keep every axis (motion-matching features, 27).
constexpr std::int64_t kAllAxesUpTo = 32;
// Most axes a stream keeps, more than any pose feature needs: a scan's sum of P squared differences on
// its integer grid must stay in 32 bits with room for the query's grid positions (grid_dist2).
constexpr std::size_t kMaxAxes = 512;
constexpr float kInv255 = 1.f / 255.f;

// Byte of axis j, point l within a block's codes: per axis pair, kBlock x 2 bytes, point-major (a
// point's two codes together), as the scan's integer multiply-add reads them.
std::size_t code_at(std::size_t j, std::size_t l) { return (j / 2) * 2 * kBlock + 2 * l + j % 2; }

}  // namespace

struct StreamBounds {
  StreamBounds() = default;  // none: a stream that keeps no bounds (StreamOptions warm or kinetic off)
  StreamBounds(MatrixView base, int tree_pcs);
  struct Boxes {
    std::size_t n = 0;
    std::vector<float> box;  // per node: lo[P], hi[P]
  };
  Projection proj;                  // the streams' projection (proj.p axes, padded to P)
  int P = 0;
  Boxes levels[3];                  // supergroups, groups, blocks
  std::vector<std::int32_t> sid;    // base row of each slot of the streams' order (-1: padding)
  std::vector<float> soa;           // per group: its blocks' boxes coordinate-major (lo[kGroup], hi[kGroup] per axis)
  std::size_t head = 0;             // axes a scan decodes before it may stop: min(P, kEarlyAxes)
  std::vector<std::uint8_t> codes;  // per block: P x kBlock codes (code_at)
  std::vector<float> step;          // per block: its codes' step (metres), and 1 / step
  float tmax = 0.f;                 // bound of the query's grid positions' magnitude
  std::vector<float> err;           // per block: bound of |point - decoded point| (projected space)

 private:
  void order_blocks(std::int64_t n, const std::vector<float>& pts);
};

// The bounds every warm stream of a tree shares (built once per tree, read-only after: streams on
// several threads read them at once). Their projection keeps more principal axes (kStreamPcs)
// than the tree's: the extra axes carry little variance but much of the distance between a query
// and the points near its k-th neighbour, so the block lower bound lets far fewer points through to
// an exact measurement (a random read of a base row). Each block of kBlock slots (order_blocks: a kd
// split, so a block's points are near each other) keeps its tight box and its points as 8-bit codes
// on a grid from the box's low corner with one step for all axes (the widest axis over 255): point
// l, coordinate j ~ lo_j + code * step; err[b] bounds the distance between any point of the block
// and its decoded copy, so (decoded distance - err) is a lower bound of the projected (hence the
// true) distance by the triangle inequality. A block scan then reads a quarter of what the float
// copy would, over more coordinates, and measures on the integer grid (grid_dist2). Groups of kGroup
// blocks and supergroups of kGroup groups keep their boxes.
StreamBounds::StreamBounds(MatrixView base, int p) {
  // A base of few columns keeps all of them (what the residual carries is left out of the bound, and
  // the padding to whole registers costs the same); a wide one keeps the principal ones.
  const int axes = base.cols <= kAllAxesUpTo ? static_cast<int>(base.cols) : std::max(p, kStreamPcs);
  proj = Projection::fit(base, std::min(axes, static_cast<int>(kMaxAxes)), true);
  // Padded to whole registers with axes of zero width (box [0, 0], query 0: they add nothing).
  P = (proj.p + 7) / 8 * 8;
  const std::size_t Pz = static_cast<std::size_t>(P);
  std::vector<float> pts(static_cast<std::size_t>(base.rows) * Pz);  // projected base, row order
  for (std::int64_t i = 0; i < base.rows; ++i)
    proj.apply(base.row(i), pts.data() + static_cast<std::size_t>(i) * Pz);  // padding stays 0
  order_blocks(base.rows, pts);
  const std::int64_t nb = static_cast<std::int64_t>(sid.size()) / kBlock;
  const std::int64_t counts[3] = {(nb + kGroup * kGroup - 1) / (kGroup * kGroup), (nb + kGroup - 1) / kGroup, nb};
  for (int lv = 0; lv < 3; ++lv) {
    Boxes& L = levels[lv];
    const std::size_t n = static_cast<std::size_t>(counts[lv]);
    L.n = n;
    L.box.resize(n * 2 * Pz);
    for (std::size_t i = 0; i < n; ++i) {
      std::fill(L.box.begin() + i * 2 * Pz, L.box.begin() + i * 2 * Pz + Pz, kInf);
      std::fill(L.box.begin() + i * 2 * Pz + Pz, L.box.begin() + (i + 1) * 2 * Pz, -kInf);
    }
  }
  head = std::min(Pz, kEarlyAxes);
  codes.assign(static_cast<std::size_t>(nb) * kBlock * Pz, 0);
  err.assign(static_cast<std::size_t>(nb), 0.f);
  step.assign(static_cast<std::size_t>(nb) * 2, 0.f);
  // The query's grid positions are clamped to [-tmax, tmax]: then a sum of P squared differences
  // with codes (<= 255) stays in 32 bits.
  tmax = static_cast<float>(std::floor(std::sqrt(2147483647.0 / static_cast<double>(Pz)))) - 256.f;
  auto point = [&](std::int32_t id) { return pts.data() + static_cast<std::size_t>(id) * Pz; };
  // Boxes first: every level's, from the points of its blocks.
  for (std::int64_t b = 0; b < nb; ++b) {
    const std::int32_t* bid = sid.data() + b * kBlock;
    float* box[3] = {levels[0].box.data() + static_cast<std::size_t>(b / (kGroup * kGroup)) * 2 * Pz,
                     levels[1].box.data() + static_cast<std::size_t>(b / kGroup) * 2 * Pz,
                     levels[2].box.data() + static_cast<std::size_t>(b) * 2 * Pz};
    for (int l = 0; l < kBlock; ++l) {
      if (bid[l] < 0) continue;  // padding
      const float* v = point(bid[l]);
      for (std::size_t j = 0; j < Pz; ++j)
        for (float* bx : box) {
          bx[j] = std::min(bx[j], v[j]);
          bx[Pz + j] = std::max(bx[Pz + j], v[j]);
        }
    }
  }
  // A block of one repeated point has no width: its step is then a small part of the base's spread
  // (the supergroups' widest axis; any step decodes it exactly: every code is 0).
  float spread = 0.f;
  for (std::size_t i = 0; i < levels[0].n; ++i)
    for (std::size_t j = 0; j < Pz; ++j)
      spread = std::max(spread, levels[0].box[i * 2 * Pz + Pz + j] - levels[0].box[i * 2 * Pz + j]);
  const float min_step = spread > 0.f ? spread * 1e-4f * kInv255 : 1.f;
  // Then each block's codes on its own grid.
  for (std::int64_t b = 0; b < nb; ++b) {
    const std::int32_t* bid = sid.data() + b * kBlock;
    const float* lo = levels[2].box.data() + static_cast<std::size_t>(b) * 2 * Pz;
    const float* hi = lo + Pz;
    std::uint8_t* code = codes.data() + static_cast<std::size_t>(b) * kBlock * Pz;
    // One step for all axes (the widest axis over 255 codes), so that the decoded distance is the step
    // times a distance on an integer grid.
    float width = 0.f;
    for (std::size_t j = 0; j < Pz; ++j) width = std::max(width, hi[j] - lo[j]);
    const float s = std::max(width * kInv255, min_step);
    step[2 * static_cast<std::size_t>(b)] = s;
    step[2 * static_cast<std::size_t>(b) + 1] = 1.f / s;
    double worst = 0;
    for (int l = 0; l < kBlock; ++l) {
      if (bid[l] < 0) continue;
      double e2 = 0;
      for (std::size_t j = 0; j < Pz; ++j) {
        const float v = point(bid[l])[j];
        const float c = std::clamp(std::nearbyint((v - lo[j]) / s), 0.f, 255.f);
        code[code_at(j, static_cast<std::size_t>(l))] = static_cast<std::uint8_t>(c);
        // Against the exact decoded value lo + code * step.
        const double e = static_cast<double>(v) - (static_cast<double>(c) * s + lo[j]);
        e2 += e * e;
      }
      worst = std::max(worst, e2);
    }
    // Rounded up, with room for the float rounding of the scan's differences.
    err[static_cast<std::size_t>(b)] = static_cast<float>(std::sqrt(worst) * (1.0 + 1e-5)) + 1e-7f;
  }
  const std::size_t ng = levels[1].n;
  soa.assign(ng * Pz * 2 * kGroup, 0.f);
  for (std::size_t g = 0; g < ng; ++g)
    for (std::size_t l = 0; l < static_cast<std::size_t>(kGroup); ++l) {
      const std::size_t b = g * kGroup + l;
      for (std::size_t j = 0; j < Pz; ++j) {
        float* dst = soa.data() + (g * Pz + j) * 2 * kGroup + l;
        dst[0] = b < static_cast<std::size_t>(nb) ? levels[2].box[b * 2 * Pz + j] : kInf;
        dst[kGroup] = b < static_cast<std::size_t>(nb) ? levels[2].box[b * 2 * Pz + Pz + j] : -kInf;
      }
    }
}

// The stream's own slot order (sid: base row per slot, -1 padding the last block) from the
// projected base `pts` (row order, P floats a row): a kd split cut at the median of the widest
// coordinate into halves of whole blocks (of whole groups and supergroups while a half holds more
// than one), down to single blocks of kBlock. So a block, a group and a supergroup each are a
// subtree of the split, with a box of near points only. The tree's own slot order would not do: a
// leaf holds up to its leaf size of points in no particular order, so a block of its slots spans
// nearly the whole leaf's box, and the stream's bounds are that much looser.
void StreamBounds::order_blocks(std::int64_t n, const std::vector<float>& pts) {
  const std::size_t Pz = static_cast<std::size_t>(P);
  std::vector<std::int32_t> order(static_cast<std::size_t>(n));
  for (std::int64_t i = 0; i < n; ++i) order[static_cast<std::size_t>(i)] = static_cast<std::int32_t>(i);
  std::vector<float> mn(Pz), mx(Pz);
  // Iterative, so depth never depends on the base size: [lo, hi) ranges still to split.
  std::vector<std::pair<std::int64_t, std::int64_t>> todo{{0, n}};
  while (!todo.empty()) {
    const auto [lo, hi] = todo.back();
    todo.pop_back();
    if (hi - lo <= kBlock) continue;
    std::fill(mn.begin(), mn.end(), kInf);
    std::fill(mx.begin(), mx.end(), -kInf);
    for (std::int64_t i = lo; i < hi; ++i) {
      const float* v = pts.data() + static_cast<std::size_t>(order[static_cast<std::size_t>(i)]) * Pz;
      for (std::size_t j = 0; j < Pz; ++j) {
        mn[j] = std::min(mn[j], v[j]);
        mx[j] = std::max(mx[j], v[j]);
      }
    }
    std::size_t dim = 0;
    for (std::size_t j = 1; j < Pz; ++j)
      if (mx[j] - mn[j] > mx[dim] - mn[dim]) dim = j;
    const std::int64_t blocks = (hi - lo + kBlock - 1) / kBlock;
    const std::int64_t unit = blocks > 2 * kGroup * kGroup ? kGroup * kGroup : blocks > 2 * kGroup ? kGroup : 1;
    const std::int64_t left = ((blocks + 1) / 2 + unit - 1) / unit * unit;
    const std::int64_t mid = lo + left * kBlock;
    const auto coord = [&](std::int32_t id) { return pts[static_cast<std::size_t>(id) * Pz + dim]; };
    std::nth_element(order.begin() + lo, order.begin() + mid, order.begin() + hi,
                     [&](std::int32_t a, std::int32_t b) { return coord(a) < coord(b); });
    todo.emplace_back(lo, mid);
    todo.emplace_back(mid, hi);
  }
  const std::int64_t nb = (n + kBlock - 1) / kBlock;
  sid.assign(static_cast<std::size_t>(nb * kBlock), -1);
  std::copy(order.begin(), order.end(), sid.begin());
}


std::shared_ptr<const StreamBounds> StreamTree::stream_bounds() const {
  const std::lock_guard<std::mutex> lock(stream_mutex_);
  if (!stream_bounds_) stream_bounds_ = std::make_shared<const StreamBounds>(stream_base(), stream_projection().p);
  return stream_bounds_;
}

void StreamTree::forget_stream_bounds() {
  const std::lock_guard<std::mutex> lock(stream_mutex_);
  stream_bounds_.reset();
}

namespace {

// The warm stream's inner loops (box bounds, due lists, block scans on the integer grid), in two sets
// chosen once per stream: AVX2 + FMA under a function target attribute, run only when the CPU has it and
// POSEBENCH_SIMD allows it (search/simd.h), and portable scalar code. The rest of this file is built
// for the baseline target, so the search core runs on any x86-64 CPU (the `package` preset). Both sets
// compute valid lower bounds with the same slack, so a stream answers exactly on either; their bounds
// may differ in the last bits, which changes at most which nodes are measured, never the answer.
struct StreamKernels {
  // Squared distance from v[P] to the box lo[P], hi[P] (max(lo - v, v - hi, 0) per axis).
  float (*box_dist2)(const float* lo, const float* hi, const float* v, int P);
  // Bit i set when key[i] <= t, for i < kGroup.
  std::uint64_t (*due_mask)(const double* key, double t);
  // The kGroup boxes of a group, coordinate-major (p: per axis lo[kGroup], hi[kGroup]), to sq[P]: out[kGroup].
  void (*group_dist2)(const float* p, const float* sq, int P, float* out);
  // The query's grid positions on a block's grid (lo, 1 / step): tq[P / 2] (two int16 per axis pair,
  // axis 2i in the low half), and the squared rounding gaps summed over the head's H axes (g2[0]) and
  // the others (g2[1]).
  void (*grid_prep)(const float* sq, const float* lo, float inv_step, float tmax, std::size_t P, std::size_t H,
                    std::int32_t* tq, float* g2);
  // S[l] += sum over axis pairs p0 .. p1 - 1 of (code - T)^2, for the kBlock points of a block's codes.
  void (*grid_pairs)(const std::uint8_t* code, const std::int32_t* tq, std::size_t p0, std::size_t p1,
                     std::int32_t* S);
  // Bit l set when float(S[l]) <= lim, for l < kBlock; *mn = min S.
  std::uint64_t (*within)(const std::int32_t* S, float lim, std::int32_t* mn);
};

float box_dist2_scalar(const float* lo, const float* hi, const float* v, int P) {
  float s = 0.f;
  for (int j = 0; j < P; ++j) {
    const float o = std::max(std::max(lo[j] - v[j], v[j] - hi[j]), 0.f);
    s += o * o;
  }
  return s;
}

std::uint64_t due_mask_scalar(const double* key, double t) {
  std::uint64_t mask = 0;
  for (int v = 0; v < kGroup; ++v) mask |= static_cast<std::uint64_t>(key[v] <= t) << v;
  return mask;
}

void group_dist2_scalar(const float* p, const float* sq, int P, float* out) {
  float acc[kGroup] = {};
  for (int j = 0; j < P; ++j, p += 2 * kGroup) {
    const float qj = sq[j];
    for (int b = 0; b < kGroup; ++b) {
      const float o = std::max(std::max(p[b] - qj, qj - p[kGroup + b]), 0.f);
      acc[b] += o * o;
    }
  }
  std::copy(acc, acc + kGroup, out);
}

void grid_prep_scalar(const float* sq, const float* lo, float is, float tm, std::size_t P, std::size_t H,
                      std::int32_t* tq, float* g2) {
  g2[0] = g2[1] = 0.f;
  for (std::size_t j = 0; j < P; j += 2) {
    std::uint32_t pair = 0;
    for (std::size_t h = 0; h < 2; ++h) {
      const float t = (sq[j + h] - lo[j + h]) * is;
      const float T = std::min(std::max(std::nearbyint(t), -tm), tm);
      const float at = std::fabs(t);
      // 1e-6 |t| is far above the rounding of t (two float operations, and 1 / s rounded).
      const float g = at * 1e-6f + (at > tm ? 0.f : std::fabs(T - t));
      g2[j < H ? 0 : 1] += g * g;
      pair |= static_cast<std::uint32_t>(static_cast<std::uint16_t>(static_cast<std::int16_t>(T))) << (16 * h);
    }
    tq[j / 2] = static_cast<std::int32_t>(pair);
  }
}

void grid_pairs_scalar(const std::uint8_t* code, const std::int32_t* tq, std::size_t p0, std::size_t p1,
                       std::int32_t* S) {
  for (std::size_t pr = p0; pr < p1; ++pr) {
    const std::uint32_t pair = static_cast<std::uint32_t>(tq[pr]);
    const std::int32_t t0 = static_cast<std::int16_t>(pair & 0xffffu), t1 = static_cast<std::int16_t>(pair >> 16);
    const std::uint8_t* c = code + pr * 2 * kBlock;
    for (int l = 0; l < kBlock; ++l) {
      const std::int32_t d0 = c[2 * l] - t0, d1 = c[2 * l + 1] - t1;
      S[l] += d0 * d0 + d1 * d1;
    }
  }
}

std::uint64_t within_scalar(const std::int32_t* S, float lim, std::int32_t* mn) {
  std::uint64_t mask = 0;
  std::int32_t m = std::numeric_limits<std::int32_t>::max();
  for (int l = 0; l < kBlock; ++l) {
    m = std::min(m, S[l]);
    mask |= static_cast<std::uint64_t>(static_cast<float>(S[l]) <= lim) << l;
  }
  *mn = m;
  return mask;
}

constexpr StreamKernels kStreamScalar{box_dist2_scalar, due_mask_scalar,   group_dist2_scalar,
                                      grid_prep_scalar, grid_pairs_scalar, within_scalar};

#if POSEBENCH_STREAM_X86
#define POSEBENCH_STREAM_AVX2 __attribute__((target("avx2,fma")))

POSEBENCH_STREAM_AVX2 float box_dist2_avx2(const float* lo, const float* hi, const float* v, int P) {
  int j = 0;
  __m256 acc = _mm256_setzero_ps();
  for (; j + 8 <= P; j += 8) {
    const __m256 q8 = _mm256_loadu_ps(v + j);
    const __m256 o = _mm256_max_ps(_mm256_max_ps(_mm256_sub_ps(_mm256_loadu_ps(lo + j), q8),
                                                 _mm256_sub_ps(q8, _mm256_loadu_ps(hi + j))),
                                   _mm256_setzero_ps());
    acc = _mm256_fmadd_ps(o, o, acc);
  }
  alignas(32) float lanes[8];
  _mm256_store_ps(lanes, acc);
  float s = ((lanes[0] + lanes[1]) + (lanes[2] + lanes[3])) + ((lanes[4] + lanes[5]) + (lanes[6] + lanes[7]));
  for (; j < P; ++j) {
    const float o = std::max(std::max(lo[j] - v[j], v[j] - hi[j]), 0.f);
    s += o * o;
  }
  return s;
}

POSEBENCH_STREAM_AVX2 std::uint64_t due_mask_avx2(const double* key, double t) {
  const __m256d tv = _mm256_set1_pd(t);
  std::uint64_t mask = 0;
  for (int v = 0; v < kGroup; v += 4)
    mask |= static_cast<std::uint64_t>(_mm256_movemask_pd(_mm256_cmp_pd(_mm256_loadu_pd(key + v), tv, _CMP_LE_OQ)))
            << v;
  return mask;
}

POSEBENCH_STREAM_AVX2 void group_dist2_avx2(const float* p, const float* sq, int P, float* out) {
  __m256 acc[kGroup / 8];
  for (auto& a : acc) a = _mm256_setzero_ps();
  for (int j = 0; j < P; ++j, p += 2 * kGroup) {
    const __m256 qj = _mm256_set1_ps(sq[j]);
    for (int v = 0; v < kGroup / 8; ++v) {
      const __m256 o = _mm256_max_ps(_mm256_max_ps(_mm256_sub_ps(_mm256_loadu_ps(p + 8 * v), qj),
                                                   _mm256_sub_ps(qj, _mm256_loadu_ps(p + kGroup + 8 * v))),
                                     _mm256_setzero_ps());
      acc[v] = _mm256_fmadd_ps(o, o, acc[v]);
    }
  }
  for (int v = 0; v < kGroup / 8; ++v) _mm256_storeu_ps(out + 8 * v, acc[v]);
}

POSEBENCH_STREAM_AVX2 float hsum_avx2(__m256 v) {
  const __m128 a = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
  const __m128 c = _mm_add_ps(a, _mm_movehl_ps(a, a));
  return _mm_cvtss_f32(_mm_add_ss(c, _mm_shuffle_ps(c, c, 1)));
}

POSEBENCH_STREAM_AVX2 void grid_prep_avx2(const float* sq, const float* lo, float is, float tmax, std::size_t P,
                                          std::size_t H, std::int32_t* tq, float* g2out) {
  const __m256 isv = _mm256_set1_ps(is), tm = _mm256_set1_ps(tmax), absm = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fffffff));
  // 1e-6 |t| is far above the rounding of t (two float operations, and 1 / s rounded).
  const __m256 kround = _mm256_set1_ps(1e-6f);
  __m256 g2[2] = {_mm256_setzero_ps(), _mm256_setzero_ps()};
  for (std::size_t j = 0; j < P; j += 8) {
    const __m256 t = _mm256_mul_ps(_mm256_sub_ps(_mm256_loadu_ps(sq + j), _mm256_loadu_ps(lo + j)), isv);
    const __m256 r = _mm256_round_ps(t, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
    const __m256 T = _mm256_min_ps(_mm256_max_ps(r, _mm256_sub_ps(_mm256_setzero_ps(), tm)), tm);
    const __m256 at = _mm256_and_ps(t, absm);
    const __m256 clamped = _mm256_cmp_ps(at, tm, _CMP_GT_OQ);
    const __m256 g = _mm256_fmadd_ps(at, kround, _mm256_andnot_ps(clamped, _mm256_and_ps(_mm256_sub_ps(T, t), absm)));
    g2[j < H ? 0 : 1] = _mm256_fmadd_ps(g, g, g2[j < H ? 0 : 1]);
    const __m256i Ti = _mm256_cvtps_epi32(T);
    // 8 int32 -> 8 int16 in axis order (in range: no saturation) = 4 pairs, one int32 each.
    _mm_storeu_si128(reinterpret_cast<__m128i*>(tq + j / 2),
                     _mm_packs_epi32(_mm256_castsi256_si128(Ti), _mm256_extracti128_si256(Ti, 1)));
  }
  g2out[0] = hsum_avx2(g2[0]);
  g2out[1] = hsum_avx2(g2[1]);
}

POSEBENCH_STREAM_AVX2 void grid_pairs_avx2(const std::uint8_t* code, const std::int32_t* tq, std::size_t p0,
                                           std::size_t p1, std::int32_t* S) {
  // Pairs outer, 8 registers of points inner: 8 independent sums in flight.
  __m256i acc[kBlock / 8];
  for (int v = 0; v < kBlock / 8; ++v) acc[v] = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(S + 8 * v));
  for (std::size_t pr = p0; pr < p1; ++pr) {
    const __m256i tv = _mm256_set1_epi32(tq[pr]);
    const std::uint8_t* c = code + pr * 2 * kBlock;
    for (int v = 0; v < kBlock / 8; ++v) {
      const __m256i d = _mm256_sub_epi16(
          _mm256_cvtepu8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(c + 16 * v))), tv);
      acc[v] = _mm256_add_epi32(acc[v], _mm256_madd_epi16(d, d));
    }
  }
  for (int v = 0; v < kBlock / 8; ++v) _mm256_storeu_si256(reinterpret_cast<__m256i*>(S + 8 * v), acc[v]);
}

POSEBENCH_STREAM_AVX2 std::uint64_t within_avx2(const std::int32_t* S, float lim, std::int32_t* mn) {
  const __m256 limv = _mm256_set1_ps(lim);
  __m256i mnv = _mm256_set1_epi32(0x7fffffff);
  std::uint64_t within = 0;
  for (int v = 0; v < kBlock / 8; ++v) {
    const __m256i x = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(S + 8 * v));
    mnv = _mm256_min_epi32(mnv, x);
    within |= static_cast<std::uint64_t>(_mm256_movemask_ps(_mm256_cmp_ps(_mm256_cvtepi32_ps(x), limv, _CMP_LE_OQ)))
              << (8 * v);
  }
  alignas(32) std::int32_t m8[8];
  _mm256_store_si256(reinterpret_cast<__m256i*>(m8), mnv);
  *mn = *std::min_element(m8, m8 + 8);
  return within;
}

constexpr StreamKernels kStreamAvx2{box_dist2_avx2, due_mask_avx2,   group_dist2_avx2,
                                    grid_prep_avx2, grid_pairs_avx2, within_avx2};
#endif  // POSEBENCH_STREAM_X86

// The set for the active SIMD path: AVX2 for the AVX2 and AVX-512 paths (every CPU with AVX-512F has
// AVX2 and FMA, and supported() checked the CPU), scalar for POSEBENCH_SIMD=scalar or a CPU without.
const StreamKernels& stream_kernels() {
#if POSEBENCH_STREAM_X86
  if (simd::level() != simd::Level::Scalar && simd::supported(simd::Level::Avx2)) return kStreamAvx2;
#endif
  return kStreamScalar;
}

class TreeStream final : public StreamSearch {
 public:
  TreeStream(const Index& index, const StreamTree& tree, int k, const QueryParams* params, const StreamOptions& o)
      : index_(index), tree_(tree), proj_(tree.stream_projection()),
        base_(tree.stream_base()), k_(k), params_(params), opts_(o), p_(proj_.p), top_(k),
        qr_(static_cast<std::size_t>(p_)), prev_(static_cast<std::size_t>(k)),
        prev_q_(static_cast<std::size_t>(base_.cols)), mark_(static_cast<std::size_t>(base_.rows), 0),
        shared_(o.warm && o.kinetic ? tree.stream_bounds() : std::make_shared<const StreamBounds>()),
        sproj_(shared_->proj), P_(shared_->P), sid_(shared_->sid), soa_(shared_->soa), head_(shared_->head),
        codes_(shared_->codes), step_(shared_->step), tmax_(shared_->tmax), err_(shared_->err),
        sk_(stream_kernels()) {
    sq_.assign(static_cast<std::size_t>(P_), 0.f);
    tq_.assign(static_cast<std::size_t>(P_) / 2, 0);
    for (int lv = 0; lv < 3; ++lv) {
      const StreamBounds::Boxes& from = shared_->levels[lv];
      Level& L = levels_[lv];
      const std::size_t padded = (from.n + kGroup - 1) / kGroup * kGroup;
      L.n = from.n;
      L.box = from.box.data();
      L.key.assign(padded, kInf);  // the padding's: never due
      L.at.assign(padded, 0.0);
    }
    reset();  // every node unmeasured
  }

  void reset() override {
    unmark_seeds();
    for (Level& lv : levels_) std::fill(lv.key.begin(), lv.key.begin() + static_cast<std::ptrdiff_t>(lv.n), -kInf);
    have_prev_ = false;
  }

  void next(const float* q, std::int64_t* ids, float* dists, SearchStats* stats) override {
    SearchStats local;
    if (stats) local.trace = stats->trace;  // the cost pass (search/cost.h)
    try {
      validate_queries({q, 1, base_.cols}, base_.rows, base_.cols, k_, ids, dists, index_.spec() + " stream");
      answer(q, ids, dists, local);
    } catch (...) {
      reset();  // a failed query leaves no half-updated state: the next one starts cold
      throw;
    }
    if (stats) *stats += local;
  }

 private:
  // One level of the box hierarchy: supergroups (0), groups (1), blocks (2). Per node: its box in the
  // stream's projected space (lo[P], hi[P], shared: StreamBounds), and this stream's KEY: a lower bound b
  // of its points' distance to the query at which it was last measured, stored as b + path_ then, with
  // `at` = path_ then. Since the path since is at least the query's displacement and every bound here is
  // 1-Lipschitz in the query, key - path_ is a lower bound now (-inf: never measured).
  struct Level {
    std::size_t n = 0;             // nodes; key and at are padded to whole groups with +inf keys (never due)
    const float* box = nullptr;
    std::vector<double> key, at;
  };

  void answer(const float* q, std::int64_t* ids, float* dists, SearchStats& st) {
    const std::int64_t d = base_.cols;
    if (!opts_.warm || !have_prev_) {
      cold(q, ids, dists, st);
      return;
    }
    const double step = std::sqrt(static_cast<double>(simd::kernels().l2sq(q, prev_q_.data(), d)));
    path_ += step * (1.0 + 1e-5) + 1e-7;  // rounded up: keys must never decay too little
    if (step > kJump * prev_kth_) {
      cold(q, ids, dists, st);
      return;
    }
    if (!opts_.kinetic) {
      proj_.apply(q, qr_.data());
      seed(q, st);
      bounded_walk(q, ids, dists, st);
      return;
    }
    sproj_.apply(q, sq_.data());
    seed(q, st);
    kinetic(q, st);
    ++st.warm_queries;
    unmark_seeds();
    top_.write(ids, dists);
    remember(q, ids, dists);
  }

  void cold(const float* q, std::int64_t* ids, float* dists, SearchStats& st) {
    index_.search({q, 1, base_.cols}, k_, ids, dists, params_, &st);
    remember(q, ids, dists);
  }

  // Squared distance from the projected query to a box (lo[P], hi[P]): a lower bound of the projected
  // (hence the true) squared distance of every point in it. An empty box (lo = +inf) is infinitely far.
  float box_dist2(const float* box) const { return sk_.box_dist2(box, box + P_, sq_.data(), P_); }

  // Thresholds derived from the current k-th best, recomputed only when it changes (most nodes are
  // tested against the same value).
  void sync() {
    const float w = top_.worst();
    if (w == w_) return;
    w_ = w;
    bound_ = w * kPruneSlack;
    root_ = std::sqrt(bound_);
    thr_ = static_cast<double>(root_) * kKeySlack + 1e-6 + path_;
    inside_ = static_cast<double>(std::sqrt(w)) / kKeySlack;
  }
  // Key threshold: a node whose key exceeds it cannot hold a point that beats or ties the k-th best.
  double thr() {
    sync();
    return thr_;
  }
  // Key of a node whose lower bound is `lb` (true distance) now, rounded down.
  double key_at(float lb) const { return static_cast<double>(lb) * kInvKeySlack - 1e-6 + path_; }
  // Key of a node whose squared lower bound is d2 now (rounded down, as the trees' kPruneSlack allows).
  double key_of(float d2) const { return static_cast<double>(std::sqrt(d2)) * kKeyOfScale - 1e-6 + path_; }
  // True when a node measured at path length `at` is certainly still within the k-th distance: its
  // bound grew by at most the path since, so measuring it again could not prune it.
  bool inside(const Level& L, std::size_t i) {
    sync();
    return L.key[i] > -kInf && (L.key[i] - L.at[i]) * kKeySlack + (path_ - L.at[i]) < inside_;
  }
  // Measures node i's box unless it is inside; false when the box prunes it (its key renewed).
  bool box_passes(Level& L, std::size_t i, SearchStats& st) {
    if (inside(L, i)) return true;
    const float d2 = box_dist2(L.box + i * 2 * static_cast<std::size_t>(P_));
    ++st.nodes_visited;
    ++st.bound_evals;
    touch(st, L.box + i * 2 * static_cast<std::size_t>(P_), sizeof(float) * 2 * static_cast<std::size_t>(P_));
    L.key[i] = key_of(d2);
    L.at[i] = path_;
    return d2 <= bound_;
  }

  // The warm pass, top-down over the hierarchy, starting from the seeds' k-th distance: a node whose
  // key shows it too far is skipped untouched; otherwise its box is measured (children's data asked
  // for together first: they sit anywhere in a store larger than the caches), and the blocks reached
  // are scanned. Every point is thus either measured or covered by a lower bound above the k-th best.
  void kinetic(const float* q, SearchStats& st) {
    Level &S = levels_[0], &G = levels_[1], &B = levels_[2];
    const std::size_t P2 = 2 * static_cast<std::size_t>(P_);
    // A scan reads a block's codes from the start: only their first line is asked for ahead, and the
    // hardware's stream prefetch fetches the rest (asking for all of them, or the head's 16 lines, keeps
    // more misses in flight than the core has room for, and the prefetches themselves stall).
    const std::size_t code_stride = static_cast<std::size_t>(kBlock) * static_cast<std::size_t>(P_);
    w_ = -1.f;  // path_ moved: thresholds must be derived again
    for (std::size_t s = 0; s < S.n; ++s) {
      if (S.key[s] > thr() || !box_passes(S, s, st)) continue;
      // Children in two passes: the ones whose key lets them through are listed (4 keys to a
      // comparison, no branch on each: which way a key goes is unpredictable), and their data asked for
      // together.
      std::size_t gtodo[kGroup];
      const int ngt = due(G, s * kGroup, thr(), gtodo);
      for (int i = 0; i < ngt; ++i) prefetch_row(G.box + gtodo[i] * P2, static_cast<std::int64_t>(P2));
      for (int gi = 0; gi < ngt; ++gi) {
        const std::size_t g = gtodo[gi];
        if (G.key[g] > thr() || !box_passes(G, g, st)) continue;
        // Blocks in two passes: boxes first (asked for together), then the points of those that pass
        // (asked for together too, and only for them: most measured boxes prune).
        std::size_t todo[kGroup];
        float box_d2[kGroup];
        const int nt = due(B, g * kGroup, thr(), todo);
        alignas(32) float gd2[kGroup];
        const bool all = nt >= kGroupMeasure;
        if (all)
          group_dist2(g, gd2);
        else
          for (int i = 0; i < nt; ++i) prefetch_row(B.box + todo[i] * P2, static_cast<std::int64_t>(P2));
        int np = 0;
        for (int i = 0; i < nt; ++i) {
          const std::size_t b = todo[i];
          if (B.key[b] > thr()) continue;
          float d2 = 0.f;
          if (!inside(B, b)) {
            d2 = all ? gd2[b - g * kGroup] : box_dist2(B.box + b * P2);
            ++st.nodes_visited;
            ++st.bound_evals;
            touch(st, B.box + b * P2, sizeof(float) * P2);
            B.key[b] = key_of(d2);
            B.at[b] = path_;
            if (d2 > bound_) continue;
          }
          box_d2[np] = d2;
          todo[np++] = b;
          __builtin_prefetch(codes_.data() + b * code_stride, 0, 3);
        }
        for (int i = 0; i < np; ++i) {
          sync();
          if (box_d2[i] <= bound_) scan_block(q, todo[i], st);
        }
      }
    }
  }

  // Lists into out[] the children first .. first + kGroup - 1 of level L whose key is at most t (the
  // padding's +inf keys never are), ascending; returns how many.
  int due(const Level& L, std::size_t first, double t, std::size_t* out) const {
    std::uint64_t mask = sk_.due_mask(L.key.data() + first, t);
    int n = 0;
    for (; mask; mask &= mask - 1) out[n++] = first + static_cast<std::size_t>(__builtin_ctzll(mask));
    return n;
  }

  // Squared distances from the projected query to the boxes of group g's kGroup blocks at once, from
  // the group's coordinate-major copy of them (soa_), into out[kGroup]: cheaper than one at a time
  // once a few of them are due (a block past the base's end is infinitely far).
  void group_dist2(std::size_t g, float* out) const {
    sk_.group_dist2(soa_.data() + g * static_cast<std::size_t>(P_) * 2 * kGroup, sq_.data(), P_, out);
  }

  // A block scan. With the block's step s, point l decodes at lo + s c_l (codes c_l in 0..255), so its
  // decoded distance to the query is s |c_l - t| with t = (q - lo) / s: a distance on the integer grid
  // but for t. With T = t rounded (clamped to +-tmax_), |c_lj - t_j| >= |c_lj - T_j| - g_j axis by axis
  // (g_j = |T_j - t_j| unless clamped, when T_j is between c and t, plus t's own rounding), so by the
  // triangle inequality the decoded distance is at least s (sqrt(S_l) - |g|), S_l = sum_j (c_lj - T_j)^2:
  // exact in 32 bits, 16 squared differences to an integer multiply-add (two axes of 8 points). Then the
  // true distance is at least that minus err_ (the block's coding error).
  //
  // Fills S[kBlock] for the head's axes (the first head_), and when some point may still be within the
  // k-th best after them (most scanned blocks hold none, and the leading axes, which carry most of the
  // variance, usually show it), for all axes; returns |g| over the axes summed.
  float grid_dist2(std::size_t b, std::int32_t* S, float root) {
    const std::size_t P = static_cast<std::size_t>(P_), H = head_;
    const float* lo = levels_[2].box + b * 2 * P;
    const float s = step_[2 * b], is = step_[2 * b + 1];
    float g2[2];
    sk_.grid_prep(sq_.data(), lo, is, tmax_, P, H, tq_.data(), g2);
    const std::uint8_t* code = codes_.data() + b * kBlock * P;
    std::fill(S, S + kBlock, 0);
    sk_.grid_pairs(code, tq_.data(), 0, H / 2, S);
    const float gh = std::sqrt(g2[0]) * (1.f + 1e-6f);
    if (H == P) return gh;
    // Some point within after the head? (the same test scan_block makes, on partial sums)
    const float th = grid_limit(root, err_[b], s, gh);
    std::int32_t mn;
    if (sk_.within(S, th, &mn) == 0) return gh;
    sk_.grid_pairs(code, tq_.data(), H / 2, P / 2, S);
    return std::sqrt(g2[0] + g2[1]) * (1.f + 1e-6f);
  }

  // The largest grid sum S a point of a block (err e, step s, |g| = G) may have and still be within
  // distance `root` (the k-th best): s (sqrt(S) - G) - e <= root, with room for the rounding.
  static float grid_limit(float root, float e, float s, float G) {
    const float r = (root + e) / s + G;
    return r * r * (1.f + 1e-5f);
  }

  // A block's kBlock lower bounds (grid_dist2); points whose bound is within the k-th best (and not
  // seeds) are measured exactly. The block's key becomes its smallest bound.
  void scan_block(const float* q, std::size_t b, SearchStats& st) {
    const simd::Kernels& kern = simd::kernels();
    const std::int32_t* bid = sid_.data() + static_cast<std::int64_t>(b) * kBlock;
    const float e = err_[b], s = step_[2 * b];
    sync();
    alignas(64) std::int32_t S[kBlock];
    const float G = grid_dist2(b, S, root_);
    ++st.candidates;
    st.bound_evals += kBlock;
    if (st.trace) {
      st.trace->touch(codes_.data() + b * kBlock * static_cast<std::size_t>(P_), kBlock * static_cast<std::size_t>(P_));
      st.trace->touch(bid, sizeof(std::int32_t) * kBlock);
      st.trace->touch(step_.data() + 2 * b, 2 * sizeof(float));
      st.trace->touch(err_.data() + b, sizeof(float));
    }
    const float lim = grid_limit(root_, e, s, G);
    // The smallest sum and the lanes within the limit, 8 lanes to an instruction. A padding lane (the
    // last block only) decodes to a point of the block's box: counting it in the minimum can only lower
    // the key, which stays a lower bound; it is never measured. (Sums are below 2^31; as floats they are
    // rounded by 6e-8, which the limit's slack covers.)
    std::int32_t mn;
    std::uint64_t within = sk_.within(S, lim, &mn);
    int pass[kBlock];
    int np = 0;
    for (; within; within &= within - 1) {
      const int l = __builtin_ctzll(within);
      if (bid[l] < 0 || mark_[static_cast<std::size_t>(bid[l])]) continue;  // padding, or a seed
      pass[np++] = l;
      prefetch_row(base_.row(bid[l]), base_.cols);
    }
    Level& B = levels_[2];
    B.key[b] = key_at(std::max(0.f, (std::sqrt(static_cast<float>(mn)) * (1.f - 1e-6f) - G) * s - e));
    B.at[b] = path_;
    for (int i = 0; i < np; ++i) {
      const int l = pass[i];
      sync();
      if (static_cast<float>(S[l]) > grid_limit(root_, e, s, G)) continue;  // the k-th best moved in
      top_.push(kern.l2sq(q, base_.row(bid[l]), base_.cols), bid[l]);
      ++st.dist_evals;
      touch(st, base_.row(bid[l]), sizeof(float) * base_.cols);
    }
  }

  // The tree's own search, pruned from the start at the seeds' k-th best: k placeholders (that bound,
  // ids above every real id) stand in for them.
  void bounded_walk(const float* q, std::int64_t* ids, float* dists, SearchStats& st) {
    const float bound = top_.worst();
    unmark_seeds();
    top_.clear();
    for (int i = 0; i < k_; ++i) top_.push(bound, std::numeric_limits<std::int64_t>::max() - i);
    tree_.stream_search_bounded(q, qr_.data(), top_, st);
    top_.write(ids, dists);
    // Every placeholder is displaced by construction (the k seeds are at or under the bound); if one
    // were left, answer cold rather than return it.
    if (std::any_of(ids, ids + k_, [&](std::int64_t id) { return id < 0 || id >= base_.rows; }))
      index_.search({q, 1, base_.cols}, k_, ids, dists, params_, &st);
    remember(q, ids, dists);
  }

  // Seeds: the previous answer and each id's successor row (the next frame when the base stores clips
  // in order), measured exactly and marked (the block scan skips them: TopK must not see an id twice).
  void seed(const float* q, SearchStats& st) {
    unmark_seeds();
    top_.clear();
    const simd::Kernels& kern = simd::kernels();
    for (std::int64_t id : prev_)
      if (id + 1 < base_.rows) prefetch_row(base_.row(id + 1), base_.cols);
    auto add = [&](std::int64_t id) {
      if (id < 0 || id >= base_.rows || mark_[static_cast<std::size_t>(id)]) return;
      mark_[static_cast<std::size_t>(id)] = 1;
      seeds_.push_back(id);
      top_.push(kern.l2sq(q, base_.row(id), base_.cols), id);
      ++st.dist_evals;
      touch(st, base_.row(id), sizeof(float) * base_.cols);
    };
    for (std::int64_t id : prev_) add(id);
    for (std::int64_t id : prev_) add(id + 1);
  }

  void unmark_seeds() {
    for (std::int64_t id : seeds_) mark_[static_cast<std::size_t>(id)] = 0;
    seeds_.clear();
  }

  void remember(const float* q, const std::int64_t* ids, const float* dists) {
    std::copy(ids, ids + k_, prev_.begin());
    prev_kth_ = dists[k_ - 1];
    std::copy(q, q + base_.cols, prev_q_.begin());
    have_prev_ = true;
  }

  // Relative rounding allowance of keys (float bounds and steps, double sums): far above the errors.
  static constexpr double kKeySlack = 1.0 + 1e-4;
  // Multipliers for the keys (no division on the hot path): 1 / kKeySlack, and 1 / (sqrt(kPruneSlack)
  // kKeySlack) for a squared box bound, which the trees' slack allows to be that much too large.
  static constexpr double kInvKeySlack = 1.0 / kKeySlack;
  static inline const double kKeyOfScale = 1.0 / (std::sqrt(static_cast<double>(kPruneSlack)) * kKeySlack);

  const Index& index_;
  const StreamTree& tree_;
  const Projection& proj_;
  MatrixView base_;
  int k_;
  const QueryParams* params_;
  StreamOptions opts_;
  int p_;
  TopK top_;
  std::vector<float> qr_;  // query in the tree's projection (kinetic = false)
  std::vector<std::int64_t> prev_;
  std::vector<float> prev_q_;
  std::vector<char> mark_;  // per base row: 1 while it is a seed of the current query
  std::vector<std::int64_t> seeds_;
  // The tree's shared bounds (StreamBounds explains them), and names for their parts.
  std::shared_ptr<const StreamBounds> shared_;
  const Projection& sproj_;
  const int P_;
  const std::vector<std::int32_t>& sid_;
  const std::vector<float>& soa_;
  const std::size_t head_;
  const std::vector<std::uint8_t>& codes_;
  const std::vector<float>& step_;
  const float tmax_;
  const std::vector<float>& err_;
  const StreamKernels& sk_;  // the inner loops for the SIMD path active when the stream was opened
  // This stream's own state besides the answer's.
  Level levels_[3];
  std::vector<float> sq_;            // query in the stream's projection
  std::vector<std::int32_t> tq_;     // scan scratch: per axis pair, the query's two 16-bit grid positions
  // Thresholds from the k-th best w_ (sync()).
  float w_ = -1.f, bound_ = 0.f, root_ = 0.f;
  double thr_ = 0.0, inside_ = 0.0;
  double path_ = 0.0;  // length of the stream's path so far (sum of steps rounded up, metres)
  bool have_prev_ = false;
  double prev_kth_ = 0.0;  // k-th distance of the previous answer
};

}  // namespace

std::unique_ptr<StreamSearch> make_tree_stream(const Index& index, const StreamTree& tree, int k,
                                               const QueryParams* params, const StreamOptions& options) {
  return std::make_unique<TreeStream>(index, tree, k, params, options);
}

}  // namespace detail
}  // namespace posebench::search
