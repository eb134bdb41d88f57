// The peers share our input validation (bench/peers/peer_common.h -> search/common.h): the same
// overflow checks as tests/test_search_input.cpp, for every registered peer adapter.
#include "tests/input_validation_testing.h"

using namespace posebench::search;
using namespace posebench::search::testing;

namespace {

class EveryPeer : public ::testing::TestWithParam<std::string> {};

TEST_P(EveryPeer, RejectsBaseValuesWhoseSquaresOverflow) { expect_huge_base_rejected(GetParam()); }
TEST_P(EveryPeer, RejectsQueryValuesWhoseSquaresOverflow) { expect_huge_query_rejected(GetParam()); }

// Evaluated when tests are registered, after the adapters' static registration.
INSTANTIATE_TEST_SUITE_P(Peers, EveryPeer, ::testing::ValuesIn(methods_of("posebench", /*other=*/true)),
                         [](const ::testing::TestParamInfo<std::string>& info) {
                           std::string s = info.param;
                           for (auto& c : s)
                             if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                           return s;
                         });

}  // namespace
