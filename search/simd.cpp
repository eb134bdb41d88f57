// The three kernel sets behind search/simd.h and the choice between them.
//
// The AVX-512 and AVX2 kernels carry function target attributes instead of relying on -march: the rest
// of the binary stays baseline, and these functions run only after __builtin_cpu_supports said the CPU
// (and OS) can execute them. Within one set, l2sq_rows16 does per row exactly the operations of l2sq,
// in the same order, so the two are bit-identical and exact methods match brute force bit for bit.
#include "search/simd.h"

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <string>

#include "search/index.h"

#if defined(__x86_64__) || defined(__i386__)
#define POSEBENCH_SIMD_X86 1
#include <cpuid.h>
#include <immintrin.h>
#else
#define POSEBENCH_SIMD_X86 0
#endif

namespace posebench::search::simd {
namespace {

constexpr int kLanes = 16;

// ---------------------------------------------------------------------------------------------
// Scalar: portable C++, one running sum in column order.

float l2sq_scalar(const float* a, const float* b, std::int64_t d) {
  float r = 0.f;
  for (std::int64_t j = 0; j < d; ++j) {
    const float x = a[j] - b[j];
    r += x * x;
  }
  return r;
}

void l2sq_rows16_scalar(const float* q, const float* rows, std::int64_t stride, std::int64_t d, float* out) {
  for (int r = 0; r < kLanes; ++r) out[r] = l2sq_scalar(q, rows + r * stride, d);
}

void l2sq_tile16_scalar(const float* q, std::int64_t q_stride, int nq, const float* rows, std::int64_t stride,
                        std::int64_t d, float* out) {
  for (int i = 0; i < nq; ++i) l2sq_rows16_scalar(q + i * q_stride, rows, stride, d, out + i * kLanes);
}

void partial16_scalar(const float* blk, int p, const float* qr, float* out) {
  for (int l = 0; l < kLanes; ++l) out[l] = 0.f;
  for (int j = 0; j < p; ++j)
#pragma omp simd
    for (int l = 0; l < kLanes; ++l) {
      const float t = blk[j * kLanes + l] - qr[j];
      out[l] += t * t;
    }
}

void partial16_f16_scalar(const std::uint16_t* blk, int p, const float* qr, float* out) {
  for (int l = 0; l < kLanes; ++l) out[l] = 0.f;
  for (int j = 0; j < p; ++j)
    for (int l = 0; l < kLanes; ++l) {
      const float t = half_to_float(blk[j * kLanes + l]) - qr[j];
      out[l] += t * t;
    }
}

void box2_scalar(const float* boxes, int p, const float* qr, float* out) {
  for (int b = 0; b < 2; ++b) {
    const float* lo = boxes + 2 * b * p;
    const float* hi = lo + p;
    float s = 0.f;
    for (int j = 0; j < p; ++j) {
      const float g = std::max(std::max(lo[j] - qr[j], qr[j] - hi[j]), 0.f);
      s += g * g;
    }
    out[b] = s;
  }
}

constexpr Kernels kScalar{Level::Scalar,      l2sq_scalar,      l2sq_rows16_scalar,
                          l2sq_tile16_scalar, partial16_scalar, partial16_f16_scalar, box2_scalar};

#if POSEBENCH_SIMD_X86
// ---------------------------------------------------------------------------------------------
// AVX2 + FMA: two 8-lane accumulators over 16-column chunks, one over a last 8-column chunk, a fixed
// horizontal sum, then the scalar tail.

#define POSEBENCH_TARGET_AVX2 __attribute__((target("avx2,fma,f16c")))

POSEBENCH_TARGET_AVX2 float l2sq_avx2(const float* a, const float* b, std::int64_t d) {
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
  const __m256 s = _mm256_add_ps(acc0, acc1);
  __m128 h = _mm_add_ps(_mm256_castps256_ps128(s), _mm256_extractf128_ps(s, 1));
  h = _mm_add_ps(h, _mm_movehl_ps(h, h));
  h = _mm_add_ss(h, _mm_movehdup_ps(h));
  float r = _mm_cvtss_f32(h);
  for (; j < d; ++j) {
    const float x = a[j] - b[j];
    r += x * x;
  }
  return r;
}

POSEBENCH_TARGET_AVX2 void l2sq_rows16_avx2(const float* q, const float* rows, std::int64_t stride, std::int64_t d,
                                            float* out) {
  for (int r = 0; r < kLanes; ++r) out[r] = l2sq_avx2(q, rows + r * stride, d);
}

POSEBENCH_TARGET_AVX2 void l2sq_tile16_avx2(const float* q, std::int64_t q_stride, int nq, const float* rows,
                                            std::int64_t stride, std::int64_t d, float* out) {
  for (int i = 0; i < nq; ++i) l2sq_rows16_avx2(q + i * q_stride, rows, stride, d, out + i * kLanes);
}

POSEBENCH_TARGET_AVX2 void partial16_avx2(const float* blk, int p, const float* qr, float* out) {
  __m256 lo = _mm256_setzero_ps(), hi = _mm256_setzero_ps();
  for (int j = 0; j < p; ++j) {
    const __m256 qj = _mm256_set1_ps(qr[j]);
    const __m256 tl = _mm256_sub_ps(_mm256_loadu_ps(blk + j * kLanes), qj);
    const __m256 th = _mm256_sub_ps(_mm256_loadu_ps(blk + j * kLanes + 8), qj);
    lo = _mm256_fmadd_ps(tl, tl, lo);
    hi = _mm256_fmadd_ps(th, th, hi);
  }
  _mm256_storeu_ps(out, lo);
  _mm256_storeu_ps(out + 8, hi);
}

POSEBENCH_TARGET_AVX2 void partial16_f16_avx2(const std::uint16_t* blk, int p, const float* qr, float* out) {
  __m256 lo = _mm256_setzero_ps(), hi = _mm256_setzero_ps();
  for (int j = 0; j < p; ++j) {
    const __m256 qj = _mm256_set1_ps(qr[j]);
    const __m256i h = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(blk + j * kLanes));
    const __m256 tl = _mm256_sub_ps(_mm256_cvtph_ps(_mm256_castsi256_si128(h)), qj);
    const __m256 th = _mm256_sub_ps(_mm256_cvtph_ps(_mm256_extracti128_si256(h, 1)), qj);
    lo = _mm256_fmadd_ps(tl, tl, lo);
    hi = _mm256_fmadd_ps(th, th, hi);
  }
  _mm256_storeu_ps(out, lo);
  _mm256_storeu_ps(out + 8, hi);
}

// Eight coordinates at a time, a masked load for the tail (the padding lanes read as 0 - 0: no gap).
POSEBENCH_TARGET_AVX2 void box2_avx2(const float* boxes, int p, const float* qr, float* out) {
  alignas(32) static const std::int32_t kMask[16] = {-1, -1, -1, -1, -1, -1, -1, -1, 0, 0, 0, 0, 0, 0, 0, 0};
  const __m256 zero = _mm256_setzero_ps();
  for (int b = 0; b < 2; ++b) {
    const float* lo = boxes + 2 * b * p;
    const float* hi = lo + p;
    __m256 acc = zero;
    for (int j = 0; j < p; j += 8) {
      const __m256i m = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(kMask + 8 - std::min(8, p - j)));
      const __m256 q = _mm256_maskload_ps(qr + j, m);
      const __m256 g = _mm256_max_ps(_mm256_max_ps(_mm256_sub_ps(_mm256_maskload_ps(lo + j, m), q),
                                                   _mm256_sub_ps(q, _mm256_maskload_ps(hi + j, m))),
                                     zero);
      acc = _mm256_fmadd_ps(g, g, acc);
    }
    const __m128 h = _mm_add_ps(_mm256_castps256_ps128(acc), _mm256_extractf128_ps(acc, 1));
    const __m128 h2 = _mm_add_ps(h, _mm_movehl_ps(h, h));
    out[b] = _mm_cvtss_f32(_mm_add_ss(h2, _mm_shuffle_ps(h2, h2, 1)));
  }
}

