// Batch threads: every method of ours takes a `threads` query parameter, and a batch split over several
// OpenMP threads returns exactly (bit for bit) what one thread returns, with the same summed counters.
#include <omp.h>

#include "tests/search_testing.h"

using namespace posebench::search;
using namespace posebench::search::testing;

namespace {

std::vector<std::string> our_methods() {
  std::vector<std::string> out;
  for (const auto& m : registered_methods())
    if (m.library == "posebench") out.push_back(m.name);
  return out;
}

TEST(SearchThreads, EveryMethodOfOursTakesThreads) {
  for (const auto& name : our_methods()) {
    const MethodInfo& info = method_info(name);
    bool found = false;
    for (const auto& p : info.params) found |= p.name == "threads" && p.kind == ParamInfo::Kind::Query;
    EXPECT_TRUE(found) << name << " has no `threads` query parameter";
    auto index = make_index(name);
    EXPECT_THROW(index->make_query_params({{"threads", "-1"}}), SearchError) << name;
  }
}

TEST(SearchThreads, BatchOnFourThreadsIsBitIdenticalToOne) {
  // Low intrinsic dimension (6 latent coordinates mixed into 48), like poses.
  const Matrix latent = random_matrix(4000, 6, 11), mix = random_matrix(6, 48, 12);
  Matrix base{std::vector<float>(4000 * 48), 4000, 48};
  for (int i = 0; i < 4000; ++i)
    for (int j = 0; j < 48; ++j) {
      float s = 0;
      for (int l = 0; l < 6; ++l) s += latent.values[i * 6 + l] * mix.values[l * 48 + j];
      base.values[i * 48 + j] = s;
    }
  const Matrix q = random_matrix(301, 48, 13, 2.f);
  for (const auto& name : our_methods()) {
    auto index = make_index(name);
    index->build(base.view());
    const auto one = index->make_query_params({{"threads", "1"}});
    const auto four = index->make_query_params({{"threads", "4"}});
    SearchStats s1, s4;
    const Result r1 = run(*index, q, 10, one.get(), &s1);
    const Result r4 = run(*index, q, 10, four.get(), &s4);
    EXPECT_EQ(r1.ids, r4.ids) << name;
    EXPECT_EQ(r1.dists, r4.dists) << name;  // float ==: bit-identical
    EXPECT_EQ(s1.dist_evals, s4.dist_evals) << name;
    EXPECT_EQ(s1.nodes_visited, s4.nodes_visited) << name;
    EXPECT_EQ(s1.candidates, s4.candidates) << name;
  }
}

}  // namespace
