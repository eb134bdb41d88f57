// Every exact method (and every exact configuration of an approximate one) against the double-precision
// reference over sweeps of n, d (including d not a multiple of 8 or 16), k, duplicates and ties, plus
// k > n padding, one-point bases, threads and concurrent callers. Distances are compared, not ids
// (ties may be broken differently), except where a method promises brute force's exact tie order.
#include <thread>
#include <tuple>

#include "search/projection.h"
#include "tests/search_testing.h"

using namespace posebench::search;
using namespace posebench::search::testing;

namespace {

// One case per exact example spec in the registry (MethodTraits), with its query params.
struct ExactCase {
  std::string spec;
};

// Readable parameters in test names (gtest would print the struct's bytes, heap pointers included).
void PrintTo(const ExactCase& c, std::ostream* os) { *os << c.spec; }

ParamMap query_map(const ExactCase& c) { return parse_spec(c.spec).query; }

// Each case runs on every SIMD path this CPU has (search/simd.h): methods must match brute force on
// the path they run on, whichever it is.
class ExactMethod : public ::testing::TestWithParam<std::tuple<ExactCase, simd::Level>> {
 protected:
  const ExactCase& c() const { return std::get<0>(GetParam()); }
  void SetUp() override {
    if (!path_.enter(std::get<1>(GetParam()))) GTEST_SKIP() << path_.why_skipped();
  }
  void TearDown() override { path_.leave(); }

 private:
  SimdPathScope path_;
};

TEST_P(ExactMethod, MatchesReferenceOverSweeps) {
  for (std::int64_t n : {1, 2, 15, 16, 17, 300, 2500})
    for (std::int64_t d : {1, 3, 7, 16, 20, 48}) {
      const Matrix base = random_matrix(n, d, std::uint32_t(1000 * n + d));
      const Matrix q = random_matrix(20, d, std::uint32_t(7 * n + d));
      auto index = make_index(c().spec);
      index->build(base.view());
      const auto qp = index->make_query_params(query_map(c()));
      const auto ref = reference_dists(base, q, 33);
      for (int k : {1, 4, 10, 33}) {
        const std::string label = c().spec + " n=" + std::to_string(n) + " d=" + std::to_string(d) +
                                  " k=" + std::to_string(k);
        expect_exact(run(*index, q, k, qp.get()), prefix(ref, 33, k), base, q, label);
      }
    }
}

namespace {
// n rows of 48 columns driven by `latent` coordinates through tanh (random_matrix seeds `seed` and
// seed + 1), plus `noise` × a fixed pattern: the low intrinsic dimension of real poses.
Matrix pose_like(int n, int latent_dims, std::uint32_t seed, float noise) {
  const Matrix latent = random_matrix(n, latent_dims, seed);
  const Matrix mix = random_matrix(latent_dims, 48, seed + 1);
  Matrix base{std::vector<float>(static_cast<std::size_t>(n) * 48), n, 48};
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < 48; ++j) {
      float s = 0;
      for (int l = 0; l < latent_dims; ++l) s += latent.values[i * latent_dims + l] * mix.values[l * 48 + j];
      base.values[i * 48 + j] = std::tanh(s);
      if (noise != 0.0f) base.values[i * 48 + j] += noise * mix.values[(i + j) % (latent_dims * 48)];
    }
  return base;
}
}  // namespace

TEST_P(ExactMethod, LowIntrinsicDimensionPoseLikeData) {
  // 48 columns driven by 6 latent coordinates: the structure the PCA-rotated trees exploit.
  const Matrix base = pose_like(3000, 6, 5, 0.01f);
  const Matrix q = take_rows(base, 3, 40, 71);
  auto index = make_index(c().spec);
  index->build(base.view());
  const auto qp = index->make_query_params(query_map(c()));
  expect_exact(run(*index, q, 10, qp.get()), reference_dists(base, q, 10), base, q, c().spec + " pose-like");
}

TEST_P(ExactMethod, FarQueriesOffTheBasesSubspace) {
  // Pose-like base (8 latent coordinates in 48 columns) and queries far from it: base rows pushed off
  // the base's span by noise as large as the data's spread, so most of each query's distance lies
  // outside the leading principal axes (the hard cross sets' situation, where the residual coordinate
  // and the node boxes do the pruning). Bit-identical to brute force, ids and tie order included.
  const Matrix base = pose_like(4000, 8, 31, 0.0f);
  Matrix q = take_rows(base, 5, 30, 131);
  const Matrix push = random_matrix(30, 48, 33, 0.8f);
  for (std::size_t i = 0; i < q.values.size(); ++i) q.values[i] += push.values[i];
  auto brute = make_index("brute");
  brute->build(base.view());
  auto index = make_index(c().spec);
  index->build(base.view());
  const Result want = run(*brute, q, 10);
  const Result got = run(*index, q, 10, index->make_query_params(query_map(c())).get());
  EXPECT_EQ(got.ids, want.ids) << c().spec << " far queries";
  EXPECT_EQ(got.dists, want.dists) << c().spec << " far queries";
}

