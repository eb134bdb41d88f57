// Metric functions against hand-computed values: tie-tolerant recall, distance ratios (zero true
// distances left out), exact-NN rate, missing and duplicate results, the (1+eps) guarantee,
// percentiles; and the scaling helpers (mirroring, subsets).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "bench/harness/data_access.h"
#include "bench/harness/metrics.h"

namespace pb = posebench::bench;
using posebench::search::MatrixView;

namespace {

// 1-D base: points at the given coordinates.
struct Line {
  std::vector<float> x;
  MatrixView view() const { return {x.data(), static_cast<std::int64_t>(x.size()), 1}; }
};

}  // namespace

TEST(HarnessMetrics, RecallAndRatiosHandComputed) {
  Line base{{0, 1, 2, 3, 4}};
  Line query{{0}};
  // True 3-NN of 0: ids 0, 1, 2 at distances 0, 1, 2. The method returns 0, 2, 4 (distances 0, 2, 4).
  const std::vector<std::int64_t> gt_ids = {0, 1, 2};
  const std::vector<float> gt_d = {0, 1, 2};
  const std::vector<std::int64_t> ids = {0, 2, 4};
  const std::vector<float> reported = {0, 2, 4};
  const auto a = pb::accuracy_metrics(base.view(), query.view(), ids.data(), reported.data(), 3, gt_ids.data(),
                                      gt_d.data(), 3);
  EXPECT_DOUBLE_EQ(a.recall_at_k, 2.0 / 3.0);  // 0 and 2 are within the true 3rd distance (2)
  EXPECT_DOUBLE_EQ(a.recall_at_1, 1.0);
  EXPECT_DOUBLE_EQ(a.exact_nn_rate, 1.0);
  // Pairs: (0 vs 0) left out as a zero true distance; 2/1 = 2; 4/2 = 2.
  EXPECT_EQ(a.zero_true_pairs, 1);
  EXPECT_EQ(a.ratio_pairs, 2);
  EXPECT_DOUBLE_EQ(a.mean_dist_ratio, 2.0);
  EXPECT_DOUBLE_EQ(a.max_dist_ratio, 2.0);
  EXPECT_EQ(a.missing_results, 0);
  EXPECT_DOUBLE_EQ(a.max_reported_dist_error, 0.0);
}

TEST(HarnessMetrics, TiesCountForRecallButNotForExactNN) {
  Line base{{-1, 1, 2}};
  Line query{{0}};
  // Ids 0 and 1 are both at distance 1; ground truth happened to store id 0 first.
  const std::vector<std::int64_t> gt_ids = {0, 1, 2};
  const std::vector<float> gt_d = {1, 1, 2};
  const std::vector<std::int64_t> ids = {1};
  const auto a = pb::accuracy_metrics(base.view(), query.view(), ids.data(), nullptr, 1, gt_ids.data(), gt_d.data(), 3);
  EXPECT_DOUBLE_EQ(a.recall_at_1, 1.0);
  EXPECT_DOUBLE_EQ(a.recall_at_k, 1.0);
  EXPECT_DOUBLE_EQ(a.exact_nn_rate, 0.0);
  EXPECT_DOUBLE_EQ(a.mean_dist_ratio, 1.0);
}

TEST(HarnessMetrics, ToleranceIsRelativeToTheKthDistance) {
  // True 1st distance 10; a neighbour at 10.0005 is inside 10 * (1 + 1e-4) = 10.001, one at 10.002 is not.
  const float gt[] = {10.0f};
  EXPECT_DOUBLE_EQ(pb::tie_tolerant_recall({10.0005}, 1, 1, gt, 1), 1.0);
  EXPECT_DOUBLE_EQ(pb::tie_tolerant_recall({10.002}, 1, 1, gt, 1), 0.0);
  // Two queries, k = 2: hits 2/2 and 1/2 -> 0.75.
  const float gt2[] = {1, 2, 1, 2};
  EXPECT_DOUBLE_EQ(pb::tie_tolerant_recall({1, 2, 1, 3}, 2, 2, gt2, 2), 0.75);
}

TEST(HarnessMetrics, DuplicatesAndPaddingAreMissingNotHits) {
  Line base{{0, 1, 2, 3}};
  Line query{{0.1f}};
  const std::vector<std::int64_t> gt_ids = {0, 1, 2};
  const std::vector<float> gt_d = {0.1f, 0.9f, 1.9f};
  const std::vector<std::int64_t> ids = {0, 0, -1};  // a repeated id and a padded slot
  const auto a = pb::accuracy_metrics(base.view(), query.view(), ids.data(), nullptr, 3, gt_ids.data(), gt_d.data(), 3);
  EXPECT_NEAR(a.recall_at_k, 1.0 / 3.0, 1e-12);
  EXPECT_EQ(a.missing_results, 2);
  EXPECT_EQ(a.ratio_pairs, 1);  // only the one real result enters the ratio
}

TEST(HarnessMetrics, DistancesAreRecomputedNotTrusted) {
  Line base{{0, 3}};
  Line query{{0}};
  const std::vector<std::int64_t> gt_ids = {0, 1};
  const std::vector<float> gt_d = {0, 3};
  const std::vector<std::int64_t> ids = {0, 1};
  const std::vector<float> squared = {0, 9};  // a method reporting squared distances
  const auto a = pb::accuracy_metrics(base.view(), query.view(), ids.data(), squared.data(), 2, gt_ids.data(),
                                      gt_d.data(), 2);
  EXPECT_DOUBLE_EQ(a.recall_at_k, 1.0);
  EXPECT_DOUBLE_EQ(a.max_reported_dist_error, 6.0);
}

