// brute: against a double-precision reference (independent of the SIMD kernel), batch vs one-by-one,
// threads, padding, ties, and every bad input the interface promises to reject; on every SIMD path.
#include <cmath>
#include <cstdio>
#include <thread>

#include "search/common.h"
#include "tests/search_testing.h"

using namespace posebench::search;
using namespace posebench::search::testing;

// Every test below runs on every SIMD path this CPU has (search/simd.h), skipping the others.
class SearchBrute : public ::testing::TestWithParam<simd::Level> {
 protected:
  void SetUp() override {
    if (!path_.enter(GetParam())) GTEST_SKIP() << path_.why_skipped();
  }
  void TearDown() override { path_.leave(); }

 private:
  SimdPathScope path_;
};

INSTANTIATE_TEST_SUITE_P(Paths, SearchBrute, ::testing::ValuesIn(every_simd_path()),
                         [](const ::testing::TestParamInfo<simd::Level>& info) { return simd::name(info.param); });

TEST_P(SearchBrute, KernelMatchesScalarForEveryTailLength) {
  for (int d = 1; d <= 70; ++d) {
    const Matrix a = random_matrix(1, d, 1 + d), b = random_matrix(1, d, 100 + d);
    double s = 0;
    for (int j = 0; j < d; ++j) s += double(a.values[j] - b.values[j]) * (a.values[j] - b.values[j]);
    EXPECT_NEAR(detail::l2sq(a.values.data(), b.values.data(), d), s, 1e-5 * (1 + s)) << "d=" << d;
  }
}

TEST_P(SearchBrute, SixteenRowKernelIsBitIdenticalToSingleRowKernel) {
  // Every exact method measures candidates with l2sq while brute uses l2sq_rows16; equal bits mean
  // equal distances and equal tie order everywhere.
  for (int d = 1; d <= 70; ++d) {
    const Matrix rows = random_matrix(16, d, 3 + d), q = random_matrix(1, d, 300 + d);
    float out[16];
    detail::l2sq_rows16(q.values.data(), rows.values.data(), d, d, out);
    for (int r = 0; r < 16; ++r)
      EXPECT_EQ(out[r], detail::l2sq(q.values.data(), rows.values.data() + r * d, d)) << "d=" << d << " row " << r;
  }
}

TEST_P(SearchBrute, TileKernelIsBitIdenticalToSixteenRowKernel) {
  // brute's batch scan measures a tile of queries per call; it must give l2sq_rows16's bits.
  const simd::Kernels& kern = simd::kernels();
  for (int d : {1, 7, 16, 33, 48, 70})
    for (int nq = 1; nq <= 8; ++nq) {
      const Matrix rows = random_matrix(16, d, 5 + d), q = random_matrix(nq, d, 500 + d + nq);
      float tile[8 * 16], one[16];
      kern.l2sq_tile16(q.values.data(), d, nq, rows.values.data(), d, d, tile);
      for (int i = 0; i < nq; ++i) {
        kern.l2sq_rows16(q.values.data() + i * d, rows.values.data(), d, d, one);
        for (int r = 0; r < 16; ++r) EXPECT_EQ(tile[i * 16 + r], one[r]) << "d=" << d << " nq=" << nq << " query " << i;
      }
    }
}

TEST_P(SearchBrute, MatchesReferenceOverSweeps) {
  for (std::int64_t n : {1, 7, 100, 1000})
    for (std::int64_t d : {1, 3, 5, 16, 17, 48, 51})
      for (int k : {1, 5, 10, 32}) {
        const Matrix base = random_matrix(n, d, std::uint32_t(n * 31 + d));
        const Matrix q = random_matrix(13, d, std::uint32_t(n + d + k));
        auto index = make_index("brute");
        index->build(base.view());
        const std::string label = "n=" + std::to_string(n) + " d=" + std::to_string(d) + " k=" + std::to_string(k);
        SearchStats stats;
        const Result r = run(*index, q, k, nullptr, &stats);
        expect_exact(r, reference_dists(base, q, k), base, q, label);
        EXPECT_EQ(stats.dist_evals, std::uint64_t(n * q.rows)) << label;
      }
}

TEST_P(SearchBrute, DuplicatesAndTiesBreakBySmallerId) {
  const Matrix base = grid_matrix(500, 4, 3, 2);  // 16 distinct points, ~31 copies each
  const Matrix q = grid_matrix(20, 4, 4, 2);
  auto index = make_index("brute");
  index->build(base.view());
  const Result r = run(*index, q, 40);
  expect_exact(r, reference_dists(base, q, 40), base, q, "grid");
  for (std::int64_t i = 0; i < q.rows; ++i)
    for (int t = 1; t < 40; ++t)
      if (r.dists[i * 40 + t] == r.dists[i * 40 + t - 1]) {
        EXPECT_LT(r.ids[i * 40 + t - 1], r.ids[i * 40 + t]);
      }
}

TEST_P(SearchBrute, PadsWhenKExceedsN) {
  const Matrix base = random_matrix(3, 5, 9), q = random_matrix(4, 5, 10);
  auto index = make_index("brute");
  index->build(base.view());
  const Result r = run(*index, q, 7);
  expect_exact(r, reference_dists(base, q, 7), base, q, "k>n");
  for (std::int64_t i = 0; i < q.rows; ++i)
    for (int t = 3; t < 7; ++t) {
      EXPECT_EQ(r.ids[i * 7 + t], kNoId);
      EXPECT_EQ(r.dists[i * 7 + t], kNoDistance);
    }
}

