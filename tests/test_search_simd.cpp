// The run-time SIMD dispatch (search/simd.h): which paths exist, switching between them, and the errors
// for a path the CPU lacks or an unknown POSEBENCH_SIMD value (made checkable on any machine by
// pretending the CPU lacks the upper paths).
#include <gtest/gtest.h>

#include <limits>

#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "search/common.h"
#include "search/simd.h"

using namespace posebench::search;

namespace {

std::string message_of(void (*f)()) {
  try {
    f();
  } catch (const SearchError& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(SearchSimd, ScalarIsAlwaysThereAndTheActivePathIsSupported) {
  EXPECT_TRUE(simd::supported(simd::Level::Scalar));
  const auto levels = simd::supported_levels();
  ASSERT_FALSE(levels.empty());
  EXPECT_EQ(levels.back(), simd::Level::Scalar);
  EXPECT_TRUE(simd::supported(simd::level()));
  std::printf("active SIMD path: %s; supported:", simd::name(simd::level()));
  for (auto l : levels) std::printf(" %s", simd::name(l));
  std::printf("\n");
#if !defined(__x86_64__) && !defined(__i386__)
  EXPECT_EQ(levels.size(), 1u) << "a non-x86 build has the scalar path only";
#endif
}

TEST(SearchSimd, NamesRoundTripAndUnknownNamesAreErrors) {
  for (auto l : {simd::Level::Avx512, simd::Level::Avx2, simd::Level::Scalar})
    EXPECT_EQ(simd::parse_level(simd::name(l)), l);
  EXPECT_NE(message_of([] { simd::parse_level("sse9"); }).find("valid: avx512, avx2, scalar"), std::string::npos);
  EXPECT_NE(message_of([] { simd::level_from_env("AVX2"); }).find("POSEBENCH_SIMD: unknown SIMD path 'AVX2'"),
            std::string::npos);
}

TEST(SearchSimd, EnvironmentValueChoosesThePath) {
  const auto best = simd::supported_levels().front();
  EXPECT_EQ(simd::level_from_env(nullptr), best);
  EXPECT_EQ(simd::level_from_env(""), best);
  EXPECT_EQ(simd::level_from_env("auto"), best);
  for (auto l : simd::supported_levels()) EXPECT_EQ(simd::level_from_env(simd::name(l)), l);
}

TEST(SearchSimd, SetLevelSwitchesTheKernels) {
  const auto before = simd::level();
  for (auto l : simd::supported_levels()) {
    simd::set_level(l);
    EXPECT_EQ(simd::level(), l);
    EXPECT_EQ(simd::kernels().level, l);
    EXPECT_EQ(&simd::kernels(), &simd::kernels_for(l));
  }
  simd::set_level(before);
}

TEST(SearchSimd, Box2IsTheSquaredDistanceToEachBoxOnEveryPath) {
  // Widths around the vector sizes (tails of 1..15 lanes), queries inside, outside and on the faces.
  std::mt19937 rng(3);
  std::normal_distribution<float> g(0.f, 1.f);
  for (const int p : {1, 3, 7, 8, 9, 15, 16, 17, 24, 33})
    for (int trial = 0; trial < 20; ++trial) {
      std::vector<float> boxes(static_cast<std::size_t>(4 * p)), q(static_cast<std::size_t>(p));
      double want[2] = {0, 0};
      for (int b = 0; b < 2; ++b)
        for (int j = 0; j < p; ++j) {
          const float a = g(rng), c = g(rng);
          float& lo = boxes[2 * b * p + j];
          float& hi = boxes[(2 * b + 1) * p + j];
          lo = std::min(a, c);
          hi = std::max(a, c);
        }
      for (int j = 0; j < p; ++j) q[j] = trial % 5 == 0 ? boxes[j] : 1.5f * g(rng);  // on box 0's lower face
      for (int b = 0; b < 2; ++b)
        for (int j = 0; j < p; ++j) {
          const double lo = boxes[2 * b * p + j], hi = boxes[(2 * b + 1) * p + j];
          const double gap = std::max({lo - q[j], q[j] - hi, 0.0});
          want[b] += gap * gap;
        }
      for (auto l : simd::supported_levels()) {
        float out[2] = {-1.f, -1.f};
        simd::kernels_for(l).box2(boxes.data(), p, q.data(), out);
        for (int b = 0; b < 2; ++b)
          EXPECT_NEAR(out[b], want[b], 1e-5 * (1 + want[b])) << simd::name(l) << " p=" << p << " box " << b;
        if (trial % 5 == 0) {
          EXPECT_EQ(out[0], 0.f) << simd::name(l) << " p=" << p << ": a query on the box";
        }
      }
    }
}

// IEEE binary16 by hand-computed bit patterns, then round trips: the encoding lands within half a unit in the
// last place, the decoding is exact (every one of the 63,488 finite halves survives float and back).
TEST(SearchSimd, HalfConversionsMatchHandComputedBitsAndRoundTrip) {
  EXPECT_EQ(simd::float_to_half(1.0f), 0x3C00u);
  EXPECT_EQ(simd::float_to_half(-2.0f), 0xC000u);
  EXPECT_EQ(simd::float_to_half(0.5f), 0x3800u);
  EXPECT_EQ(simd::float_to_half(65504.f), 0x7BFFu);
  EXPECT_EQ(simd::float_to_half(1e6f), 0x7C00u);   // beyond the range: infinity
  EXPECT_EQ(simd::float_to_half(-1e6f), 0xFC00u);
  EXPECT_EQ(simd::float_to_half(1e-6f), 0x0000u);  // below the smallest normal: zero
  EXPECT_EQ(simd::float_to_half(1.0f + 1.0f / 1024), 0x3C01u);
  EXPECT_EQ(simd::half_to_float(0x3555u), 0.333251953125f);     // 1.0101010101b x 2^-2
  EXPECT_EQ(simd::half_to_float(0x0001u), std::ldexp(1.f, -24));  // the smallest subnormal
  EXPECT_EQ(simd::half_to_float(0x7C00u), std::numeric_limits<float>::infinity());
  for (std::uint32_t h = 0; h < 0x10000u; ++h) {
    if ((h & 0x7C00u) == 0x7C00u || (h & 0x7C00u) == 0) continue;  // infinities, NaN; subnormals flush to 0
    ASSERT_EQ(simd::float_to_half(simd::half_to_float(static_cast<std::uint16_t>(h))), h) << h;
  }
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-300.f, 300.f);
  for (int i = 0; i < 10000; ++i) {
    const float x = u(rng);
    if (std::abs(x) < 0x1p-14f) continue;
    const float back = simd::half_to_float(simd::float_to_half(x));
    EXPECT_LE(std::abs(back - x), std::abs(x) * 0x1p-11f * 1.0001f) << x;
  }
}

// The half kernel on every path against the same sum over hand-decoded halves, for widths around the vector sizes.
TEST(SearchSimd, HalfPartialKernelMatchesTheDecodedSum) {
  std::mt19937 rng(11);
  std::normal_distribution<float> g(0.f, 1.f);
  for (const int p : {1, 3, 8, 9, 16, 17, 33}) {
    std::vector<std::uint16_t> blk(static_cast<std::size_t>(16 * p));
    std::vector<float> q(static_cast<std::size_t>(p));
    for (auto& h : blk) h = simd::float_to_half(g(rng));
    for (auto& v : q) v = g(rng);
    for (int l = 0; l < 16; ++l) {
      double want = 0;
      for (int j = 0; j < p; ++j) {
        const double t = static_cast<double>(simd::half_to_float(blk[j * 16 + l])) - q[j];
        want += t * t;
      }
      for (auto lv : simd::supported_levels()) {
        float out[16];
        simd::kernels_for(lv).partial16_f16(blk.data(), p, q.data(), out);
        EXPECT_NEAR(out[l], want, 1e-5 * (1 + want)) << simd::name(lv) << " p=" << p << " lane " << l;
      }
    }
  }
}

TEST(SearchSimd, AnUnsupportedPathIsAClearErrorNotACrash) {
  const auto before = simd::level();
  simd::set_level(simd::Level::Scalar);
  simd::internal::pretend_cpu_lacks_above(simd::Level::Scalar);
  EXPECT_FALSE(simd::supported(simd::Level::Avx2));
  EXPECT_EQ(simd::supported_levels().size(), 1u);
  const std::string set = message_of([] { simd::set_level(simd::Level::Avx512); });
  EXPECT_NE(set.find("'avx512' is not supported"), std::string::npos) << set;
  EXPECT_NE(set.find("supported: scalar"), std::string::npos) << set;
  const std::string env = message_of([] { simd::level_from_env("avx2"); });
  EXPECT_NE(env.find("POSEBENCH_SIMD=avx2 asks for a path this"), std::string::npos) << env;
  EXPECT_NE(env.find("supported: scalar"), std::string::npos) << env;
  EXPECT_EQ(simd::level_from_env("auto"), simd::Level::Scalar);
  EXPECT_EQ(simd::level(), simd::Level::Scalar) << "a refused switch leaves the active path alone";
  simd::internal::pretend_cpu_lacks_above(simd::Level::Avx512);
  simd::set_level(before);
}

}  // namespace
