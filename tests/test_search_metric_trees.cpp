// vptree and spilltree beyond the exact sweeps of test_search_exact.cpp (which run their exact example
// specs: every vptree, spilltree at tau=0): the spill tree's recall floor on trajectory-like data with
// queries between frames and off the clips (observed values beside each floor) at fewer distances
// than its exact mode, each point returned once, budget=1 turning it back into the exact metric tree, the vp-tree pruning (far fewer distances than brute), determinism, and
// parameter validation. The floors on real poses are in test_search_realdata.cpp.
#include <algorithm>
#include <cmath>

#include "tests/search_testing.h"

using namespace posebench::search;
using namespace posebench::search::testing;

namespace {


TEST(SearchSpillTree, RecallFloorsAndSpillHappens) {
  const Matrix base = trajectories(40, 250, 0.f, 3);
  const Matrix near = take_rows(trajectories(40, 250, 0.5f, 3), 7, 200, 49);
  const Matrix off = take_rows(trajectories(40, 250, 0.5f, 3, 0.1f), 5, 200, 49);
  auto exact = make_index("spilltree(tau=0)");
  exact->build(base.view());
  auto index = make_index("spilltree(tau=0.3)");
  index->build(base.view());
  for (const auto& [name, q, floor, seen] :
       {std::tuple<const char*, const Matrix*, double, const char*>{"between frames", &near, 0.97, "observed 0.9945"},
        {"off the clips", &off, 0.96, "observed 0.988"}}) {
    const auto ref = reference_dists(base, *q, 10);
    SearchStats s, s0;
    const Result r = run(*index, *q, 10, nullptr, &s);
    run(*exact, *q, 10, nullptr, &s0);
    const double rec = recall(r, ref);
    EXPECT_GE(rec, floor) << name << ": " << seen << ", got " << rec;
    EXPECT_LT(rec, 1.0 + 1e-12);
    EXPECT_LT(s.dist_evals, s0.dist_evals) << name << ": defeatist search measures fewer points than the exact tree";
    for (std::size_t i = 0; i < r.ids.size(); ++i) {  // exact distances of what it returns, ascending
      ASSERT_GE(r.ids[i], 0);
      const std::int64_t qi = static_cast<std::int64_t>(i) / 10;
      double d2 = 0;
      for (int c = 0; c < 48; ++c) {
        const double x = double(q->values[qi * 48 + c]) - base.values[r.ids[i] * 48 + c];
        d2 += x * x;
      }
      EXPECT_NEAR(r.dists[i], std::sqrt(d2), 1e-5);
      if (i % 10) {
        EXPECT_LE(r.dists[i - 1], r.dists[i]);
        EXPECT_NE(r.ids[i - 1], r.ids[i]) << "a spilled point is returned once";
      }
    }
  }
}

TEST(SearchSpillTree, SmallLeavesStillGiveKDistinctNeighbours) {
  // leaf=1: a defeatist descent ends at one point, so every query needs the fallback into far sides
  // (skipping the overlap already seen) to collect k. k = n must return every row exactly once.
  const Matrix base = trajectories(3, 20, 0.f, 4), q = take_rows(trajectories(3, 20, 0.5f, 4, 0.05f), 1, 12, 5);
  auto index = make_index("spilltree(tau=0.3,leaf=1)");
  index->build(base.view());
  for (int k : {10, int(base.rows), int(base.rows) + 3}) {
    const Result r = run(*index, q, k);
    for (std::int64_t i = 0; i < q.rows; ++i) {
      std::vector<std::int64_t> got(r.ids.begin() + i * k, r.ids.begin() + (i + 1) * k);
      const std::int64_t found = std::min<std::int64_t>(k, base.rows);
      for (std::int64_t t = found; t < k; ++t) EXPECT_EQ(got[t], kNoId) << "k > n pads";
      got.resize(static_cast<std::size_t>(found));
      std::sort(got.begin(), got.end());
      EXPECT_EQ(std::adjacent_find(got.begin(), got.end()), got.end()) << "query " << i << " k=" << k << ": an id twice";
      EXPECT_GE(got.front(), 0) << "query " << i << " k=" << k << ": fewer than min(k, n) neighbours";
    }
  }
}

TEST(SearchSpillTree, BudgetOneIsTheExactMetricTree) {
  // With no room for a single copy no node spills: every node backtracks, whatever tau says.
  const Matrix base = trajectories(20, 150, 0.f, 8), q = take_rows(trajectories(20, 150, 0.5f, 8, 0.05f), 3, 100, 29);
  auto brute = make_index("brute"), tree = make_index("spilltree(tau=0.3,budget=1)");
  brute->build(base.view());
  tree->build(base.view());
  const Result want = run(*brute, q, 10), got = run(*tree, q, 10);
  EXPECT_EQ(got.ids, want.ids);
  EXPECT_EQ(got.dists, want.dists);
  EXPECT_FALSE(is_exact("spilltree(tau=0.3,budget=1)")) << "the registry promises exactness at tau=0 only";
  EXPECT_TRUE(is_exact("spilltree(tau=0)"));
}

TEST(SearchSpillTree, SeededAndDeterministic) { expect_seeded_builds_agree("spilltree(seed=7,tau=0.1)"); }

TEST(SearchSpillTree, RejectsBadParameters) {
  EXPECT_THROW(make_index("spilltree(tau=-0.1)"), SearchError);
  EXPECT_THROW(make_index("spilltree(tau=nan)"), SearchError);
  EXPECT_THROW(make_index("spilltree(rho=0.4)"), SearchError);
  EXPECT_THROW(make_index("spilltree(rho=1)"), SearchError);
  EXPECT_THROW(make_index("spilltree(budget=0.5)"), SearchError);
  EXPECT_THROW(make_index("spilltree(leaf=0)"), SearchError);
  EXPECT_THROW(make_index("spilltree(seed=-1)"), SearchError);
  EXPECT_THROW(make_index("spilltree(tau=wide)"), SearchError);
}

TEST(SearchVpTree, PrunesOnLowDimensionalData) {
  const Matrix base = trajectories(40, 250, 0.f, 3);
  const Matrix q = take_rows(trajectories(40, 250, 0.5f, 3), 7, 200, 49);
  auto index = make_index("vptree");
  index->build(base.view());
  SearchStats s;
  const Result r = run(*index, q, 10, nullptr, &s);
  expect_exact(r, reference_dists(base, q, 10), base, q, "vptree trajectories");
  EXPECT_LT(s.dist_evals, std::uint64_t(base.rows * q.rows) / 4) << "the triangle bounds must skip most of the base";
}

TEST(SearchVpTree, SeededAndDeterministic) { expect_seeded_builds_agree("vptree(seed=3)"); }

TEST(SearchVpTree, RejectsBadParameters) {
  EXPECT_THROW(make_index("vptree(leaf=0)"), SearchError);
  EXPECT_THROW(make_index("vptree(cands=0)"), SearchError);
  EXPECT_THROW(make_index("vptree(sample=0)"), SearchError);
  EXPECT_THROW(make_index("vptree(seed=-2)"), SearchError);
  auto index = make_index("vptree");
  index->build(random_matrix(50, 3, 1).view());
  EXPECT_THROW(index->make_query_params({{"threads", "-1"}}), SearchError);
  EXPECT_THROW(index->make_query_params({{"leaf", "3"}}), SearchError);
}

}  // namespace
