// The cost pass (bench/harness/cost.h) on tiny hand-made inputs: brute's counters and lines against
// hand-computed values, the oracle's minimum beside them, a method that records no reads reported as
// null (not 0), and the cap on counted queries.
#include <gtest/gtest.h>

#include <random>

#include "bench/harness/cost.h"
#include "harness_test_methods.h"
#include "search/registry.h"

namespace {

using namespace posebench;

struct alignas(64) Row16 {
  float v[16];
};

std::vector<Row16> random_rows(std::int64_t n, std::uint32_t seed) {
  std::vector<Row16> rows(static_cast<std::size_t>(n));
  std::mt19937 rng(seed);
  std::normal_distribution<float> g;
  for (auto& r : rows)
    for (float& x : r.v) x = g(rng);
  return rows;
}

TEST(CostPass, BruteCountsEveryRowAndOneLinePerRowBesideTheOraclesMinimum) {
  const std::vector<Row16> rows = random_rows(40, 1), qrows = random_rows(3, 2);
  const search::MatrixView base{rows.front().v, 40, 16}, q{qrows.front().v, 3, 16};
  auto brute = search::make_index("brute");
  brute->build(base);
  const int k = 40;  // every point is an answer: the oracle must measure all of them
  std::vector<std::int64_t> ids(3 * k);
  std::vector<float> d(3 * k);
  brute->search(q, k, ids.data(), d.data());
  std::vector<float> kth = {d[k - 1], d[2 * k - 1], d[3 * k - 1]};
  search::CostOracle oracle(base);
  const nlohmann::json j =
      bench::cost_json(bench::measure_cost(*brute, q, k, nullptr, base, kth.data(), &oracle));
  EXPECT_EQ(j["cost_queries"], 3);
  EXPECT_DOUBLE_EQ(j["cost_dists_mean"].get<double>(), 40.0);
  EXPECT_DOUBLE_EQ(j["cost_bounds_mean"].get<double>(), 0.0);
  EXPECT_DOUBLE_EQ(j["cost_base_bytes_mean"].get<double>(), 40.0 * 64);  // 40 rows, one line each
  EXPECT_DOUBLE_EQ(j["cost_index_bytes_mean"].get<double>(), 0.0);
  EXPECT_DOUBLE_EQ(j["oracle_dists_mean"].get<double>(), 40.0);
  EXPECT_DOUBLE_EQ(j["oracle_base_bytes_mean"].get<double>(), 40.0 * 64);
  EXPECT_GE(j["oracle_nodes_mean"].get<double>(), 1.0);
#if defined(__x86_64__)
  ASSERT_TRUE(j["cost_cycles_source"].is_string());  // perf events, else the time-stamp counter
  EXPECT_GT(j["cost_cycles_mean"].get<double>(), 0.0);
#endif
}

TEST(CostPass, AMethodThatRecordsNoReadsHasNullBytesAndNoOracleWithoutDistances) {
  const std::vector<Row16> rows = random_rows(30, 3);
  const search::MatrixView base{rows.front().v, 30, 16};
  auto index = search::make_index("harness_test_exact");
  index->build(base);
  const nlohmann::json j = bench::cost_json(bench::measure_cost(*index, base, 2, nullptr, base));
  EXPECT_EQ(j["cost_queries"], 30);
  EXPECT_DOUBLE_EQ(j["cost_dists_mean"].get<double>(), 30.0);  // what the test method counts
  EXPECT_TRUE(j["cost_index_bytes_mean"].is_null());
  EXPECT_TRUE(j["cost_base_bytes_mean"].is_null());
  EXPECT_TRUE(j["oracle_dists_mean"].is_null());
}

TEST(CostPass, CountsAtMostTheCapOfQueries) {
  const std::vector<Row16> rows = random_rows(16, 4), qrows = random_rows(bench::kCostQueries + 50, 5);
  const search::MatrixView base{rows.front().v, 16, 16};
  const search::MatrixView q{qrows.front().v, bench::kCostQueries + 50, 16};
  auto brute = search::make_index("brute");
  brute->build(base);
  const bench::CostMeasurement c = bench::measure_cost(*brute, q, 1, nullptr, base);
  EXPECT_EQ(c.queries, bench::kCostQueries);
  EXPECT_EQ(c.counted.dist_evals, static_cast<std::uint64_t>(16 * bench::kCostQueries));
}

// A stream's cost pass counts what its traced queries read: a cold kdtree stream (warm = false) does
// what search() does, query by query.
TEST(CostPass, AStreamsCostIsItsQueriesCounters) {
  const std::vector<Row16> rows = random_rows(300, 6), qrows = random_rows(12, 7);
  const search::MatrixView base{rows.front().v, 300, 16}, q{qrows.front().v, 12, 16};
  auto tree = search::make_index("kdtree(leaf=16)");
  tree->build(base);
  search::StreamOptions cold;
  cold.warm = false;
  const nlohmann::json j = bench::stream_cost_json(*tree, q, {0, 6}, 3, nullptr, cold, base);
  search::SearchStats st;
  std::vector<std::int64_t> ids(12 * 3);
  std::vector<float> d(ids.size());
  tree->search(q, 3, ids.data(), d.data(), nullptr, &st);
  EXPECT_EQ(j["cost_queries"], 12);
  EXPECT_DOUBLE_EQ(j["cost_dists_mean"].get<double>(), static_cast<double>(st.dist_evals) / 12);
  EXPECT_DOUBLE_EQ(j["cost_nodes_mean"].get<double>(), static_cast<double>(st.nodes_visited) / 12);
  EXPECT_DOUBLE_EQ(j["cost_bounds_mean"].get<double>(), static_cast<double>(st.bound_evals) / 12);
  // Every measured row is one line of the base (16 floats, aligned).
  EXPECT_DOUBLE_EQ(j["cost_base_bytes_mean"].get<double>(), 64.0 * static_cast<double>(st.dist_evals) / 12);
  EXPECT_GT(j["cost_index_bytes_mean"].get<double>(), 0.0);
}

}  // namespace
