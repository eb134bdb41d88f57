// Approximate peer adapters against recall floors (observed values in comments), their query knobs
// (more effort never lowers recall; the exhaustive setting is exact), and the exact peers on real pose
// data (the `tiny` database, built into a temporary cache; skipped when the mocap data is absent).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <random>
#include <unistd.h>
#include <cstdio>

#include "datasets_tools/data_dir.h"
#include "datasets_tools/database.h"
#include "search/index.h"
#include "search/brute.h"
#include "search/recall.h"
#include "search/registry.h"

namespace {

using posebench::search::Index;
using posebench::search::make_index;
using posebench::search::MatrixView;
using posebench::search::parse_spec;

// Pose-like synthetic data: 40 clusters spread along a 10-dimensional latent subspace of d = 24, plus
// isotropic noise, so the intrinsic dimension is low (as on mocap) but not trivially so.
std::vector<float> clustered(std::int64_t n, std::int64_t d, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> g(0.f, 1.f);
  const int latent = 10, clusters = 40;
  std::vector<float> basis(static_cast<std::size_t>(latent * d)), centres(static_cast<std::size_t>(clusters * d));
  std::mt19937 fixed(1234);  // same manifold for base and queries
  for (auto& x : basis) x = g(fixed);
  for (auto& x : centres) x = 3.f * g(fixed);
  std::vector<float> v(static_cast<std::size_t>(n * d));
  std::uniform_int_distribution<int> pick(0, clusters - 1);
  for (std::int64_t i = 0; i < n; ++i) {
    const int c = pick(rng);
    float z[10];
    for (auto& x : z) x = g(rng);
    for (std::int64_t j = 0; j < d; ++j) {
      float s = centres[static_cast<std::size_t>(c * d + j)] + 0.2f * g(rng);
      for (int l = 0; l < latent; ++l) s += 0.5f * z[l] * basis[static_cast<std::size_t>(l * d + j)];
      v[static_cast<std::size_t>(i * d + j)] = s;
    }
  }
  return v;
}

struct Answer {
  std::vector<std::int64_t> ids;
  std::vector<float> dists;
};

Answer run(const Index& index, MatrixView q, int k, const std::string& spec) {
  Answer a{std::vector<std::int64_t>(static_cast<std::size_t>(q.rows * k)),
           std::vector<float>(static_cast<std::size_t>(q.rows * k))};
  auto params = index.make_query_params(parse_spec(spec).query);
  index.search(q, k, a.ids.data(), a.dists.data(), params.get());
  return a;
}

// Tie-tolerant recall@k against brute force's answer, search/recall.h's definition.
double recall(const Answer& got, const Answer& truth, std::int64_t m, int k) {
  return posebench::search::tie_tolerant_recall(got.dists.data(), got.ids.data(), m, k, truth.dists.data(), k);
}

class PeersApprox : public ::testing::Test {
 protected:
  static constexpr std::int64_t kN = 6000, kD = 24, kM = 300;
  static constexpr int kK = 10;
  static void SetUpTestSuite() {
    base_ = new std::vector<float>(clustered(kN, kD, 1));
    queries_ = new std::vector<float>(clustered(kM, kD, 2));
    auto brute = make_index("brute");
    brute->build(base());
    truth_ = new Answer(run(*brute, queries(), kK, "brute"));
  }
  static void TearDownTestSuite() {
    delete base_;
    delete queries_;
    delete truth_;
  }
  static MatrixView base() { return {base_->data(), kN, kD}; }
  static MatrixView queries() { return {queries_->data(), kM, kD}; }

  // Builds `build_spec` once and returns recall@10 for each query spec.
  static std::vector<double> recalls(const std::string& build_spec, const std::vector<std::string>& query_specs) {
    auto index = make_index(build_spec);
    index->build(base());
    std::vector<double> out;
    for (const auto& s : query_specs) {
      out.push_back(recall(run(*index, queries(), kK, s), *truth_, kM, kK));
      if (std::getenv("POSEBENCH_TEST_VERBOSE")) std::fprintf(stderr, "observed %s / %s: recall@10 %.4f\n", build_spec.c_str(), s.c_str(), out.back());
    }
    return out;
  }