TEST_P(ExactMethod, DuplicatesAndTies) {
  for (std::int64_t d : {2, 5, 48}) {
    const Matrix base = grid_matrix(700, d, std::uint32_t(d), 2);
    const Matrix q = grid_matrix(25, d, std::uint32_t(d + 50), 3);
    auto index = make_index(c().spec);
    index->build(base.view());
    const auto qp = index->make_query_params(query_map(c()));
    const auto ref = reference_dists(base, q, 64);
    for (int k : {1, 10, 64})
      expect_exact(run(*index, q, k, qp.get()), prefix(ref, 64, k), base, q,
                   c().spec + " grid d=" + std::to_string(d) + " k=" + std::to_string(k));
  }
  // Every point identical.
  Matrix same{std::vector<float>(200 * 9, 0.25f), 200, 9};
  auto index = make_index(c().spec);
  index->build(same.view());
  const Matrix q = random_matrix(3, 9, 1);
  expect_exact(run(*index, q, 12, index->make_query_params(query_map(c())).get()),
               reference_dists(same, q, 12), same, q, c().spec + " all equal");
}

TEST_P(ExactMethod, BitIdenticalToBruteIncludingTieOrder) {
  // Every exact method measures candidates with the same kernel as brute force and breaks ties by the
  // smaller id, so ids and distances match brute force exactly, not just within a tolerance.
  for (const Matrix& base : {random_matrix(3000, 48, 21), grid_matrix(1500, 6, 22, 3)}) {
    const Matrix q = base.cols == 48 ? random_matrix(50, 48, 23) : grid_matrix(50, 6, 24, 3);
    auto brute = make_index("brute");
    brute->build(base.view());
    auto index = make_index(c().spec);
    index->build(base.view());
    const Result want = run(*brute, q, 20);
    const Result got = run(*index, q, 20, index->make_query_params(query_map(c())).get());
    EXPECT_EQ(got.ids, want.ids) << c().spec << " d=" << base.cols;
    EXPECT_EQ(got.dists, want.dists) << c().spec << " d=" << base.cols;
  }
}

TEST_P(ExactMethod, PadsWhenKExceedsNAndHandlesOnePoint) {
  for (std::int64_t n : {1, 5}) {
    const Matrix base = random_matrix(n, 48, std::uint32_t(n)), q = random_matrix(6, 48, 99);
    auto index = make_index(c().spec);
    index->build(base.view());
    const Result r = run(*index, q, 9, index->make_query_params(query_map(c())).get());
    expect_exact(r, reference_dists(base, q, 9), base, q, c().spec + " k>n");
    for (int i = 0; i < 6; ++i)
      for (int t = int(n); t < 9; ++t) {
        EXPECT_EQ(r.ids[i * 9 + t], kNoId);
        EXPECT_EQ(r.dists[i * 9 + t], kNoDistance);
      }
  }
}

TEST_P(ExactMethod, ConcurrentCallersAndBatchesAgreeWithSerial) {
  const Matrix base = random_matrix(4000, 21, 17), q = random_matrix(150, 21, 18);
  auto index = make_index(c().spec);
  index->build(base.view());
  const auto qp = index->make_query_params(query_map(c()));
  Result serial{std::vector<std::int64_t>(150 * 7), std::vector<float>(150 * 7), 7};
  for (int i = 0; i < 150; ++i) {
    const Matrix one = take_rows(q, i, 1, 1);
    index->search(one.view(), 7, serial.ids.data() + i * 7, serial.dists.data() + i * 7, qp.get());
  }
  std::vector<Result> got(4);
  std::vector<std::thread> pool;
  for (int t = 0; t < 4; ++t) pool.emplace_back([&, t] { got[t] = run(*index, q, 7, qp.get()); });
  for (auto& th : pool) th.join();
  for (const auto& g : got) {
    EXPECT_EQ(g.ids, serial.ids);
    EXPECT_EQ(g.dists, serial.dists);
  }
}

