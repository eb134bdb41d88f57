// Run-time choice of the distance kernels. The search core is compiled for the baseline x86-64 (or any
// other) target; the AVX-512 and AVX2 kernels are compiled with function target attributes and one of
// the three kernel sets is chosen once, at first use, from what the CPU supports. So one binary runs
// on any machine, and the fastest path it can take is taken.
//
//   POSEBENCH_SIMD=avx512|avx2|scalar  (environment) forces a path; asking for one the CPU (or this
//                                      build) lacks is a SearchError naming what is supported, not a
//                                      SIGILL. Unset or "auto": the best supported path.
//   set_level(l)                       switches the path from code (tests run the exact methods on
//                                      every supported path, benchmarks compare them).
//
// Exactness: on each path l2sq and l2sq_rows16 return bit-identical values (same operations in the same
// order), so every exact method agrees with brute force bit for bit ON THE SAME PATH. Different paths
// sum in different orders and may differ in the last bits.
// Threads: kernels() is a relaxed atomic load, safe from any thread. set_level() must not run while
// searches are in flight: a search straddling a switch could measure some candidates on one path and
// some on the other, and lose bit-identity with brute force.
#pragma once

#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

namespace posebench::search::simd {

enum class Level { Scalar = 0, Avx2 = 1, Avx512 = 2 };

/// "scalar", "avx2", "avx512": the spelling POSEBENCH_SIMD takes and result files record.
const char* name(Level level);
/// Parses a POSEBENCH_SIMD value; throws SearchError listing the valid ones.
Level parse_level(const std::string& text);
/// True if this build has the path compiled in and the CPU (and OS) can run it.
bool supported(Level level);
/// Every supported level, fastest first (scalar is always there).
std::vector<Level> supported_levels();
/// The active level (resolving POSEBENCH_SIMD on first use; throws SearchError if it names an
/// unsupported or unknown path).
Level level();
/// Makes `level` the active path; throws SearchError (naming the CPU's supported paths) if unsupported.
void set_level(Level level);

/// One path's kernels. Squared Euclidean distances; any d >= 1, no alignment needed.
struct Kernels {
  Level level;
  /// sum_j (a[j] - b[j])^2.
  float (*l2sq)(const float* a, const float* b, std::int64_t d);
  /// Squared distances from q to 16 rows (row r at rows + r * stride) into out[16], bit-identical to
  /// 16 calls of l2sq(q, row, d) on the same path.
  void (*l2sq_rows16)(const float* q, const float* rows, std::int64_t stride, std::int64_t d, float* out);
  /// l2sq_rows16 for nq queries (query i at q + i * q_stride) against the same 16 rows, into
  /// out[i * 16 + r]; bit-identical to l2sq_rows16. One call per block of a query tile, so brute force's
  /// scan pays the dispatch once per 16 x nq distances rather than once per 16.
  void (*l2sq_tile16)(const float* q, std::int64_t q_stride, int nq, const float* rows, std::int64_t stride,
                      std::int64_t d, float* out);
  /// out[l] = sum_j (blk[j * 16 + l] - qr[j])^2 for l < 16: squared distances of 16 points stored
  /// coordinate-major (a tree leaf block) over p coordinates. A lower bound, not bit-matched to l2sq.
  void (*partial16)(const float* blk, int p, const float* qr, float* out);
  /// partial16 over coordinates stored as IEEE binary16 (half) values in the same layout, 2 bytes each:
  /// out[l] = sum_j (half_to_float(blk[j * 16 + l]) - qr[j])^2. The conversion is exact on every path.
  void (*partial16_f16)(const std::uint16_t* blk, int p, const float* qr, float* out);
  /// Squared distances from qr to two axis-aligned boxes over p coordinates (a tree node's two
  /// children): box b has its lower corner at boxes + 2 b p and its upper corner at boxes + (2 b + 1) p;
  /// out[b] = sum_j max(lo_j - qr_j, qr_j - hi_j, 0)^2. A lower bound, not bit-matched across paths.
  void (*box2)(const float* boxes, int p, const float* qr, float* out);
};

/// IEEE binary16 <-> float: exact decoding (any correct decoder agrees with the hardware's), and an
/// encoding that rounds to nearest (ties away), flushes magnitudes below 2^-14 to a signed 0 and maps
/// magnitudes beyond 65504, infinities and NaN to infinity (sign kept): callers bound the error they
/// get from the decoded values, not from the rounding rule.
float half_to_float(std::uint16_t h);
std::uint16_t float_to_half(float f);

/// The kernels of `level` without switching the active path (micro-benchmarks, kernel tests); throws
/// SearchError like set_level() if unsupported.
const Kernels& kernels_for(Level level);

/// The level POSEBENCH_SIMD=`env_value` selects (nullptr, "" or "auto": the best supported one);
/// throws SearchError for an unknown or unsupported value. What the first use of kernels() applies.
Level level_from_env(const char* env_value);

namespace internal {
extern std::atomic<const Kernels*> active;
const Kernels& resolve();  // first use: level_from_env(getenv("POSEBENCH_SIMD"))
/// Tests only: treat every path above `highest` as unsupported (as on an older CPU), so the errors
/// and skips for missing paths can be checked on any machine. Restore with Level::Avx512.
void pretend_cpu_lacks_above(Level highest);
}  // namespace internal

/// The active path's kernels. Hot loops take this once and call through it.
inline const Kernels& kernels() {
  const Kernels* k = internal::active.load(std::memory_order_relaxed);
  return k ? *k : internal::resolve();
}

}  // namespace posebench::search::simd