constexpr Kernels kAvx2{Level::Avx2,      l2sq_avx2,      l2sq_rows16_avx2,   l2sq_tile16_avx2,
                        partial16_avx2,   partial16_f16_avx2, box2_avx2};

// ---------------------------------------------------------------------------------------------
// AVX-512: one 16-lane accumulator per row, a masked tail for any d, and in l2sq_rows16 one
// transpose-reduce of 16 accumulators (about 3 instructions per row instead of a horizontal sum each,
// which is what makes brute force's scan fast).

#define POSEBENCH_TARGET_AVX512 __attribute__((target("avx512f,avx512bw,avx512vl")))

// Horizontal sum of 16 floats, in exactly the order l2sq_rows16's transpose-reduce uses (pairs within
// each 128-bit lane, then the lanes as (L0+L1)+(L2+L3)), so the two kernels return bit-identical values.
// (Built from permutes and masked shuffles: GCC 12's _mm512_reduce_add_ps and unmasked shuffles trip
// -Wmaybe-uninitialized.)
POSEBENCH_TARGET_AVX512 inline float hsum512(__m512 v) {
  const __m512 t = _mm512_add_ps(v, _mm512_maskz_permute_ps(0xFFFF, v, _MM_SHUFFLE(1, 0, 3, 2)));
  const __m512 u = _mm512_add_ps(t, _mm512_maskz_permute_ps(0xFFFF, t, _MM_SHUFFLE(2, 3, 0, 1)));
  const __m512 w = _mm512_add_ps(u, _mm512_maskz_shuffle_f32x4(0xFFFF, u, u, _MM_SHUFFLE(2, 3, 0, 1)));
  const __m512 z = _mm512_add_ps(w, _mm512_maskz_shuffle_f32x4(0xFFFF, w, w, _MM_SHUFFLE(1, 0, 3, 2)));
  return _mm_cvtss_f32(_mm512_maskz_extractf32x4_ps(0xF, z, 0));
}

