// The run-time SIMD dispatch (search/simd.h): which paths exist, switching between them, and the errors
// for a path the CPU lacks or an unknown POSEBENCH_SIMD value (made checkable on any machine by
// pretending the CPU lacks the upper paths).
#include <gtest/gtest.h>

#include <cstdio>
#include <string>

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
