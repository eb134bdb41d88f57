// ratio(eps=E) (rank_method.h): the worst answer a (1+E)-approximate method may give, on hand-made
// bases: the farthest frame within (1+E)·d*, the nearest frame's own stretch of clip excluded, the
// nearest frame when nothing else qualifies; and on random bases against a brute-force check of every
// frame; bad specs name themselves.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "bench/pipeline/rank_method.h"

using namespace posebench;
using namespace posebench::pipeline;

namespace {

struct Answer {
  std::int64_t id = -1;
  float dist = 0;
};

Answer ask(double eps, const std::vector<float>& base, int d, const std::vector<int>& clip, const std::vector<double>& time,
           const std::vector<float>& q) {
  auto ix = RankIndex::ratio(eps, clip, time);
  ix->build(search::MatrixView{base.data(), static_cast<std::int64_t>(base.size()) / d, d});
  Answer a;
  ix->search(search::MatrixView{q.data(), 1, d}, 1, &a.id, &a.dist);
  return a;
}

}  // namespace

TEST(PipelineLadder, RatioAnswersTheFarthestFrameWithinTheBound) {
  // Distances from the query (0, 0): 1.0 (the nearest; clip 0 at 0 s), 1.05 (clip 0 at 0.2 s: the
  // nearest frame's own stretch), 1.08, 1.15 (clip 1), 1.19 (clip 0, 2 s on), 1.3 (clip 2).
  const std::vector<float> base = {1.0f, 0, 1.05f, 0, 1.08f, 0, 1.15f, 0, 1.19f, 0, 1.3f, 0};
  const std::vector<int> clip = {0, 0, 1, 1, 0, 2};
  const std::vector<double> time = {0.0, 0.2, 0.0, 1.0, 2.0, 0.0};
  const std::vector<float> q = {0, 0};
  EXPECT_EQ(ask(0.2, base, 2, clip, time, q).id, 4);
  EXPECT_FLOAT_EQ(ask(0.2, base, 2, clip, time, q).dist, 1.19f);
  EXPECT_EQ(ask(0.1, base, 2, clip, time, q).id, 2);
  EXPECT_EQ(ask(1.0, base, 2, clip, time, q).id, 5);
  EXPECT_EQ(ask(0.01, base, 2, clip, time, q).id, 0);  // only the excluded neighbour is that close
  EXPECT_EQ(ask(0.0, base, 2, clip, time, q).id, 0);
}

TEST(PipelineLadder, RatioNeverLeavesTheBoundAndNothingQualifyingIsFarther) {
  std::mt19937_64 rng(11);
  std::normal_distribution<float> g;
  const int n = 400, d = 4;
  std::vector<float> base(static_cast<std::size_t>(n * d));
  for (auto& v : base) v = g(rng);
  std::vector<int> clip(n);
  std::vector<double> time(n);
  for (int i = 0; i < n; ++i) clip[i] = i / 40, time[i] = (i % 40) / 30.0;
  auto dist = [&](const std::vector<float>& q, int i) {
    double s = 0;
    for (int c = 0; c < d; ++c) s += (base[static_cast<std::size_t>(i * d + c)] - q[static_cast<std::size_t>(c)]) *
                                     (base[static_cast<std::size_t>(i * d + c)] - q[static_cast<std::size_t>(c)]);
    return std::sqrt(s);
  };
  int moved = 0;
  for (double eps : {0.05, 0.2, 1.0}) {
    for (int t = 0; t < 40; ++t) {
      std::vector<float> q(d);
      for (auto& v : q) v = g(rng);
      int nearest = 0;
      for (int i = 1; i < n; ++i)
        if (dist(q, i) < dist(q, nearest)) nearest = i;
      const double dstar = dist(q, nearest);
      const Answer a = ask(eps, base, d, clip, time, q);
      ASSERT_GE(a.id, 0);
      EXPECT_LE(dist(q, static_cast<int>(a.id)), (1 + eps) * dstar * (1 + 1e-12)) << eps;
      moved += a.id != nearest;
      for (int i = 0; i < n; ++i) {
        const bool own_stretch = clip[i] == clip[nearest] && std::abs(time[i] - time[nearest]) < 0.5;
        if (!own_stretch && dist(q, i) <= (1 + eps) * dstar * (1 - 1e-9)) EXPECT_LE(dist(q, i), dist(q, static_cast<int>(a.id)) + 1e-6);
      }
    }
  }
  EXPECT_GT(moved, 40);  // the ladder does answer other frames
}

TEST(PipelineLadder, BadRatioSpecsNameThemselves) {
  EXPECT_TRUE(is_ratio_spec("ratio(eps=0.5)"));
  EXPECT_FALSE(is_ratio_spec("rank(r=2)"));
  EXPECT_DOUBLE_EQ(parse_ratio_spec("ratio(eps=0.05)"), 0.05);
  EXPECT_DOUBLE_EQ(parse_ratio_spec("ratio(eps=2)"), 2.0);
  for (const char* bad : {"ratio(eps=-1)", "ratio(eps=abc)", "ratio(e=1)", "ratio(eps=1000)", "ratio", "ratio(eps=nan)"}) {
    try {
      parse_ratio_spec(bad);
      ADD_FAILURE() << bad << " was accepted";
    } catch (const search::SearchError& e) {
      EXPECT_NE(std::string(e.what()).find(bad), std::string::npos) << e.what();
    }
  }
}