POSEBENCH_TARGET_AVX512 float l2sq_avx512(const float* a, const float* b, std::int64_t d) {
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
}

// always_inline: l2sq_tile16 runs it once per query of a tile, and a call per query costs a visible
// share of brute force's scan.
POSEBENCH_TARGET_AVX512 __attribute__((always_inline)) inline void l2sq_rows16_avx512(const float* q, const float* rows,
                                                                                     std::int64_t stride,
                                                                                     std::int64_t d, float* out) {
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
    w[i] = _mm512_add_ps(_mm512_maskz_unpacklo_ps(0xFFFF, acc[2 * i], acc[2 * i + 1]),
                         _mm512_maskz_unpackhi_ps(0xFFFF, acc[2 * i], acc[2 * i + 1]));
  __m512 x4[4];
  for (int i = 0; i < 4; ++i) {
    const __m512d a = _mm512_castps_pd(w[2 * i]), b = _mm512_castps_pd(w[2 * i + 1]);
    x4[i] = _mm512_add_ps(_mm512_castpd_ps(_mm512_maskz_unpacklo_pd(0xFF, a, b)),
                          _mm512_castpd_ps(_mm512_maskz_unpackhi_pd(0xFF, a, b)));
  }
  const __m512 s01 = _mm512_add_ps(_mm512_maskz_shuffle_f32x4(0xFFFF, x4[0], x4[1], 0x88),
                                   _mm512_maskz_shuffle_f32x4(0xFFFF, x4[0], x4[1], 0xDD));
  const __m512 s23 = _mm512_add_ps(_mm512_maskz_shuffle_f32x4(0xFFFF, x4[2], x4[3], 0x88),
                                   _mm512_maskz_shuffle_f32x4(0xFFFF, x4[2], x4[3], 0xDD));
  _mm512_storeu_ps(out, _mm512_add_ps(_mm512_maskz_shuffle_f32x4(0xFFFF, s01, s23, 0x88),
                                      _mm512_maskz_shuffle_f32x4(0xFFFF, s01, s23, 0xDD)));
}

POSEBENCH_TARGET_AVX512 void l2sq_tile16_avx512(const float* q, std::int64_t q_stride, int nq, const float* rows,
                                                std::int64_t stride, std::int64_t d, float* out) {
  for (int i = 0; i < nq; ++i) l2sq_rows16_avx512(q + i * q_stride, rows, stride, d, out + i * kLanes);
}