TEST(HarnessMetrics, KLargerThanGroundTruthIsAnError) {
  Line base{{0, 1}};
  Line query{{0}};
  const std::vector<std::int64_t> ids = {0, 1};
  const std::vector<std::int64_t> gt_ids = {0};
  const std::vector<float> gt_d = {0};
  EXPECT_THROW(pb::accuracy_metrics(base.view(), query.view(), ids.data(), nullptr, 2, gt_ids.data(), gt_d.data(), 1),
               std::invalid_argument);
}

TEST(HarnessMetrics, GuaranteeChecksEveryIthNeighbour) {
  Line base{{1, 1.4f, 1.6f, 2, 3}};
  Line query{{0}};
  const std::vector<float> gt_d = {1, 1.4f};
  // eps = 0.5: returned 1st 1.4 <= 1.5 ok, 2nd 2 <= 2.1 ok.
  const std::vector<std::int64_t> good = {1, 3};
  double worst = 0;
  EXPECT_EQ(pb::guarantee_violations(base.view(), query.view(), good.data(), 2, gt_d.data(), 2, 0.5, &worst), 0);
  EXPECT_NEAR(worst, 2.0 / 1.4, 1e-6);
  // 2nd returned at 3 > 1.5 * 1.4 = 2.1: violated.
  const std::vector<std::int64_t> bad = {0, 4};
  EXPECT_EQ(pb::guarantee_violations(base.view(), query.view(), bad.data(), 2, gt_d.data(), 2, 0.5), 1);
  // eps = 0 demands exact distances.
  EXPECT_EQ(pb::guarantee_violations(base.view(), query.view(), good.data(), 2, gt_d.data(), 2, 0.0), 1);
}

TEST(HarnessMetrics, PercentilesInterpolateLikeNumpy) {
  // numpy.percentile([1, 2, 3, 4], [0, 50, 99, 100]) = [1, 2.5, 3.97, 4]
  EXPECT_DOUBLE_EQ(pb::percentile({4, 1, 3, 2}, 0), 1.0);
  EXPECT_DOUBLE_EQ(pb::percentile({4, 1, 3, 2}, 50), 2.5);
  EXPECT_NEAR(pb::percentile({4, 1, 3, 2}, 99), 3.97, 1e-12);
  EXPECT_DOUBLE_EQ(pb::percentile({4, 1, 3, 2}, 100), 4.0);
  EXPECT_DOUBLE_EQ(pb::percentile({7}, 99), 7.0);
  EXPECT_THROW(pb::percentile({}, 50), std::invalid_argument);
  EXPECT_DOUBLE_EQ(pb::mean({1, 2, 6}), 3.0);
}

TEST(HarnessScaling, MirrorSwapsLeftRightAndNegatesX) {
  posebench::data::Array2D<float> f(1, 48);
  for (int j = 0; j < 48; ++j) f.data[j] = static_cast<float>(j);
  const auto m = pb::mirror_features(f);
  // joint 4 (l_shoulder) <- joint 7 (r_shoulder) with x negated; root keeps y, z.
  EXPECT_EQ(m(0, 3 * 4 + 0), -21.0f);
  EXPECT_EQ(m(0, 3 * 4 + 1), 22.0f);
  EXPECT_EQ(m(0, 3 * 13 + 2), 3 * 10 + 2);  // r_hip <- l_hip
  EXPECT_EQ(m(0, 0), -0.0f);
  EXPECT_EQ(m(0, 1), 1.0f);
  const auto back = pb::mirror_features(m);
  for (int j = 0; j < 48; ++j) EXPECT_EQ(back.data[j], f.data[j]);
  EXPECT_THROW(pb::mirror_features(posebench::data::Array2D<float>(1, 50)), std::invalid_argument);
}

TEST(HarnessScaling, SubsetsAndMirroredTopUp) {
  posebench::data::Array2D<float> f(10, 48);
  for (int i = 0; i < 10; ++i)
    for (int j = 0; j < 48; ++j) f(i, j) = static_cast<float>(100 * i + j);
  const auto s = pb::scaling_base(f, 4, 1);
  ASSERT_EQ(s.rows, 4);
  float last = -1;
  for (int i = 0; i < 4; ++i) {  // rows of the original, in their original order
    EXPECT_EQ(static_cast<int>(s(i, 0)) % 100, 0);
    EXPECT_GT(s(i, 0), last);
    last = s(i, 0);
  }
  EXPECT_EQ(pb::scaling_base(f, 4, 1).data, s.data);  // seeded: deterministic
  const auto big = pb::scaling_base(f, 15, 1);
  ASSERT_EQ(big.rows, 15);
  for (int i = 0; i < 10; ++i) EXPECT_EQ(big(i, 5), f(i, 5));
  const auto mirrored = pb::mirror_features(f);
  for (int i = 10; i < 15; ++i) {
    bool found = false;
    for (int r = 0; r < 10; ++r) found = found || std::equal(big.row(i), big.row(i) + 48, mirrored.row(r));
    EXPECT_TRUE(found) << "row " << i << " is not a mirrored row";
  }
  EXPECT_THROW(pb::scaling_base(f, 21, 1), std::invalid_argument);
}
