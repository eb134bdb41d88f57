// Input validation shared by every method of ours (search/common.h), through the registry, so a new
// method is covered without editing this file: values whose squared distances overflow float.
#include "tests/input_validation_testing.h"

using namespace posebench::search;
using namespace posebench::search::testing;

namespace {

class EveryMethod : public ::testing::TestWithParam<std::string> {};

TEST_P(EveryMethod, RejectsBaseValuesWhoseSquaresOverflow) { expect_huge_base_rejected(GetParam()); }
TEST_P(EveryMethod, RejectsQueryValuesWhoseSquaresOverflow) { expect_huge_query_rejected(GetParam()); }
TEST_P(EveryMethod, SearchesLargeValuesInsideTheLimit) { expect_large_values_searched(GetParam()); }

// Evaluated when tests are registered, after the methods' static registration.
INSTANTIATE_TEST_SUITE_P(Search, EveryMethod, ::testing::ValuesIn(methods_of("posebench")),
                         [](const ::testing::TestParamInfo<std::string>& info) { return info.param; });

TEST(SearchInput, LimitKeepsEverySquaredDistanceFinite) {
  for (std::int64_t d : {1, 3, 48, 96, 1000, 100000}) {
    const double m = detail::max_abs_value(d);
    // Two rows at +m and -m in every column: the largest squared distance the limit allows.
    const double worst = 4.0 * m * m * static_cast<double>(d);
    EXPECT_LT(worst, std::numeric_limits<float>::max() / 2) << "d=" << d;
    std::vector<float> a(static_cast<std::size_t>(d), static_cast<float>(m)), b(a.size(), -static_cast<float>(m));
    EXPECT_TRUE(std::isfinite(detail::l2sq(a.data(), b.data(), d))) << "d=" << d;
    EXPECT_GT(m, 1e15) << "d=" << d << ": the limit must stay far above any real feature value";
  }
}

TEST(SearchInput, ErrorNamesTheLimitAndTheDimension) {
  Matrix base = random_matrix(20, 48, 9);
  base.values[3 * 48] = 2e19f;
  auto index = make_index("brute");
  try {
    index->build(base.view());
    FAIL() << "accepted";
  } catch (const SearchError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("brute: base row 3, column 0 is 2e+19"), std::string::npos) << m;
    EXPECT_NE(m.find("d = 48"), std::string::npos) << m;
  }
}

}  // namespace
