// bbd: the (1+eps) guarantee on TRUE distances, checked for every query and every rank i, on random and
// pose-like (low intrinsic dimension) data; eps = 0 is covered with the exact methods in
// test_search_exact.cpp.
#include <cmath>

#include "tests/search_testing.h"

using namespace posebench::search;
using namespace posebench::search::testing;

namespace {

Matrix pose_like(std::int64_t n, std::uint32_t seed) {
  const Matrix latent = random_matrix(n, 5, seed);
  const Matrix mix = random_matrix(5, 48, 77);
  Matrix m{std::vector<float>(static_cast<std::size_t>(n * 48)), n, 48};
  for (std::int64_t i = 0; i < n; ++i)
    for (int j = 0; j < 48; ++j) {
      float s = 0;
      for (int l = 0; l < 5; ++l) s += latent.values[i * 5 + l] * mix.values[l * 48 + j];
      m.values[i * 48 + j] = std::tanh(0.5f * s);
    }
  return m;
}

void check_guarantee(const Matrix& base, const Matrix& q, int k, const std::string& label) {
  auto index = make_index("bbd");
  index->build(base.view());
  const auto ref = reference_dists(base, q, k);
  std::uint64_t prev_evals = ~0ull;
  for (double eps : {0.0, 0.1, 0.2, 0.5, 1.0, 3.0}) {
    const auto qp = index->make_query_params({{"eps", std::to_string(eps)}});
    SearchStats st;
    const Result r = run(*index, q, k, qp.get(), &st);
    for (std::int64_t i = 0; i < q.rows; ++i)
      for (int t = 0; t < k; ++t) {
        const double want = ref[i * k + t];
        const float got = r.dists[i * k + t];
        ASSERT_GE(r.ids[i * k + t], 0) << label;
        // Each i-th returned neighbour within (1+eps) of the true i-th distance (true, not squared).
        EXPECT_LE(got, (1 + eps) * want * (1 + 1e-5) + 1e-6)
            << label << " eps=" << eps << " query " << i << " rank " << t;
        // And the returned distance is that point's true distance.
        double s = 0;
        for (std::int64_t c = 0; c < base.cols; ++c) {
          const double x = double(q.values[i * q.cols + c]) - base.values[r.ids[i * k + t] * base.cols + c];
          s += x * x;
        }
        EXPECT_NEAR(got, std::sqrt(s), 1e-5 * (1 + want)) << label;
      }
    // Larger eps never needs more distance evaluations (same traversal, weaker bound).
    EXPECT_LE(st.dist_evals, prev_evals) << label << " eps=" << eps;
    prev_evals = st.dist_evals;
  }
}

TEST(SearchBbd, GuaranteeHoldsOnEveryQueryRandomData) {
  check_guarantee(random_matrix(3000, 12, 1), random_matrix(60, 12, 2), 10, "random d=12");
  check_guarantee(random_matrix(2000, 48, 3), random_matrix(40, 48, 4), 5, "random d=48");
}

TEST(SearchBbd, GuaranteeHoldsOnEveryQueryPoseLikeData) {
  check_guarantee(pose_like(5000, 5), pose_like(80, 6), 10, "pose-like");
  check_guarantee(pose_like(5000, 7), pose_like(80, 8), 1, "pose-like k=1");
}

TEST(SearchBbd, EpsIsAQueryParameterAndIsValidated) {
  auto index = make_index("bbd(leaf=8)");
  index->build(random_matrix(100, 4, 1).view());
  EXPECT_NO_THROW(index->make_query_params({{"eps", "0.25"}}));
  EXPECT_THROW(index->make_query_params({{"eps", "-0.1"}}), SearchError);
  EXPECT_THROW(index->make_query_params({{"eps", "nan"}}), SearchError);
  EXPECT_THROW(index->make_query_params({{"eps", "abc"}}), SearchError);
  EXPECT_THROW(index->make_query_params({{"leaf", "4"}}), SearchError);  // a build parameter
  const ParsedSpec s = parse_spec("bbd(eps=0.2,leaf=8)");
  EXPECT_EQ(s.query.at("eps"), "0.2");
  EXPECT_EQ(s.build.at("leaf"), "8");
  EXPECT_EQ(s.build.count("eps"), 0u);
}

}  // namespace