POSEBENCH_TARGET_AVX512 void partial16_avx512(const float* blk, int p, const float* qr, float* out) {
  __m512 acc = _mm512_setzero_ps();
  for (int j = 0; j < p; ++j) {
    const __m512 t = _mm512_sub_ps(_mm512_loadu_ps(blk + j * kLanes), _mm512_set1_ps(qr[j]));
    acc = _mm512_fmadd_ps(t, t, acc);
  }
  _mm512_storeu_ps(out, acc);
}

POSEBENCH_TARGET_AVX512 void partial16_f16_avx512(const std::uint16_t* blk, int p, const float* qr, float* out) {
  __m512 acc = _mm512_setzero_ps();
  for (int j = 0; j < p; ++j) {
    const __m256i h = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(blk + j * kLanes));
    const __m512 t = _mm512_sub_ps(_mm512_cvtph_ps(h), _mm512_set1_ps(qr[j]));
    acc = _mm512_fmadd_ps(t, t, acc);
  }
  _mm512_storeu_ps(out, acc);
}

// Sixteen coordinates at a time with a masked tail.
POSEBENCH_TARGET_AVX512 void box2_avx512(const float* boxes, int p, const float* qr, float* out) {
  const __m512 zero = _mm512_setzero_ps();
  for (int b = 0; b < 2; ++b) {
    const float* lo = boxes + 2 * b * p;
    const float* hi = lo + p;
    __m512 acc = zero;
    for (int j = 0; j < p; j += 16) {
      const __mmask16 m = static_cast<__mmask16>(p - j >= 16 ? 0xFFFF : (1u << (p - j)) - 1u);
      const __m512 q = _mm512_maskz_loadu_ps(m, qr + j);
      const __m512 g = _mm512_max_ps(_mm512_max_ps(_mm512_sub_ps(_mm512_maskz_loadu_ps(m, lo + j), q),
                                                   _mm512_sub_ps(q, _mm512_maskz_loadu_ps(m, hi + j))),
                                     zero);
      acc = _mm512_fmadd_ps(g, g, acc);
    }
    out[b] = hsum512(acc);
  }
}

constexpr Kernels kAvx512{Level::Avx512,      l2sq_avx512,          l2sq_rows16_avx512, l2sq_tile16_avx512,
                          partial16_avx512, partial16_f16_avx512, box2_avx512};
#endif  // POSEBENCH_SIMD_X86

const Kernels& table(Level level) {
  switch (level) {
#if POSEBENCH_SIMD_X86
    case Level::Avx512:
      return kAvx512;
    case Level::Avx2:
      return kAvx2;
#endif
    default:
      return kScalar;
  }
}

std::string supported_list() {
  std::string s;
  for (Level l : supported_levels()) s += (s.empty() ? "" : ", ") + std::string(name(l));
  return s;
}

}  // namespace

float half_to_float(std::uint16_t h) {
  const std::uint32_t sign = static_cast<std::uint32_t>(h & 0x8000u) << 16;
  const int exp = (h >> 10) & 0x1F;
  const std::uint32_t man = h & 0x3FFu;
  float mag;
  if (exp == 0) mag = std::ldexp(static_cast<float>(man), -24);             // zero and subnormals
  else if (exp == 31) mag = man ? std::numeric_limits<float>::quiet_NaN() : std::numeric_limits<float>::infinity();
  else mag = std::ldexp(static_cast<float>(man | 0x400u), exp - 25);       // 1.man × 2^(exp - 15)
  std::uint32_t bits;
  std::memcpy(&bits, &mag, sizeof bits);
  bits |= sign;
  float out;
  std::memcpy(&out, &bits, sizeof out);
  return out;
}

