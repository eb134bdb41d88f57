// search/random.h pinned to values computed independently (a separate Python implementation of
// mt19937_64 and splitmix64 with the same formulas; its mt19937_64 passes the standard's 10000th-value
// check). A change to any draw changes seeded LSH tables, scaling subsets and query sets: this test
// catches it.
#include <gtest/gtest.h>

#include <cstdint>
#include <vector>

#include "search/random.h"

namespace prng = posebench::search::random;

TEST(PortableRandom, EngineIsTheStandardOne) {
  prng::Engine g(5489);
  g.discard(9999);
  EXPECT_EQ(g(), 9981545732273789042ULL);  // [rand.predef]: the 10000th value of a default mt19937_64
  prng::Engine h(1);
  EXPECT_EQ(h(), 2469588189546311528ULL);
  EXPECT_EQ(h(), 2516265689700432462ULL);
}

TEST(PortableRandom, Uniform01IsTheTop53Bits) {
  prng::Engine g(1);
  EXPECT_EQ(prng::uniform01(g), 0.13387664401253263);
  EXPECT_EQ(prng::uniform01(g), 0.13640703636619722);
  EXPECT_EQ(prng::uniform01(g), 0.4512149038445381);
  prng::Engine h(1);
  EXPECT_EQ(prng::uniform(h, 2.0, 4.0), 2.0 + 2.0 * 0.13387664401253263);
}

TEST(PortableRandom, UniformIntegersArePinned) {
  prng::Engine g(1);
  std::vector<std::uint64_t> got;
  for (int i = 0; i < 8; ++i) got.push_back(prng::uniform_below(g, 10));
  EXPECT_EQ(got, (std::vector<std::uint64_t>{1, 1, 4, 0, 3, 9, 4, 0}));
  // n just above 2^63: about half the draws are rejected, so this pins the rejection loop too.
  prng::Engine b(1);
  const std::uint64_t n = (1ULL << 63) + 12345;
  EXPECT_EQ(prng::uniform_below(b, n), 1234794094773157416ULL);
  EXPECT_EQ(prng::uniform_below(b, n), 1258132844850217914ULL);
  EXPECT_EQ(prng::uniform_below(b, n), 193914280475287882ULL);
  prng::Engine c(42);
  std::vector<std::int64_t> ints;
  for (int i = 0; i < 8; ++i) ints.push_back(prng::uniform_int(c, -5, 5));
  EXPECT_EQ(ints, (std::vector<std::int64_t>{3, 2, 3, -4, 4, -4, 1, -1}));
  EXPECT_EQ(prng::uniform_below(c, 1), 0u);
  EXPECT_EQ(prng::uniform_below(c, 0), 0u);
}

TEST(PortableRandom, NormalIsBoxMullerOnTheRawDraws) {
  // std::log / std::cos: equal to the last bit on IEEE libms in practice; DOUBLE_EQ allows 4 ulps.
  prng::Engine g(1);
  EXPECT_DOUBLE_EQ(prng::normal(g), 1.3128515289855622);
  EXPECT_DOUBLE_EQ(prng::normal(g), 1.250603921178122);
  EXPECT_DOUBLE_EQ(prng::normal(g), 1.2285219999610564);
  EXPECT_DOUBLE_EQ(prng::normal(g), 1.0957496171508987);
}

TEST(PortableRandom, SplitMix64KeepsTheDatabaseSequence) {
  prng::SplitMix64 g(1);
  EXPECT_EQ(g(), 10451216379200822465ULL);
  EXPECT_EQ(g(), 13757245211066428519ULL);
  prng::SplitMix64 h(1);
  EXPECT_DOUBLE_EQ(prng::normal(h), -0.028249746095854702);
  EXPECT_DOUBLE_EQ(prng::normal(h), -0.22791952286763514);
}
