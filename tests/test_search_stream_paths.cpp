// The warm stream's inner loops come in an AVX2 set and a scalar one (search/stream.cpp, chosen per
// stream from the active SIMD path): on every path this CPU supports, a kinetic stream must answer as
// that path's cold search does, and the scalar path must give the same neighbours as the best path.
// (ctest `search_stream_scalar` also runs the whole stream suite under POSEBENCH_SIMD=scalar.)
#include <random>

#include "search/simd.h"
#include "tests/search_testing.h"

using namespace posebench::search;
using namespace posebench::search::testing;

namespace {

// n points along `clips` random walks in d dims, with a common offset (the codes' grid then rounds).
Matrix walks(int clips, int len, std::int64_t d, float step, float offset, std::uint32_t seed) {
  Matrix m{std::vector<float>(static_cast<std::size_t>(clips * len * d)), std::int64_t(clips) * len, d};
  std::mt19937 rng(seed);
  std::normal_distribution<float> g(0.f, 1.f);
  for (int c = 0; c < clips; ++c) {
    std::vector<float> x(static_cast<std::size_t>(d));
    for (auto& v : x) v = g(rng);
    for (int t = 0; t < len; ++t)
      for (std::int64_t j = 0; j < d; ++j) {
        x[j] += step * g(rng);
        m.values[(std::int64_t(c) * len + t) * d + j] = x[j] + offset;
      }
  }
  return m;
}

struct LevelGuard {
  simd::Level saved = simd::level();
  ~LevelGuard() { simd::set_level(saved); }
};

TEST(StreamPaths, EveryPathAnswersAsItsColdSearchAndScalarAgreesWithTheBest) {
  const LevelGuard guard;
  // d = 48 and 17 (the stream pads to whole registers of 8 axes), offsets 0 and 300.
  for (const auto& [d, offset] : std::vector<std::pair<std::int64_t, float>>{{48, 0.f}, {17, 300.f}}) {
    const Matrix base = walks(30, 80, d, 0.05f, offset, std::uint32_t(5 + d));
    const Matrix q = walks(2, 150, d, 0.01f, offset, std::uint32_t(6 + d));
    std::vector<std::vector<std::int64_t>> ids_by_level;
    for (simd::Level level : simd::supported_levels()) {
      simd::set_level(level);
      const std::string label = std::string(simd::name(level)) + " d=" + std::to_string(d);
      auto index = make_index("kdtree");
      index->build(base.view());
      const int k = 10;
      const Result cold = run(*index, q, k);
      auto s = index->open_stream(k);
      SearchStats st;
      std::vector<std::int64_t> ids(static_cast<std::size_t>(q.rows * k));
      std::vector<float> dists(ids.size());
      for (std::int64_t i = 0; i < q.rows; ++i) {
        if (i == 150) s->reset();
        s->next(q.values.data() + i * d, ids.data() + i * k, dists.data() + i * k, &st);
      }
      for (std::size_t i = 0; i < ids.size(); ++i) {
        ASSERT_EQ(ids[i], cold.ids[i]) << label << " query " << i / k << " rank " << i % k;
        ASSERT_EQ(dists[i], cold.dists[i]) << label << " query " << i / k << " rank " << i % k;
      }
      // The kinetic (warm) path ran, not only cold searches; observed: all but each stream's first query.
      EXPECT_GT(st.warm_queries, static_cast<std::uint64_t>(q.rows / 2)) << label;
      ids_by_level.push_back(ids);
    }
    // Paths sum distances in different orders (last bits), but these random walks have no near-ties.
    ASSERT_EQ(ids_by_level.back(), ids_by_level.front()) << "scalar vs " << simd::name(simd::supported_levels()[0]);
  }
}

}  // namespace