std::uint16_t float_to_half(float f) {
  const std::uint16_t sign = std::signbit(f) ? 0x8000u : 0u;
  const float a = std::fabs(f);
  if (!(a <= 65504.f)) return sign | 0x7C00u;  // beyond the largest half, infinity or NaN
  if (a < 0x1p-14f) return sign;               // below the smallest normal half
  int e = 0;
  const float m = std::frexp(a, &e);           // a = m × 2^e, m in [0.5, 1)
  auto man = static_cast<std::uint32_t>(std::lround(std::ldexp(m, 11)));  // 11 significant bits, 1024..2048
  if (man == 2048u) man = 1024u, ++e;
  if (e - 1 + 15 > 30) return sign | 0x7C00u;
  return static_cast<std::uint16_t>(sign | static_cast<std::uint32_t>(e - 1 + 15) << 10 | (man & 0x3FFu));
}

const char* name(Level level) {
  switch (level) {
    case Level::Avx512:
      return "avx512";
    case Level::Avx2:
      return "avx2";
    case Level::Scalar:
      break;
  }
  return "scalar";
}

Level parse_level(const std::string& text) {
  for (Level l : {Level::Avx512, Level::Avx2, Level::Scalar})
    if (text == name(l)) return l;
  throw SearchError("unknown SIMD path '" + text + "'; valid: avx512, avx2, scalar (or auto)");
}

namespace internal {
std::atomic<int> cpu_cap{static_cast<int>(Level::Avx512)};
void pretend_cpu_lacks_above(Level highest) { cpu_cap.store(static_cast<int>(highest)); }
}  // namespace internal

#if POSEBENCH_SIMD_X86
// The half conversions of the AVX2 kernels (every AVX2 CPU has them); asked of CPUID because clang's
// __builtin_cpu_supports does not know "f16c".
static bool has_f16c() {
  unsigned a = 0, b = 0, c = 0, d = 0;
  return __get_cpuid(1, &a, &b, &c, &d) && (c & bit_F16C) != 0;
}
#endif

bool supported(Level level) {
  if (static_cast<int>(level) > internal::cpu_cap.load()) return false;
  switch (level) {
    case Level::Scalar:
      return true;
#if POSEBENCH_SIMD_X86
    case Level::Avx2:
      __builtin_cpu_init();  // may run before libgcc's own constructor has filled in the CPU model
      return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") && has_f16c();
    case Level::Avx512:
      __builtin_cpu_init();
      return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
             __builtin_cpu_supports("avx512vl");
#endif
    default:
      return false;
  }
}

std::vector<Level> supported_levels() {
  std::vector<Level> out;
  for (Level l : {Level::Avx512, Level::Avx2, Level::Scalar})
    if (supported(l)) out.push_back(l);
  return out;
}

const Kernels& kernels_for(Level level) {
  if (!supported(level))
    throw SearchError(std::string("SIMD path '") + name(level) + "' is not supported by this " +
                      (POSEBENCH_SIMD_X86 ? "CPU" : "build (x86 paths need an x86 target)") +
                      "; supported: " + supported_list());
  return table(level);
}

Level level() { return kernels().level; }

Level level_from_env(const char* env) {
  if (env == nullptr || *env == '\0' || std::string(env) == "auto") return supported_levels().front();
  Level wanted;
  try {
    wanted = parse_level(env);
  } catch (const SearchError& e) {
    throw SearchError(std::string("POSEBENCH_SIMD: ") + e.what());
  }
  if (!supported(wanted))
    throw SearchError(std::string("POSEBENCH_SIMD=") + env + " asks for a path this " +
                      (POSEBENCH_SIMD_X86 ? "CPU" : "build") + " cannot run; supported: " + supported_list());
  return wanted;
}

void set_level(Level level) { internal::active.store(&kernels_for(level), std::memory_order_relaxed); }

namespace internal {

std::atomic<const Kernels*> active{nullptr};

const Kernels& resolve() {
  // Resolved once; a throwing initialiser is retried (and throws again) on the next call.
  static const Kernels* const chosen = &table(level_from_env(std::getenv("POSEBENCH_SIMD")));
  const Kernels* expected = nullptr;
  active.compare_exchange_strong(expected, chosen, std::memory_order_relaxed);  // an earlier set_level() wins
  return *active.load(std::memory_order_relaxed);
}

}  // namespace internal
}  // namespace posebench::search::simd
