// Seeded random numbers that come out the same with every standard library.
//
// Why: the standard fixes the output of the engines (std::mt19937_64 gives the same sequence for a seed
// everywhere) but not of the distributions: std::uniform_int_distribution, std::uniform_real_distribution
// and std::normal_distribution differ between libstdc++, libc++ and MSVC, so a seeded index, subset or
// query set built on one toolchain would not be the one built on another. Everything seeded in the
// project draws through these functions, on top of an engine's raw 64-bit output.
//
// Engines: random::Engine (std::mt19937_64) for new code; SplitMix64 for the database builder, which
//   has used it from the start (its query sets depend on the exact sequence).
// Functions take any engine whose operator() returns 64 uniformly random bits.
// Threads: no shared state; an engine is not safe to share between threads without a lock.
// Portability: integer draws are exact everywhere; uniform doubles are exact (53-bit multiply by a power
//   of two); normal() calls std::log and std::cos, which IEEE 754 libms round to the same value in
//   practice but the standard does not promise to the last bit.
#pragma once

#include <cmath>
#include <cstdint>
#include <random>

namespace posebench::search::random {

using Engine = std::mt19937_64;

/// SplitMix64 (Steele, Lea & Flood, "Fast splittable pseudorandom number generators", OOPSLA 2014).
struct SplitMix64 {
  using result_type = std::uint64_t;
  std::uint64_t state;
  explicit SplitMix64(std::uint64_t seed) : state(seed) {}
  static constexpr result_type min() { return 0; }
  static constexpr result_type max() { return ~result_type{0}; }
  result_type operator()() {
    std::uint64_t z = (state += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }
};

/// Uniform in [0, 1): the top 53 bits of one draw, times 2^-53.
template <class G>
double uniform01(G& g) {
  return static_cast<double>(static_cast<std::uint64_t>(g()) >> 11) * 0x1.0p-53;
}

/// Uniform in [a, b).
template <class G>
double uniform(G& g, double a, double b) {
  return a + (b - a) * uniform01(g);
}

/// Uniform integer in [0, n), exactly unbiased: Lemire's multiply-shift with rejection ("Fast random
/// integer generation in an interval", ACM TOMACS 2019). n == 0 returns 0.
template <class G>
std::uint64_t uniform_below(G& g, std::uint64_t n) {
  if (n == 0) return 0;
  unsigned __int128 m = static_cast<unsigned __int128>(static_cast<std::uint64_t>(g())) * n;
  auto low = static_cast<std::uint64_t>(m);
  if (low < n) {
    const std::uint64_t threshold = (0 - n) % n;  // 2^64 mod n
    while (low < threshold) {
      m = static_cast<unsigned __int128>(static_cast<std::uint64_t>(g())) * n;
      low = static_cast<std::uint64_t>(m);
    }
  }
  return static_cast<std::uint64_t>(m >> 64);
}

/// Uniform integer in [lo, hi] (lo <= hi).
template <class G>
std::int64_t uniform_int(G& g, std::int64_t lo, std::int64_t hi) {
  const std::uint64_t span = static_cast<std::uint64_t>(hi) - static_cast<std::uint64_t>(lo) + 1;
  const std::uint64_t r = span == 0 ? static_cast<std::uint64_t>(g()) : uniform_below(g, span);  // span 0: full range
  return static_cast<std::int64_t>(static_cast<std::uint64_t>(lo) + r);
}

/// Standard normal N(0, 1): Box-Muller from two uniforms (u1 redrawn while it is 0), cosine branch
/// only, so each value depends on its own draws and nothing is cached between calls.
template <class G>
double normal(G& g) {
  double u1 = uniform01(g);
  while (u1 <= 0.0) u1 = uniform01(g);
  const double u2 = uniform01(g);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * 3.14159265358979323846 * u2);
}

}  // namespace posebench::search::random
