// lsh: recall floors on clustered low-dimensional data (observed values beside each floor), determinism
// under a fixed seed, more probes never losing candidates, exact distances for what it returns, and
// parameter validation.
#include <cmath>

#include "tests/search_testing.h"

using namespace posebench::search;
using namespace posebench::search::testing;

namespace {

// Points along 40 smooth random trajectories in 48-D (like frames of clips); queries are points of the
// same trajectories shifted by half a step, so their neighbours are the adjacent frames.

TEST(SearchLsh, RecallFloorsOnTrajectoryData) {
  const Matrix base = trajectories(40, 250, 0.f, 3);
  const Matrix q = take_rows(trajectories(40, 250, 0.5f, 3), 7, 200, 49);
  const auto ref = reference_dists(base, q, 10);
  auto index = make_index("lsh(tables=16,bits=10,w=4)");
  index->build(base.view());
  SearchStats s0, s8;
  const Result r0 = run(*index, q, 10, index->make_query_params({{"probes", "0"}}).get(), &s0);
  const Result r8 = run(*index, q, 10, index->make_query_params({{"probes", "8"}}).get(), &s8);
  const double rec0 = recall(r0, ref), rec8 = recall(r8, ref);
  EXPECT_GE(rec0, 0.80) << "observed 0.995 (kth distance ~0.63, w=4)";  // classic LSH, 16 tables
  EXPECT_GE(rec8, 0.95) << "observed 1.000";  // multi-probe, 8 extra buckets per table
  EXPECT_GE(rec8, rec0);
  EXPECT_GE(s8.candidates, s0.candidates);  // probing adds buckets, never removes any
  EXPECT_LT(s8.candidates, std::uint64_t(base.rows * q.rows) / 4) << "should not degenerate into brute force";
  // Whatever it returns carries its exact distance and comes sorted.
  for (std::size_t i = 0; i < r8.ids.size(); ++i) {
    if (r8.ids[i] < 0) continue;
    const std::int64_t qi = static_cast<std::int64_t>(i) / 10;
    double s = 0;
    for (int c = 0; c < 48; ++c) {
      const double x = double(q.values[qi * 48 + c]) - base.values[r8.ids[i] * 48 + c];
      s += x * x;
    }
    EXPECT_NEAR(r8.dists[i], std::sqrt(s), 1e-5);
    if (i % 10) {
      EXPECT_LE(r8.dists[i - 1], r8.dists[i]);
    }
  }
}

TEST(SearchLsh, SeededAndDeterministic) {
  expect_seeded_builds_agree("lsh(seed=7)");
  expect_seeded_builds_agree("lsh(seed=8,w=0.2)");
}

TEST(SearchLsh, PadsWhenFewCandidatesAndQueryOfABasePointFindsItself) {
  const Matrix base = random_matrix(500, 16, 1);
  auto index = make_index("lsh(tables=2,bits=20,w=0.01)");  // tiny buckets: almost every point alone
  index->build(base.view());
  const Matrix q = take_rows(base, 10, 5, 97);
  const Result r = run(*index, q, 4, index->make_query_params({{"probes", "0"}}).get());
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(r.ids[i * 4], 10 + 97 * i);  // its own bucket holds it
    EXPECT_EQ(r.dists[i * 4], 0.f);
    EXPECT_EQ(r.ids[i * 4 + 3], kNoId);  // nothing else collides: padded
    EXPECT_EQ(r.dists[i * 4 + 3], kNoDistance);
  }
}

TEST(SearchLsh, RejectsBadParameters) {
  EXPECT_THROW(make_index("lsh(tables=0)"), SearchError);
  EXPECT_THROW(make_index("lsh(bits=40)"), SearchError);
  EXPECT_THROW(make_index("lsh(w=0)"), SearchError);
  EXPECT_THROW(make_index("lsh(w=-1)"), SearchError);
  EXPECT_THROW(make_index("lsh(w=fast)"), SearchError);
  EXPECT_THROW(make_index("lsh(rerank=0)"), SearchError);
  EXPECT_THROW(make_index("lsh(rerank=1.5)"), SearchError);
  EXPECT_THROW(make_index("lsh(radius=1)"), SearchError);
  auto index = make_index("lsh");
  index->build(random_matrix(20, 3, 1).view());
  EXPECT_THROW(index->make_query_params({{"probes", "-1"}}), SearchError);
  try {
    (void)index->make_query_params({{"probes", "fast"}});
    ADD_FAILURE() << "probes=fast accepted";
  } catch (const SearchError& e) {
    EXPECT_NE(std::string(e.what()).find("probes must be 'auto' or in [0, 4096], got 'fast'"), std::string::npos) << e.what();
  }
  EXPECT_THROW(index->make_query_params({{"tables", "3"}}), SearchError);
}