  static std::vector<float>* base_;
  static std::vector<float>* queries_;
  static Answer* truth_;
};
std::vector<float>* PeersApprox::base_ = nullptr;
std::vector<float>* PeersApprox::queries_ = nullptr;
Answer* PeersApprox::truth_ = nullptr;

TEST_F(PeersApprox, FlannRandomizedKdTreesReachTheirFloorAndChecksHelp) {
  const auto r = recalls("flann-randkd(trees=4)", {"flann-randkd(checks=16)", "flann-randkd(checks=128)",
                                                   "flann-randkd(checks=6000)"});
  EXPECT_GE(r[1], 0.93);  // observed 0.9743
  EXPECT_GT(r[1], r[0]);  // observed 0.5040 at checks=16
  EXPECT_GE(r[2], 0.999); // checks = n: every leaf, exact (observed 1.0000)
}

TEST_F(PeersApprox, FlannKMeansTreeReachesItsFloor) {
  const auto r = recalls("flann-kmeans(branching=16)", {"flann-kmeans(checks=32)", "flann-kmeans(checks=256)"});
  EXPECT_GE(r[1], 0.98);  // observed 1.0000
  EXPECT_GE(r[0], 0.85);  // observed 0.9050 at checks=32
  EXPECT_GE(r[1], r[0]);
}

TEST_F(PeersApprox, FlannAutotunedReachesItsTargetPrecision) {
  // Autotuning is slow (it times many candidate indexes): a 1500-point slice keeps it to seconds.
  auto index = make_index("flann-auto(target_precision=0.9)");
  index->build(MatrixView{base_->data(), 1500, kD});
  auto brute = make_index("brute");
  brute->build(MatrixView{base_->data(), 1500, kD});
  const double r = recall(run(*index, queries(), kK, "flann-auto"), run(*brute, queries(), kK, "brute"), kM, kK);
  if (std::getenv("POSEBENCH_TEST_VERBOSE")) std::fprintf(stderr, "observed flann-auto recall@10 %.4f\n", r);
  // FLANN picks the fastest configuration it *times* as reaching the target on its own sample of the base, so
  // which index it picks depends on machine load, and held-out queries score below the sample's 0.9.
  // Observed 1.0000 on an idle machine and 0.6637 on a loaded one; a broken adapter scores near 0.
  EXPECT_GE(r, 0.5);
}

TEST_F(PeersApprox, UnrealPcaKnnReachesItsFloorMoreCandidatesHelpAndTheFullSettingIsExact) {
  // 4 components of a 10-d latent manifold in 24-d: the projection loses much, so the candidates decide.
  const auto r = recalls("ue-pcaknn(pcs=4)", {"ue-pcaknn(candidates=10)", "ue-pcaknn(candidates=200)",
                                              "ue-pcaknn(candidates=6000)"});
  EXPECT_GT(r[1], r[0]);   // observed 0.1967 at 10 candidates
  EXPECT_GE(r[1], 0.80);   // observed 0.9040 at 200
  EXPECT_GE(r[2], 0.999);  // candidates = n: every row re-scored, exact (observed 1.0000)
  // pcs = d: the projection is a rotation, so the tree's neighbours are the true ones (observed 1.0000).
  EXPECT_GE(recalls("ue-pcaknn(pcs=24)", {"ue-pcaknn(candidates=10)"})[0], 0.999);
  // pcs = d and candidates = n: exact to the last digit, as brute (the re-scoring uses the core's kernel).
  auto index = make_index("ue-pcaknn(pcs=24)");
  index->build(base());
  const Answer a = run(*index, queries(), kK, "ue-pcaknn(candidates=6000)");
  for (std::size_t i = 0; i < a.dists.size(); ++i) ASSERT_EQ(a.dists[i], truth_->dists[i]) << i;
  EXPECT_THROW(make_index("ue-pcaknn(pcs=25)")->build(base()), posebench::search::SearchError);  // pcs > d
  EXPECT_THROW(index->make_query_params({{"candidates", "0"}}), posebench::search::SearchError);
}

TEST(PeersHolden, AabbBoxesPruneTimeCoherentRowsAndStayExact) {
  // Exact (the exact-peer sweeps check it against brute on random data, where consecutive rows share
  // nothing and no box prunes); here on what its boxes are for: clips, runs of consecutive rows that
  // move smoothly (random walks restarted every 400 rows), queried near frames of those clips.
  const std::int64_t n = 6000, d = 24, m = 200;
  const int k = 10;
  std::mt19937 rng(3);
  std::normal_distribution<float> g(0.f, 1.f);
  std::vector<float> base(static_cast<std::size_t>(n * d)), queries(static_cast<std::size_t>(m * d));
  for (std::int64_t i = 0; i < n; ++i)
    for (std::int64_t j = 0; j < d; ++j)
      base[i * d + j] = i % 400 == 0 ? 2.f * g(rng) : base[(i - 1) * d + j] + 0.05f * g(rng);
  std::uniform_int_distribution<std::int64_t> row(0, n - 1);
  for (std::int64_t q = 0; q < m; ++q) {
    const std::int64_t r = row(rng);
    for (std::int64_t j = 0; j < d; ++j) queries[q * d + j] = base[r * d + j] + 0.1f * g(rng);
  }
  const MatrixView b{base.data(), n, d}, qv{queries.data(), m, d};
  auto brute = make_index("brute");
  brute->build(b);
  const Answer truth = run(*brute, qv, k, "brute");
  auto index = make_index("mm-aabb");
  index->build(b);
  posebench::search::SearchStats stats;
  Answer a{std::vector<std::int64_t>(m * k), std::vector<float>(m * k)};
  index->search(qv, k, a.ids.data(), a.dists.data(), nullptr, &stats);
  for (std::size_t i = 0; i < a.dists.size(); ++i) ASSERT_NEAR(a.dists[i], truth.dists[i], 1e-4f * (1 + truth.dists[i])) << i;
  const double rows_per_query = static_cast<double>(stats.dist_evals) / m;
  if (std::getenv("POSEBENCH_TEST_VERBOSE")) std::fprintf(stderr, "observed mm-aabb: %.1f rows per query of %lld\n", rows_per_query, static_cast<long long>(n));
  EXPECT_LT(rows_per_query, 0.25 * n);  // observed 936.9 of 6000 (brute force: all 6000)
  EXPECT_THROW(make_index("mm-aabb(small=16,large=40)"), posebench::search::SearchError);
  EXPECT_THROW(make_index("mm-aabb(small=0)"), posebench::search::SearchError);
}

TEST_F(PeersApprox, EpsApproximateTreesStayAccurate) {
  // eps trades accuracy for speed; at eps = 1 the trees still find most true neighbours here.
  EXPECT_GE(recalls("nanoflann", {"nanoflann(eps=1)"})[0], 0.90);  // observed 1.0000 (bound sqrt(2) on dist)
  EXPECT_GE(recalls("ann-bd", {"ann-bd(eps=1)"})[0], 0.90);        // observed 0.9570 (bound 2 on dist)
  EXPECT_GE(recalls("ann-kd", {"ann-kd(eps=0.5)"})[0], 0.95);      // observed 1.0000 (bound 1.5)
}

TEST_F(PeersApprox, FaissHnswHonoursEfSearch) {
  // FAISS 1.7.3 caps the per-call efSearch at the index's own (default 16); the adapter sets the index's.
  // M=4: a sparse graph, so that ef_search 16 -> 128 still matters on this data.
  const auto r = recalls("faiss-hnsw(M=4)", {"faiss-hnsw(ef_search=4)", "faiss-hnsw(ef_search=16)",
                                             "faiss-hnsw(ef_search=128)"});
  EXPECT_GE(r[2], 0.95);         // observed 0.9977
  EXPECT_GT(r[2], r[1] + 0.05);  // ef_search above 16 takes effect (observed 0.8000 at 16; capped, 128 scored as 16 did)
  EXPECT_GT(r[1], r[0]);         // observed 0.5977 at ef_search=4
}

TEST_F(PeersApprox, FaissIvfHonoursNprobeAndIsExactWhenProbingAll) {
  const auto r = recalls("faiss-ivf(nlist=64)", {"faiss-ivf(nprobe=1)", "faiss-ivf(nprobe=8)", "faiss-ivf(nprobe=64)"});
  EXPECT_GE(r[1], 0.97);    // observed 1.0000
  EXPECT_GT(r[1], r[0]);    // observed 0.8970 at nprobe=1
  EXPECT_GE(r[2], 0.9999);  // every list probed: exact (observed 1.0000)
}

TEST_F(PeersApprox, FaissLshRerankedReachesItsFloor) {
  const auto r = recalls("faiss-lsh(nbits=128)", {"faiss-lsh(k_factor=2)", "faiss-lsh(k_factor=50)"});
  EXPECT_GE(r[1], 0.95);  // observed 1.0000 (500 Hamming candidates re-ranked)
  EXPECT_GT(r[1], r[0]);  // observed 0.8097 with 20 candidates
}

TEST_F(PeersApprox, HnswlibHonoursEf) {
  const auto r = recalls("hnswlib", {"hnswlib(ef=10)", "hnswlib(ef=128)"});
  EXPECT_GE(r[1], 0.98);  // observed 1.0000
  EXPECT_GE(r[0], 0.93);  // observed 0.9827 at ef=10 (0.9843 with order=id)
  EXPECT_GE(r[1], r[0]);
}

TEST_F(PeersApprox, HnswlibInsertionOrders) {
  // order=shuffled (the default) and order=id build different graphs; both reach the floor here (the
  // difference shows on simulated poses, docs/benchmarks.md), a seeded shuffle is the same every build.
  const auto id = recalls("hnswlib(order=id)", {"hnswlib(ef=10)"});
  const auto shuffled = recalls("hnswlib(order=shuffled)", {"hnswlib(ef=10)"});
  EXPECT_GE(id[0], 0.93);        // observed 0.9843
  EXPECT_GE(shuffled[0], 0.93);  // observed 0.9827
  auto a = make_index("hnswlib(seed=5)"), b = make_index("hnswlib(seed=5)");
  a->build(base());
  b->build(base());
  std::vector<std::int64_t> ia(kM * kK), ib(kM * kK);
  std::vector<float> da(kM * kK), db(kM * kK);
  a->search(queries(), kK, ia.data(), da.data());
  b->search(queries(), kK, ib.data(), db.data());
  EXPECT_EQ(ia, ib);
  EXPECT_EQ(da, db);
  EXPECT_EQ(parse_spec(a->spec()).build.at("order"), "shuffled");
  EXPECT_THROW(make_index("hnswlib(order=random)"), posebench::search::SearchError);
}

TEST_F(PeersApprox, PeersReportDistanceEvaluations) {
  for (const std::string spec : {"hnswlib", "faiss-ivf", "faiss-flat", "faiss-lsh", "ann-kd", "ann-bd", "nanoflann",
                                  "flann-kdtree", "flann-randkd", "flann-kmeans"}) {
    auto index = make_index(spec);
    index->build(base());
    posebench::search::SearchStats st;
    std::vector<std::int64_t> ids(kM * kK);
    std::vector<float> d(kM * kK);
    index->search(queries(), kK, ids.data(), d.data(), nullptr, &st);
    EXPECT_GT(st.dist_evals, 0u) << spec;
    EXPECT_LE(st.dist_evals, static_cast<std::uint64_t>(kM * kN) * 2) << spec;  // hnsw may revisit across layers
  }
}

// The exact peers on real pose data: the `tiny` database (876 frames of CMU, DeepMimic and Bandai clips),
// built into a temporary cache.
TEST(PeersRealData, ExactPeersMatchBruteOnTinyPoseDatabase) {
  std::string data_dir;
  try {
    data_dir = posebench::data::resolve_data_dir();
  } catch (const std::exception& e) {
    GTEST_SKIP() << "no mocap data: " << e.what();
  }
  const auto cache = std::filesystem::temp_directory_path() / ("posebench-peers-test-" + std::to_string(::getpid()));
  ::setenv("POSEBENCH_CACHE", cache.c_str(), 1);
  posebench::data::DatabaseSpec spec;
  spec.name = "tiny";
  posebench::data::PoseDatabase db;
  try {
    db = posebench::data::load_database(posebench::data::ensure_database(spec, data_dir, posebench::search::exact_knn));
  } catch (const posebench::data::MissingDataError& e) {
    std::filesystem::remove_all(cache);
    GTEST_SKIP() << e.what();
  }
  std::filesystem::remove_all(cache);
  const auto& qs = db.query_set("heldout");
  const int k = 10;
  auto brute = make_index("brute");
  brute->build(db.view());
  const Answer truth = run(*brute, qs.view(), k, "brute");
  for (const std::string s : {"flann-kdtree", "nanoflann", "ann-kd", "ann-bd", "faiss-flat"}) {
    auto index = make_index(s);
    index->build(db.view());
    const Answer a = run(*index, qs.view(), k, s);
    for (std::size_t i = 0; i < a.dists.size(); ++i)
      ASSERT_NEAR(a.dists[i], truth.dists[i], 1e-4f * (1 + truth.dists[i])) << s << " slot " << i;
    // The database's stored ground truth (k = 100) agrees too.
    for (std::int64_t q = 0; q < qs.queries.rows; ++q)
      for (int i = 0; i < k; ++i)
        ASSERT_NEAR(a.dists[static_cast<std::size_t>(q * k + i)], qs.gt_dists(q, i), 1e-4f * (1 + qs.gt_dists(q, i)))
            << s;
  }
}

}  // namespace