TEST_P(ExactMethod, RejectsBadInput) {
  Matrix base = random_matrix(40, 6, 3);
  auto index = make_index(c().spec);
  std::int64_t ids[8];
  float dists[8];
  const Matrix q = random_matrix(1, 6, 4);
  EXPECT_THROW(index->search(q.view(), 2, ids, dists), SearchError) << "search before build";
  EXPECT_THROW(index->build(MatrixView{base.values.data(), 0, 6}), SearchError) << "empty base";
  base.values[17] = NAN;
  EXPECT_THROW(index->build(base.view()), SearchError) << "NaN base";
  base.values[17] = 0;
  index->build(base.view());
  EXPECT_THROW(index->search(q.view(), 0, ids, dists), SearchError) << "k = 0";
  const Matrix q7 = random_matrix(1, 7, 4);
  EXPECT_THROW(index->search(q7.view(), 2, ids, dists), SearchError) << "dimension mismatch";
  Matrix qn = q;
  qn.values[2] = -INFINITY;
  EXPECT_THROW(index->search(qn.view(), 2, ids, dists), SearchError) << "inf query";
  EXPECT_THROW(index->make_query_params({{"no_such_knob", "1"}}), SearchError);
}

std::string case_name(const ::testing::TestParamInfo<std::tuple<ExactCase, simd::Level>>& info) {
  std::string s = std::get<0>(info.param).spec;
  for (auto& c : s)
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  return s + "_" + simd::name(std::get<1>(info.param));
}

std::vector<ExactCase> exact_cases() {
  std::vector<ExactCase> out;
  for (const auto& spec : exact_example_specs("posebench")) out.push_back({spec});
  return out;
}

// The derived list keeps every configuration this suite has always swept.
TEST(ExactMethodList, HoldsTheExactConfigurations) {
  const auto specs = exact_example_specs("posebench");
  for (const std::string want : {"brute", "kdtree", "kdtree(leaf=1)", "kdtree(leaf=40,pcs=3)",
                                 "kdtree(rotate=none,split=midpoint)", "kdtree(pcs=64)",
                                 "kdtree(bounds=cuts,residual=none,leaf=16)", "bbd",
                                 "bbd(leaf=1,pcs=2,eps=0)", "bbd(leaf=24,pcs=48)"})
    EXPECT_NE(std::find(specs.begin(), specs.end(), want), specs.end()) << want;
  EXPECT_EQ(std::find(specs.begin(), specs.end(), "bbd(eps=0.2)"), specs.end()) << "bbd at eps > 0 is not exact";
  for (const std::string want : {"vptree", "vptree(leaf=1)", "spilltree(tau=0)", "spilltree(tau=0,leaf=1)"})
    EXPECT_NE(std::find(specs.begin(), specs.end(), want), specs.end()) << want;
  EXPECT_EQ(std::find(specs.begin(), specs.end(), "spilltree"), specs.end()) << "spilltree at tau > 0 is not exact";
}

TEST(Projection, ResidualCoordinateIsTheNormOfWhatTheAxesMissAndKeepsLowerBounds) {
  const Matrix base = random_matrix(500, 12, 41);
  const MatrixView bv = base.view();
  const detail::Projection pr = detail::Projection::fit(bv, 4, true, true);
  ASSERT_EQ(pr.p, 5);
  ASSERT_EQ(pr.axis_count(), 4);
  ASSERT_TRUE(pr.residual());
  const Matrix q = random_matrix(40, 12, 42, 2.f);
  std::vector<float> a(5), b(5);
  for (std::int64_t i = 0; i < q.rows; ++i) {
    const float* x = q.values.data() + i * 12;
    pr.apply(x, a.data());
    double r2 = 0;
    for (int j = 0; j < 12; ++j) {
      double v = double(x[j]) - pr.mean[j];
      for (int r = 0; r < 4; ++r) v -= double(pr.axes[r * 12 + j]) * a[r];
      r2 += v * v;
    }
    EXPECT_NEAR(a[4], std::sqrt(r2), 1e-5 * (1 + std::sqrt(r2))) << "query " << i;
    for (std::int64_t t = 0; t < 50; ++t) {  // against base rows: projected distance <= true distance
      const float* y = base.values.data() + t * 12;
      pr.apply(y, b.data());
      double lb = 0, full = 0;
      for (int j = 0; j < 5; ++j) lb += double(a[j] - b[j]) * (a[j] - b[j]);
      for (int j = 0; j < 12; ++j) full += double(x[j] - y[j]) * (x[j] - y[j]);
      EXPECT_LE(lb, full * (1 + 1e-5)) << "query " << i << " row " << t;
    }
  }
  // Every axis kept: nothing is left over, so no residual coordinate.
  const detail::Projection all = detail::Projection::fit(bv, 12, true, true);
  EXPECT_EQ(all.p, 12);
  EXPECT_FALSE(all.residual());
}

INSTANTIATE_TEST_SUITE_P(Search, ExactMethod,
                         ::testing::Combine(::testing::ValuesIn(exact_cases()), ::testing::ValuesIn(every_simd_path())),
                         case_name);

}  // namespace
