// decoupled / paired composites: single group == plain index exactly, exhaustive kj == exact, recall
// floors (observed values beside them), the vote combine, the velocity-block layout, automatic grouping
// by least correlation, timing of the combine step, and the errors.
#include <cmath>
#include <numeric>

#include "search/composite.h"
#include "tests/search_testing.h"

using namespace posebench::search;
using namespace posebench::search::testing;

namespace {

// 16 "joints" moving along smooth clip-like trajectories: d = 48 (or 96 with a velocity block).
Matrix pose_clips(int clips, int frames, float phase, std::uint32_t seed, bool velocity = false,
                  float spread = 0.3f) {
  const Matrix amp = random_matrix(clips, 48 * 3, seed, 0.15f);
  const Matrix off = random_matrix(clips, 48, seed + 1, spread);
  const int d = velocity ? 96 : 48;
  Matrix m{std::vector<float>(static_cast<std::size_t>(clips * frames * d)), clips * frames, d};
  for (int c = 0; c < clips; ++c)
    for (int f = 0; f < frames; ++f) {
      const float t = (f + phase) * 0.04f;
      for (int j = 0; j < 48; ++j) {
        const float* a = amp.values.data() + c * 144 + j * 3;
        const float x = off.values[c * 48 + j] + a[0] * std::sin(t) + a[1] * std::sin(2.3f * t + j) + a[2] * t;
        const float v = a[0] * std::cos(t) + 2.3f * a[1] * std::cos(2.3f * t + j) + a[2];
        float* row = m.values.data() + std::int64_t(c * frames + f) * d;
        row[j] = x;
        if (velocity) row[48 + j] = 0.1f * v;
      }
    }
  return m;
}

TEST(SearchComposite, OneGroupOfAllJointsIsThePlainIndexExactly) {
  const Matrix base = pose_clips(20, 150, 0.f, 1), q = take_rows(pose_clips(20, 150, 0.5f, 1), 3, 60, 47);
  std::string all;
  for (int j = 0; j < 16; ++j) all += (j ? "+" : "") + std::to_string(j);
  for (const char* sub : {"kdtree", "bbd", "brute"}) {
    auto plain = make_index(sub);
    plain->build(base.view());
    const Result want = run(*plain, q, 10);
    for (const std::string& spec : {"paired(groups=" + all + ",sub=" + sub + ")", "paired(groups=auto:16,sub=" + std::string(sub) + ")"}) {
      auto index = make_index(spec);
      index->build(base.view());
      const Result got = run(*index, q, 10, index->make_query_params({{"kj", "10"}}).get());
      EXPECT_EQ(got.ids, want.ids) << spec;
      EXPECT_EQ(got.dists, want.dists) << spec;
    }
  }
}

TEST(SearchComposite, ExhaustiveCandidatesAreExact) {
  // kj = n: every point is a candidate, so the re-rank is brute force over the base.
  for (bool velocity : {false, true}) {
    const Matrix base = pose_clips(4, 50, 0.f, 2, velocity), q = pose_clips(2, 10, 0.3f, 9, velocity);
    for (const char* spec : {"decoupled(sub=brute)", "paired(groups=auto:3,sub=kdtree)", "paired(groups=0+5;2)"}) {
      auto index = make_index(spec);
      index->build(base.view());
      const Result r = run(*index, q, 7, index->make_query_params({{"kj", "200"}}).get());
      expect_exact(r, reference_dists(base, q, 7), base, q, std::string(spec) + (velocity ? " d=96" : " d=48"));
    }
  }
}

TEST(SearchComposite, RecallFloorsOnClipData) {
  // Queries: frames of other clips (like the heldout set), so the neighbours come from many clips.
  const Matrix base = pose_clips(40, 250, 0.f, 3, false, 0.05f);
  const Matrix q = take_rows(pose_clips(8, 250, 0.f, 33, false, 0.05f), 11, 200, 10);
  const auto ref = reference_dists(base, q, 10);
  struct Case {
    std::string spec, kj;
    double floor;
    const char* observed;
  };
  // Hard on purpose (queries from unseen clips): the floors show the ordering decoupled < paired(2) <
  // paired(8) and the effect of kj, not absolute quality; real-data figures are in the search README.
  for (const Case& c : {Case{"decoupled", "32", 0.10, "observed 0.130"}, Case{"decoupled", "128", 0.30, "observed 0.360"},
                        Case{"paired(groups=auto:2)", "32", 0.11, "observed 0.142"},
                        Case{"paired(groups=auto:8)", "32", 0.50, "observed 0.584"}}) {
    auto index = make_index(c.spec);
    index->build(base.view());
    SearchStats st;
    const Result r = run(*index, q, 10, index->make_query_params({{"kj", c.kj}}).get(), &st);
    const double rec = recall(r, ref);
    EXPECT_GE(rec, c.floor) << c.spec << " kj=" << c.kj << " " << c.observed << ", got " << rec;
    EXPECT_GT(st.combine_seconds, 0.0) << "combine step is timed";
    EXPECT_GT(st.candidates, 0u);
  }
}

TEST(SearchComposite, VoteReturnsTrueDistancesAscending) {
  const Matrix base = pose_clips(10, 100, 0.f, 4), q = take_rows(pose_clips(10, 100, 0.5f, 4), 5, 30, 31);
  auto index = make_index("decoupled");
  index->build(base.view());
  const Result r = run(*index, q, 5, index->make_query_params({{"combine", "vote"}, {"kj", "16"}}).get());
  for (std::int64_t i = 0; i < q.rows; ++i)
    for (int t = 0; t < 5; ++t) {
      const std::int64_t id = r.ids[i * 5 + t];
      ASSERT_GE(id, 0);
      double s = 0;
      for (int c = 0; c < 48; ++c) s += std::pow(double(q.values[i * 48 + c]) - base.values[id * 48 + c], 2);
      EXPECT_NEAR(r.dists[i * 5 + t], std::sqrt(s), 1e-5);
      if (t) {
        EXPECT_LE(r.dists[i * 5 + t - 1], r.dists[i * 5 + t]);
      }
    }
}

TEST(SearchComposite, AutoGroupsSeparateCorrelatedJoints) {
  // Joints 0 and 1 move identically, as do 2 and 3; the rest are independent noise.
  Matrix base = random_matrix(2000, 48, 5);
  for (int i = 0; i < 2000; ++i)
    for (int c = 0; c < 3; ++c) {
      base.values[i * 48 + 3 + c] = base.values[i * 48 + c];
      base.values[i * 48 + 9 + c] = base.values[i * 48 + 6 + c];
    }
  const auto groups = posebench::search::detail::auto_groups(base.view(), 16, 1, 2);
  ASSERT_EQ(groups.size(), 8u);
  std::vector<int> all;
  for (const auto& g : groups) {
    EXPECT_EQ(g.size(), 2u);
    all.insert(all.end(), g.begin(), g.end());
    EXPECT_FALSE(g == std::vector<int>({0, 1})) << "perfectly correlated joints grouped together";
    EXPECT_FALSE(g == std::vector<int>({2, 3}));
  }
  std::sort(all.begin(), all.end());
  std::vector<int> want(16);
  std::iota(want.begin(), want.end(), 0);
  EXPECT_EQ(all, want) << "groups partition the joints";
  const auto threes = posebench::search::detail::auto_groups(base.view(), 16, 1, 3);
  EXPECT_EQ(threes.size(), 6u);  // 5 groups of 3 and one of 1
}

TEST(SearchComposite, LayoutAndErrors) {
  EXPECT_EQ(posebench::search::detail::resolve_joints("auto", 48, "t"), 16);
  EXPECT_EQ(posebench::search::detail::resolve_joints("auto", 96, "t"), 16);
  EXPECT_EQ(posebench::search::detail::resolve_joints("auto", 9, "t"), 3);
  EXPECT_EQ(posebench::search::detail::resolve_joints("4", 24, "t"), 4);
  EXPECT_THROW(posebench::search::detail::resolve_joints("auto", 10, "t"), SearchError);
  EXPECT_THROW(posebench::search::detail::resolve_joints("5", 48, "t"), SearchError);
  EXPECT_THROW(make_index("paired(groups=0+x)"), SearchError);
  EXPECT_THROW(make_index("paired(groups=auto:0)"), SearchError);
  EXPECT_THROW(make_index("paired(groups=1+2;2+3)"), SearchError);  // joint 2 twice
  EXPECT_THROW(make_index("decoupled(sub=decoupled)"), SearchError);
  EXPECT_THROW(make_index("decoupled(sub=nope)"), SearchError);
  EXPECT_NO_THROW(make_index("decoupled(sub=kdtree(leaf=8,pcs=3))"));  // nested spec with two params
  auto index = make_index("paired(groups=0+16)");
  EXPECT_THROW(index->build(random_matrix(10, 48, 1).view()), SearchError);  // joint 16 out of range
  auto bad_d = make_index("decoupled");
  EXPECT_THROW(bad_d->build(random_matrix(10, 7, 1).view()), SearchError);
  auto ok = make_index("decoupled");
  ok->build(random_matrix(50, 6, 1).view());
  EXPECT_THROW(ok->make_query_params({{"kj", "0"}}), SearchError);
  EXPECT_THROW(ok->make_query_params({{"combine", "sum"}}), SearchError);
  EXPECT_THROW(ok->make_query_params({{"sub", "brute"}}), SearchError);  // build param at query time
  EXPECT_GT(ok->memory_bytes(), 0u);
}

}  // namespace
