// Our methods on real pose data: the `tiny` database (876 frames of CMU, DeepMimic and Bandai clips at
// 30 Hz, d = 48) and the same with the velocity block (d = 96), built by the data tools into a
// temporary cache. Exact methods must equal brute force bit for bit and brute force must equal the
// database's stored ground truth; approximate methods are held to recall floors (observed values beside
// them) and bbd to its guarantee on every query.
#include "tests/search_testing.h"
#include "tests/tiny_database_testing.h"

using namespace posebench::search;
using namespace posebench::search::testing;

namespace {

class RealData : public posebench::testing::TinyDatabases<RealData> {
 public:
  static constexpr const char* kTag = "search-test";

 protected:
  static Matrix matrix(const posebench::data::Array2D<float>& a) { return Matrix{a.data, a.rows, a.cols}; }
};

TEST_F(RealData, BruteMatchesStoredGroundTruth) {
  for (const auto* db : {db48_, db96_}) {
    const Matrix base = matrix(db->features);
    for (const std::string set : {"heldout", "perturbed"}) {
      const auto& qs = db->query_set(set);
      auto brute = make_index("brute");
      brute->build(base.view());
      const Result r = run(*brute, matrix(qs.queries), 10);
      for (std::int64_t i = 0; i < qs.queries.rows; ++i)
        for (int t = 0; t < 10; ++t)
          EXPECT_NEAR(r.dists[i * 10 + t], qs.gt_dists(i, t), 1e-5 * (1 + qs.gt_dists(i, t)))
              << set << " d=" << base.cols << " query " << i << " rank " << t;
    }
  }
}

TEST_F(RealData, ExactMethodsEqualBruteBitForBit) {
  for (const auto* db : {db48_, db96_}) {
    const Matrix base = matrix(db->features);
    auto brute = make_index("brute");
    brute->build(base.view());
    std::string all;
    for (int j = 0; j < 16; ++j) all += (j ? "+" : "") + std::to_string(j);
    for (const std::string set : {"heldout", "perturbed"}) {
      const Matrix q = matrix(db->query_set(set).queries);
      const Result want = run(*brute, q, 10);
      for (const std::string& spec : std::vector<std::string>{"kdtree", "kdtree(leaf=32,pcs=24)", "kdtree(rotate=none,split=midpoint)",
                                                             "bbd", "bbd(leaf=4,pcs=10)", "paired(groups=" + all + ",kj=10)",
                                                             "vptree", "spilltree(tau=0)"}) {
        auto index = make_index(spec);
        index->build(base.view());
        const Result got = run(*index, q, 10);
        EXPECT_EQ(got.ids, want.ids) << spec << " " << set << " d=" << base.cols;
        EXPECT_EQ(got.dists, want.dists) << spec << " " << set << " d=" << base.cols;
      }
    }
  }
}

TEST_F(RealData, BbdGuaranteeOnEveryQuery) {
  const Matrix base = matrix(db48_->features);
  auto index = make_index("bbd");
  index->build(base.view());
  for (const std::string set : {"heldout", "perturbed"}) {
    const auto& qs = db48_->query_set(set);
    for (double eps : {0.2, 0.5, 2.0}) {
      const Result r = run(*index, matrix(qs.queries), 10, index->make_query_params({{"eps", std::to_string(eps)}}).get());
      for (std::int64_t i = 0; i < qs.queries.rows; ++i)
        for (int t = 0; t < 10; ++t)
          EXPECT_LE(r.dists[i * 10 + t], (1 + eps) * qs.gt_dists(i, t) * (1 + 1e-5) + 1e-6)
              << set << " eps=" << eps << " query " << i << " rank " << t;
    }
  }
}

TEST_F(RealData, ApproximateMethodsRecallFloors) {
  const Matrix base = matrix(db48_->features);
  const auto& qs = db48_->query_set("heldout");
  const Matrix q = matrix(qs.queries);
  std::vector<double> ref(static_cast<std::size_t>(q.rows * 10));
  for (std::int64_t i = 0; i < q.rows; ++i)
    for (int t = 0; t < 10; ++t) ref[i * 10 + t] = qs.gt_dists(i, t);
  struct Case {
    std::string spec;
    ParamMap query;
    double floor;
    const char* observed;
  };
  // Equal kj means fewer candidates for bigger groups (16 x kj for decoupled, 8 x kj for pairs).
  for (const Case& c : {Case{"decoupled", {{"kj", "32"}}, 0.90, "observed 0.983"},
                        Case{"decoupled", {{"kj", "128"}}, 0.97, "observed 1.000"},
                        Case{"decoupled", {{"kj", "32"}, {"combine", "vote"}}, 0.45, "observed 0.569"},
                        Case{"paired(groups=auto:2)", {{"kj", "32"}}, 0.88, "observed 0.956"},
                        Case{"paired(groups=auto:8)", {{"kj", "32"}}, 0.93, "observed 0.997"},
                        Case{"lsh(w=1.5)", {{"probes", "8"}}, 0.65, "observed 0.761"},
                        Case{"spilltree(tau=0.1)", {}, 0.95, "observed 0.981"},
                        Case{"spilltree(tau=0.05)", {}, 0.65, "observed 0.731"},
                        Case{"ivf", {}, 0.99, "observed 1.000"},
                        Case{"ivf", {{"nprobe", "2"}}, 0.8, "observed 0.867"}}) {
    auto index = make_index(c.spec);
    index->build(base.view());
    const Result r = run(*index, q, 10, index->make_query_params(c.query).get());
    const double rec = recall(r, ref);
    EXPECT_GE(rec, c.floor) << c.spec << " " << c.observed << ", got " << rec;
  }
}

}  // namespace