TEST_P(SearchBrute, OnePointDatabase) {
  const Matrix base = random_matrix(1, 48, 2), q = random_matrix(5, 48, 3);
  auto index = make_index("brute");
  index->build(base.view());
  const Result r = run(*index, q, 2);
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(r.ids[i * 2], 0);
    EXPECT_EQ(r.ids[i * 2 + 1], kNoId);
  }
}

TEST_P(SearchBrute, BatchThreadsAndSingleQueriesAgree) {
  const Matrix base = random_matrix(3000, 48, 5), q = random_matrix(101, 48, 6);
  auto index = make_index("brute");
  index->build(base.view());
  const Result serial = run(*index, q, 10, index->make_query_params({{"threads", "1"}}).get());
  const Result parallel = run(*index, q, 10, index->make_query_params({{"threads", "2"}}).get());
  EXPECT_EQ(serial.ids, parallel.ids);
  EXPECT_EQ(serial.dists, parallel.dists);
  for (std::int64_t i = 0; i < q.rows; ++i) {
    const Matrix one = take_rows(q, i, 1, 1);
    const Result r = run(*index, one, 10);
    for (int t = 0; t < 10; ++t) {
      EXPECT_EQ(r.ids[t], serial.ids[i * 10 + t]);
      EXPECT_EQ(r.dists[t], serial.dists[i * 10 + t]);
    }
  }
}

TEST_P(SearchBrute, ConcurrentCallersGetSerialAnswers) {
  const Matrix base = random_matrix(2000, 17, 7), q = random_matrix(64, 17, 8);
  auto index = make_index("brute");
  index->build(base.view());
  const Result want = run(*index, q, 5);
  std::vector<Result> got(4);
  std::vector<std::thread> pool;
  for (int t = 0; t < 4; ++t) pool.emplace_back([&, t] { got[t] = run(*index, q, 5); });
  for (auto& th : pool) th.join();
  for (const auto& g : got) {
    EXPECT_EQ(g.ids, want.ids);
    EXPECT_EQ(g.dists, want.dists);
  }
}

TEST_P(SearchBrute, RejectsBadInput) {
  Matrix base = random_matrix(50, 6, 11);
  auto index = make_index("brute");
  std::int64_t ids[4];
  float dists[4];
  Matrix q = random_matrix(2, 6, 12);
  EXPECT_THROW(index->search(q.view(), 2, ids, dists), SearchError);  // not built
  EXPECT_THROW(index->build(MatrixView{base.values.data(), 0, 6}), SearchError);
  base.values[3 * 6 + 2] = NAN;
  try {
    index->build(base.view());
    FAIL() << "NaN base accepted";
  } catch (const SearchError& e) {
    EXPECT_NE(std::string(e.what()).find("row 3, column 2 is NaN"), std::string::npos) << e.what();
  }
  base.values[3 * 6 + 2] = 0.f;
  index->build(base.view());
  EXPECT_THROW(index->search(q.view(), 0, ids, dists), SearchError);
  EXPECT_THROW(index->search(q.view(), -3, ids, dists), SearchError);
  const Matrix q5 = random_matrix(2, 5, 13);
  try {
    index->search(q5.view(), 2, ids, dists);
    FAIL() << "dimension mismatch accepted";
  } catch (const SearchError& e) {
    EXPECT_NE(std::string(e.what()).find("query dimension 5 differs from the base's 6"), std::string::npos);
  }
  q.values[6 + 4] = INFINITY;
  try {
    index->search(q.view(), 2, ids, dists);
    FAIL() << "inf query accepted";
  } catch (const SearchError& e) {
    EXPECT_NE(std::string(e.what()).find("query 1, column 4 is infinite"), std::string::npos) << e.what();
  }
  EXPECT_THROW(index->make_query_params({{"eps", "0.1"}}), SearchError);
  EXPECT_THROW(index->make_query_params({{"threads", "-1"}}), SearchError);
  EXPECT_THROW(index->make_query_params({{"threads", "two"}}), SearchError);
}

TEST(SearchBruteRegistry, ErrorsListValidNames) {
  try {
    make_index("no_such_method");
    FAIL();
  } catch (const SearchError& e) {
    EXPECT_NE(std::string(e.what()).find("brute"), std::string::npos) << e.what();
  }
  try {
    make_index("brute(leaf=3)");
    FAIL();
  } catch (const SearchError& e) {
    EXPECT_NE(std::string(e.what()).find("threads=0"), std::string::npos) << e.what();
  }
}

TEST(SearchBruteRegistry, EveryPathAgreesWithScalarWithinRounding) {
  // Paths sum in different orders, so they may differ in the last bits, never by more.
  const auto& scalar = simd::kernels_for(simd::Level::Scalar);
  for (simd::Level level : every_simd_path()) {
    if (!simd::supported(level)) {
      std::printf("this CPU cannot run the %s SIMD path; not compared\n", simd::name(level));
      continue;
    }
    const auto& kern = simd::kernels_for(level);
    for (int d = 1; d <= 70; ++d) {
      const Matrix a = random_matrix(1, d, 11 + d), b = random_matrix(1, d, 200 + d);
      const float want = scalar.l2sq(a.values.data(), b.values.data(), d);
      EXPECT_NEAR(kern.l2sq(a.values.data(), b.values.data(), d), want, 1e-5f * (1 + want))
          << simd::name(level) << " d=" << d;
    }
  }
}
