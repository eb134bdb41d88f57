// The cost counters (search/cost.h): CostTrace's line count on hand-made reads, the counters of brute
// and a one-leaf kdtree against hand-computed values, traced calls that answer and count exactly like
// untraced ones for every method of ours, and the oracle's minimum against a brute-force count and
// below what the kdtree it models measures.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "search/cost.h"
#include "search/projection.h"
#include "search_testing.h"

namespace posebench::search {
namespace {

using testing::Matrix;
using testing::random_matrix;

// 64-byte aligned storage, so line counts are exact.
struct alignas(64) Lines4 {
  float v[64] = {};
};

TEST(CostTrace, CountsDistinctLinesSplitIntoBaseAndIndex) {
  Lines4 buf;                                     // 4 lines of 16 floats
  CostTrace trace(MatrixView{buf.v, 2, 16});      // the first 2 lines are the base
  EXPECT_TRUE(trace.empty());
  trace.touch(buf.v, 4);                          // line 0
  trace.touch(buf.v + 1, 4);                      // line 0 again
  trace.touch(buf.v + 15, 8);                     // straddles lines 0 and 1
  trace.touch(buf.v + 40, 8);                     // line 2 (index)
  trace.touch(buf.v + 48, 0);                     // nothing
  EXPECT_FALSE(trace.empty());
  const CostTrace::Lines l = trace.distinct();
  EXPECT_EQ(l.base, 2u);
  EXPECT_EQ(l.index, 1u);
  trace.touch(buf.v, 256);                        // all four lines, merged with what was there
  const CostTrace::Lines all = trace.distinct();
  EXPECT_EQ(all.base, 2u);
  EXPECT_EQ(all.index, 2u);
  trace.clear();
  EXPECT_TRUE(trace.empty());
  EXPECT_EQ(trace.distinct().base + trace.distinct().index, 0u);
}

TEST(CostTrace, WithoutABaseEveryLineIsTheIndexs) {
  Lines4 buf;
  CostTrace trace;
  trace.touch(buf.v, 256);
  const CostTrace::Lines l = trace.distinct();
  EXPECT_EQ(l.index, 4u);
  EXPECT_EQ(l.base, 0u);
}

// A base of n rows of 16 floats (one line each), 64-byte aligned.
struct AlignedBase {
  std::vector<Lines4> storage;
  MatrixView view;
  explicit AlignedBase(const Matrix& m) : storage(static_cast<std::size_t>((m.rows + 3) / 4)) {
    std::copy(m.values.begin(), m.values.end(), storage.front().v);
    view = {storage.front().v, m.rows, 16};
  }
};

// One traced query (seeded, d = 16) of `spec` built over n aligned random rows, k neighbours.
struct Traced {
  SearchStats stats;
  CostTrace::Lines lines;
};
Traced traced_query(const std::string& spec, std::int64_t n, int k) {
  const AlignedBase base(random_matrix(n, 16, 3));
  auto index = make_index(spec);
  index->build(base.view);
  const Matrix q = random_matrix(1, 16, 4);
  CostTrace trace(base.view);
  Traced out;
  out.stats.trace = &trace;
  std::vector<std::int64_t> ids(static_cast<std::size_t>(k));
  std::vector<float> d(ids.size());
  index->search(q.view(), k, ids.data(), d.data(), nullptr, &out.stats);
  out.lines = trace.distinct();
  return out;
}

TEST(CostCounters, BruteMeasuresEveryRowAndReadsTheWholeBaseOnce) {
  const Traced t = traced_query("brute", 10, 3);
  EXPECT_EQ(t.stats.dist_evals, 10u);
  EXPECT_EQ(t.stats.bound_evals, 0u);  // no bounds: every row is measured
  EXPECT_EQ(t.lines.base, 10u);        // 10 rows of one line each
  EXPECT_EQ(t.lines.index, 0u);
}

TEST(CostCounters, OneLeafKdTreeBoundsEveryPointAndMeasuresAllAtKEqualN) {
  const Traced t = traced_query("kdtree(leaf=64)", 20, 20);  // 20 points: the root is the only leaf
  EXPECT_EQ(t.stats.nodes_visited, 1u);
  EXPECT_EQ(t.stats.bound_evals, 20u);  // one filter bound per point, no node bounds (no internal node)
  EXPECT_EQ(t.stats.dist_evals, 20u);   // k = n: every point enters the top k
  EXPECT_EQ(t.lines.base, 20u);
  EXPECT_GT(t.lines.index, 0u);         // the node, the projection, the leaf blocks
}

// Every method of ours, traced and untraced: same answers, same counters, lines recorded.
TEST(CostCounters, TracingChangesNeitherAnswersNorCountersOfAnyMethodOfOurs) {
  const Matrix base = random_matrix(700, 24, 7);
  const Matrix q = random_matrix(6, 24, 8);
  int methods = 0;
  for (const MethodInfo& info : registered_methods()) {
    if (info.library != "posebench") continue;
    const std::string spec = info.traits.examples.empty() ? info.name : info.traits.examples.front();
    SCOPED_TRACE(spec);
    auto index = make_index(spec);
    index->build(base.view());
    const auto qp = index->make_query_params(parse_spec(spec).query);
    SearchStats plain;
    const testing::Result a = testing::run(*index, q, 5, qp.get(), &plain);
    CostTrace trace(base.view());
    SearchStats traced;
    traced.trace = &trace;
    SearchStats sum;
    testing::Result b{std::vector<std::int64_t>(a.ids.size()), std::vector<float>(a.dists.size()), 5};
    for (std::int64_t i = 0; i < q.rows; ++i) {  // one query at a time, as the cost pass calls it
      index->search({q.values.data() + i * q.cols, 1, q.cols}, 5, b.ids.data() + i * 5, b.dists.data() + i * 5,
                    qp.get(), &traced);
    }
    EXPECT_EQ(a.ids, b.ids);
    EXPECT_EQ(a.dists, b.dists);
    EXPECT_EQ(traced.dist_evals, plain.dist_evals);
    EXPECT_EQ(traced.nodes_visited, plain.nodes_visited);
    EXPECT_EQ(traced.bound_evals, plain.bound_evals);
    EXPECT_FALSE(trace.empty()) << "a method of ours records the lines it reads";
    const CostTrace::Lines l = trace.distinct();
    // Composites measure candidates on the full base too, so every method reads base rows.
    EXPECT_GT(l.base, 0u);
    ++methods;
  }
  EXPECT_GE(methods, 9);
}

TEST(CostCounters, TheWarmStreamRecordsItsReads) {
  const Matrix base = testing::trajectories(8, 200, 0.02f, 9);
  auto tree = make_index("kdtree");
  tree->build(base.view());
  auto stream = tree->open_stream(4);
  CostTrace trace(base.view());
  SearchStats st;
  st.trace = &trace;
  std::vector<std::int64_t> ids(4);
  std::vector<float> d(4);
  for (std::int64_t i = 0; i < 30; ++i) stream->next(base.view().row(i), ids.data(), d.data(), &st);
  EXPECT_GT(st.warm_queries, 0u);
  EXPECT_GT(st.bound_evals, 0u);
  EXPECT_GT(trace.distinct().base, 0u);
}

// The oracle's distances: in d = 24 with 16 axes and the residual norm, the points whose projected
// bound is within the true k-th distance, counted here with the projection directly (double sums,
// so the count is bracketed by a 1e-5 relative band either side of the radius).
TEST(CostOracle, CountsThePointsWhoseBoundIsWithinTheKthDistance) {
  const Matrix base = random_matrix(3000, 24, 11);
  const Matrix q = random_matrix(8, 24, 12, 1.5f);
  const int k = 10;
  const std::vector<double> ref = testing::reference_dists(base, q, k);
  const detail::Projection proj = detail::Projection::fit(base.view(), 16, true, true);
  ASSERT_EQ(proj.p, 17);
  std::vector<float> pb(static_cast<std::size_t>(base.rows * proj.p)), pq(static_cast<std::size_t>(proj.p));
  for (std::int64_t i = 0; i < base.rows; ++i) proj.apply(base.view().row(i), pb.data() + i * proj.p);
  CostOracle oracle(base.view());
  for (std::int64_t i = 0; i < q.rows; ++i) {
    const float r = static_cast<float>(ref[i * k + k - 1]);
    SearchStats st;
    oracle.count(q.values.data() + i * q.cols, r, st);
    proj.apply(q.values.data() + i * q.cols, pq.data());
    const double r2 = double(r) * r * detail::kPruneSlack;
    std::uint64_t lo = 0, hi = 0;
    for (std::int64_t j = 0; j < base.rows; ++j) {
      double s = 0;
      for (int c = 0; c < proj.p; ++c) {
        const double t = double(pq[c]) - pb[j * proj.p + c];
        s += t * t;
      }
      lo += s <= r2 * (1 - 1e-5);
      hi += s <= r2 * (1 + 1e-5);
    }
    EXPECT_GE(st.dist_evals, lo) << "query " << i;
    EXPECT_LE(st.dist_evals, hi) << "query " << i;
    EXPECT_GE(st.dist_evals, static_cast<std::uint64_t>(k));  // the k answers are among them
    EXPECT_GE(st.nodes_visited, 1u);
  }
  // An infinite radius visits the whole tree and bounds every point.
  SearchStats all;
  oracle.count(q.values.data(), std::numeric_limits<float>::infinity(), all);
  EXPECT_EQ(all.dist_evals, static_cast<std::uint64_t>(base.rows));
  EXPECT_GE(all.bound_evals, static_cast<std::uint64_t>(base.rows));
}

// The minimum is a minimum: the default kdtree, which it models, never measures fewer distances or
// visits fewer nodes on any query.
TEST(CostOracle, TheKdTreeItModelsNeverDoesLess) {
  const Matrix base = random_matrix(5000, 32, 13);
  const Matrix q = random_matrix(12, 32, 14, 1.2f);
  const int k = 10;
  auto tree = make_index("kdtree");
  tree->build(base.view());
  CostOracle oracle(base.view());
  const testing::Result exact = testing::run(*tree, q, k);
  for (std::int64_t i = 0; i < q.rows; ++i) {
    SearchStats measured, least;
    std::vector<std::int64_t> ids(k);
    std::vector<float> d(k);
    tree->search({q.values.data() + i * q.cols, 1, q.cols}, k, ids.data(), d.data(), nullptr, &measured);
    oracle.count(q.values.data() + i * q.cols, exact.dists[i * k + k - 1], least);
    EXPECT_GE(measured.dist_evals, least.dist_evals) << "query " << i;
    EXPECT_GE(measured.nodes_visited, least.nodes_visited) << "query " << i;
    EXPECT_GE(measured.bound_evals, least.bound_evals) << "query " << i;
  }
}

TEST(CostOracle, RefusesABadRadiusNamingIt) {
  const Matrix base = random_matrix(100, 8, 15);
  CostOracle oracle(base.view());
  SearchStats st;
  try {
    oracle.count(base.view().row(0), -1.f, st);
    FAIL() << "a negative radius was accepted";
  } catch (const SearchError& e) {
    EXPECT_NE(std::string(e.what()).find("k-th distance"), std::string::npos) << e.what();
  }
  EXPECT_THROW(oracle.count(base.view().row(0), std::nanf(""), st), SearchError);
}

}  // namespace
}  // namespace posebench::search
