// ivf: recall floors at its defaults on trajectory-like data whose queries lie between base frames and
// off the base's clips (observed values beside each floor), more probes never losing recall, exact
// distances for what it returns, determinism, and parameter validation. Exactness at nprobe=0 is
// checked by test_search_exact.cpp (the registry lists it as an exact example).
#include <cmath>

#include "tests/search_testing.h"

using namespace posebench::search;
using namespace posebench::search::testing;

namespace {


TEST(SearchIvf, RecallFloorsAtDefaults) {
  const Matrix base = trajectories(40, 250, 0.f, 3);
  const Matrix near = take_rows(trajectories(40, 250, 0.5f, 3), 7, 200, 49);
  const Matrix off = take_rows(trajectories(40, 250, 0.5f, 3, 0.1f), 5, 200, 49);  // off the clips
  auto index = make_index("ivf");
  index->build(base.view());
  for (const auto& [name, q, floor, seen] :
       {std::tuple<const char*, const Matrix*, double, const char*>{"between frames", &near, 0.99, "observed 0.9985"},
        {"off the clips", &off, 0.99, "observed 0.999"}}) {
    const auto ref = reference_dists(base, *q, 10);
    SearchStats s;
    const Result r = run(*index, *q, 10, nullptr, &s);
    EXPECT_GE(recall(r, ref), floor) << name << ": " << seen;
    EXPECT_LT(s.dist_evals, std::uint64_t(base.rows * q->rows) / 5) << name << ": should not degenerate into brute force";
    const auto few = index->make_query_params({{"nprobe", "2"}});
    EXPECT_LE(recall(run(*index, *q, 10, few.get()), ref), recall(r, ref)) << name;
    for (std::size_t i = 0; i < r.ids.size(); ++i) {  // exact distances, ascending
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
      }
    }
  }
}

// Queries far off the base's clips have large residual norms beyond the p principal coordinates, so the
// residual-gap bounds (per cell and per point) prune most: at nprobe=0 they must still lose nothing.
TEST(SearchIvf, ExactAtNprobeZeroOnFarQueries) {
  const Matrix base = trajectories(40, 250, 0.f, 3);
  const Matrix off = take_rows(trajectories(40, 250, 0.5f, 3, 0.3f), 5, 200, 49);
  auto brute = make_index("brute");
  brute->build(base.view());
  const Result want = run(*brute, off, 10);
  for (const std::string spec : {"ivf(pcs=4)", "ivf(pcs=16)", "ivf(nlist=300,pcs=8)"}) {
    auto index = make_index(spec);
    index->build(base.view());
    const auto all = index->make_query_params({{"nprobe", "0"}});
    const Result got = run(*index, off, 10, all.get());
    EXPECT_EQ(got.ids, want.ids) << spec;
    EXPECT_EQ(got.dists, want.dists) << spec;
  }
}

TEST(SearchIvf, SeededAndDeterministic) { expect_seeded_builds_agree("ivf(seed=7)"); }

TEST(SearchIvf, RejectsBadParameters) {
  EXPECT_THROW(make_index("ivf(nlist=0)"), SearchError);
  EXPECT_THROW(make_index("ivf(nlist=many)"), SearchError);
  EXPECT_THROW(make_index("ivf(pcs=0)"), SearchError);
  EXPECT_THROW(make_index("ivf(iters=-1)"), SearchError);
  auto index = make_index("ivf");
  index->build(random_matrix(50, 3, 1).view());
  EXPECT_THROW(index->make_query_params({{"nprobe", "-1"}}), SearchError);
  EXPECT_THROW(index->make_query_params({{"nlist", "3"}}), SearchError);
}

}  // namespace