// w=auto follows the base's scale: the same data in millimetres instead of metres (x1024) gets a 1024x wider
// bucket, hence the same buckets and results; and queries near the base re-rank a share of the base of
// the order of `rerank` (the width is fitted on a sample, so within a small factor of it).
TEST(SearchLsh, AutoWidthFollowsScaleAndBudget) {
  const Matrix base = trajectories(40, 250, 0.f, 3);
  const Matrix q = take_rows(trajectories(40, 250, 0.5f, 3), 7, 200, 49);
  Matrix base_mm = base, q_mm = q;
  for (auto& v : base_mm.values) v *= 1024.f;  // a power of two: the scaled floats are exact
  for (auto& v : q_mm.values) v *= 1024.f;
  auto a = make_index("lsh(rerank=0.05)"), b = make_index("lsh(rerank=0.05)");
  a->build(base.view());
  b->build(base_mm.view());
  SearchStats sa, sb;
  const Result ra = run(*a, q, 10, nullptr, &sa), rb = run(*b, q_mm, 10, nullptr, &sb);
  EXPECT_EQ(ra.ids, rb.ids);
  EXPECT_EQ(sa.candidates, sb.candidates);
  const double per_query = double(sa.candidates) / double(q.rows) / double(base.rows);
  EXPECT_GT(per_query, 0.005) << "observed 0.040";
  EXPECT_LT(per_query, 0.15) << "observed 0.040";
  const auto ref = reference_dists(base, q, 10);
  EXPECT_GE(recall(ra, ref), 0.9) << "observed 1.000";
  auto wide = make_index("lsh(rerank=0.2)");
  wide->build(base.view());
  SearchStats sw;
  (void)run(*wide, q, 10, nullptr, &sw);
  EXPECT_GT(sw.candidates, sa.candidates);  // a larger budget, a wider bucket, more candidates
}

// probes=auto (the default): every query re-ranks at most `rerank` of the base, and a query far from the
// base, whose own buckets are nearly empty at a width fitted to queries near it, keeps probing: more
// candidates and better recall than a fixed probe count gives it. Near queries stop before the budget
// when the next buckets cannot plausibly hold a point within their k-th distance.
TEST(SearchLsh, AutoProbesStayWithinBudgetAndReachFarQueries) {
  const Matrix base = trajectories(40, 250, 0.f, 3);
  const Matrix near = take_rows(trajectories(40, 250, 0.5f, 3), 7, 200, 49);
  const Matrix far = take_rows(trajectories(40, 250, 0.5f, 3, 0.6f), 7, 200, 49);  // ~2.4 off the clips
  auto index = make_index("lsh");  // rerank 0.1: at most 1,000 of the 10,000 rows per query
  index->build(base.view());
  const std::uint64_t budget = 1000;
  auto fixed = index->make_query_params({{"probes", "4"}});
  for (const Matrix* q : {&near, &far}) {
    for (std::int64_t i = 0; i < q->rows; ++i) {
      SearchStats s;
      (void)run(*index, take_rows(*q, i, 1, 1), 10, nullptr, &s);
      ASSERT_LE(s.candidates, budget) << "query " << i;
    }
  }
  const auto ref_far = reference_dists(base, far, 10), ref_near = reference_dists(base, near, 10);
  SearchStats s_auto, s_fixed, s_near;
  const Result r_auto = run(*index, far, 10, nullptr, &s_auto);
  const Result r_fixed = run(*index, far, 10, fixed.get(), &s_fixed);
  const Result r_near = run(*index, near, 10, nullptr, &s_near);
  const double rec_auto = recall(r_auto, ref_far), rec_fixed = recall(r_fixed, ref_far);
  const double rec_near = recall(r_near, ref_near);
  EXPECT_GE(rec_auto, 0.80) << "observed 0.870 at 965 candidates per query";
  EXPECT_GE(rec_auto, rec_fixed + 0.2) << "observed 0.556 at probes=4 (322 candidates per query)";
  EXPECT_GT(s_auto.candidates, 2 * s_fixed.candidates);
  EXPECT_GE(rec_near, 0.99) << "observed 1.000";
  EXPECT_LT(s_near.candidates, std::uint64_t(0.95 * double(budget * near.rows))) << "observed 770 per query";
}

}  // namespace
