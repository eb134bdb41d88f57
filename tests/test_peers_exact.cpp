// Exact peer adapters (flann-kdtree, nanoflann at eps=0, ann-kd / ann-bd at eps=0, faiss-flat) against the
// search core's brute-force oracle, through the same registry the benchmarks use. Distances are compared,
// not ids (ties may order differently). Plus: padding for k > n, bad input, eps guarantees, memory
// figures, and concurrent searches for every adapter.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <thread>

#include "search/index.h"
#include "search/registry.h"

namespace {

using posebench::search::Index;
using posebench::search::kNoDistance;
using posebench::search::kNoId;
using posebench::search::make_index;
using posebench::search::MatrixView;
using posebench::search::parse_spec;
using posebench::search::SearchError;

// Every exact peer configuration, from the registry's traits (peers only: ours have their own suite).
// Computed on first use, after static initialisation has registered every method.
const std::vector<std::string>& exact_peer_specs() {
  static const std::vector<std::string> specs = [] {
    std::vector<std::string> out;
    for (const auto& spec : posebench::search::exact_example_specs())
      if (posebench::search::method_info(parse_spec(spec).method).library != "posebench") out.push_back(spec);
    return out;
  }();
  return specs;
}

TEST(PeersExact, DerivedListHoldsTheExactConfigurations) {
  const auto& kExact = exact_peer_specs();
  for (const std::string want : {"flann-kdtree", "flann-kdtree(leaf=1)", "nanoflann", "nanoflann(leaf=3)", "ann-kd",
                                 "ann-bd", "ann-bd(bucket=8)", "faiss-flat"})
    EXPECT_NE(std::find(kExact.begin(), kExact.end(), want), kExact.end()) << want;
}

std::vector<float> gaussian(std::int64_t n, std::int64_t d, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> g(0.f, 1.f);
  std::vector<float> v(static_cast<std::size_t>(n * d));
  for (auto& x : v) x = g(rng);
  return v;
}

struct Answer {
  std::vector<std::int64_t> ids;
  std::vector<float> dists;
};

Answer run(const Index& index, const std::vector<float>& q, std::int64_t d, int k, const std::string& spec) {
  const std::int64_t m = static_cast<std::int64_t>(q.size()) / d;
  Answer a{std::vector<std::int64_t>(static_cast<std::size_t>(m * k)), std::vector<float>(static_cast<std::size_t>(m * k))};
  auto params = index.make_query_params(parse_spec(spec).query);
  index.search(MatrixView{q.data(), m, d}, k, a.ids.data(), a.dists.data(), params.get());
  return a;
}

std::unique_ptr<Index> built(const std::string& spec, const std::vector<float>& base, std::int64_t d) {
  auto index = make_index(spec);
  index->build(MatrixView{base.data(), static_cast<std::int64_t>(base.size()) / d, d});
  return index;
}

// Oracle distances must match to float rounding (the kernels sum in different orders; ANN in double).
// `rank_slack_sq` > 0: the peer ranks by a formula with a known float error (faiss-flat's batch path,
// |x|² + |y|² − 2<x,y>, errs by up to a few ulps of |x|² + |y|²), so in a near tie it may return the
// runner-up, whose exact squared distance then exceeds the nearest's by at most that error.
void expect_same_distances(const Answer& got, const Answer& want, const std::string& what, double rank_slack_sq = 0) {
  ASSERT_EQ(got.dists.size(), want.dists.size());
  for (std::size_t i = 0; i < want.dists.size(); ++i) {
    if (std::isinf(want.dists[i])) {
      EXPECT_TRUE(std::isinf(got.dists[i])) << what << " slot " << i;
      EXPECT_EQ(got.ids[i], kNoId) << what << " slot " << i;
      continue;
    }
    const double g = got.dists[i], w = want.dists[i];
    if (rank_slack_sq > 0 && g > w && g * g - w * w <= rank_slack_sq) continue;  // a near tie ranked in float
    EXPECT_NEAR(got.dists[i], want.dists[i], 1e-4f * (1.f + want.dists[i])) << what << " slot " << i;
    EXPECT_GE(got.ids[i], 0) << what << " slot " << i;
  }
}

TEST(PeersExact, MatchBruteOverSweepsOfNDK) {
  for (std::int64_t n : {1, 2, 9, 200, 2000})
    for (std::int64_t d : {1, 3, 13, 48}) {
      const auto base = gaussian(n, d, static_cast<unsigned>(n * 131 + d));
      const auto queries = gaussian(25, d, static_cast<unsigned>(n + d + 7));
      auto oracle = built("brute", base, d);
      // faiss-flat's ranking error bound: 8 float epsilons of the largest |x|² + |y|² (see above).
      auto max_norm_sq = [d](const std::vector<float>& v) {
        double best = 0;
        for (std::size_t r = 0; r + static_cast<std::size_t>(d) <= v.size(); r += static_cast<std::size_t>(d)) {
          double s2 = 0;
          for (std::int64_t c = 0; c < d; ++c) s2 += double(v[r + c]) * v[r + c];
          best = std::max(best, s2);
        }
        return best;
      };
      const double faiss_slack = 8.0 * 1.1920929e-7 * (max_norm_sq(base) + max_norm_sq(queries));
      for (int k : {1, 4, 10, 33}) {
        const Answer want = run(*oracle, queries, d, k, "brute");
        for (const auto& spec : exact_peer_specs()) {
          auto index = built(spec, base, d);
          expect_same_distances(run(*index, queries, d, k, spec), want,
                                spec + " n=" + std::to_string(n) + " d=" + std::to_string(d) + " k=" + std::to_string(k),
                                spec.rfind("faiss-flat", 0) == 0 ? faiss_slack : 0.0);
        }
      }
    }
}

TEST(PeersExact, DuplicatesAndTiesGiveTheOracleDistances) {
  // 40 distinct points, each repeated 6 times, on an integer grid: many exact ties.
  const std::int64_t d = 5;
  std::vector<float> base;
  std::mt19937 rng(3);
  std::uniform_int_distribution<int> cell(0, 3);
  for (int p = 0; p < 40; ++p) {
    std::vector<float> pt(d);
    for (auto& x : pt) x = static_cast<float>(cell(rng));
    for (int r = 0; r < 6; ++r) base.insert(base.end(), pt.begin(), pt.end());
  }
  std::vector<float> queries(base.begin(), base.begin() + 10 * d);  // queries on data points: distance 0
  const auto extra = gaussian(10, d, 9);
  queries.insert(queries.end(), extra.begin(), extra.end());
  auto oracle = built("brute", base, d);
  for (int k : {1, 6, 20}) {
    const Answer want = run(*oracle, queries, d, k, "brute");
    for (const auto& spec : exact_peer_specs()) {
      expect_same_distances(run(*built(spec, base, d), queries, d, k, spec), want, spec);
    }
  }
  // ANN's bd-tree would recurse forever on 6 identical points with bucket=1 (it did: a stack overflow in
  // rbd_tree). bucket=auto (the default) raises the bucket to 6; an explicit bucket=1 is refused with an
  // error naming the row and the bucket size that works.
  auto autob = built("ann-bd", base, d);
  EXPECT_EQ(autob->spec(), "ann-bd(bucket=6,split=suggest,shrink=suggest)");
  expect_same_distances(run(*autob, queries, d, 6, "ann-bd"), run(*oracle, queries, d, 6, "brute"), "ann-bd(auto)");
  try {
    built("ann-bd(bucket=1)", base, d);
    FAIL() << "ann-bd accepted points repeated beyond its bucket";
  } catch (const SearchError& e) {
    EXPECT_NE(std::string(e.what()).find("bucket=6"), std::string::npos) << e.what();
  }
  expect_same_distances(run(*built("ann-bd(bucket=6)", base, d), queries, d, 6, "ann-bd"), run(*oracle, queries, d, 6, "brute"),
                        "ann-bd(bucket=6)");
}

TEST(PeersExact, KLargerThanNIsPaddedForEveryPeer) {
  const std::int64_t d = 4, n = 3;
  const auto base = gaussian(n, d, 1);
  const auto queries = gaussian(2, d, 2);
  for (const auto& m : posebench::search::registered_methods()) {
    if (m.library == "posebench") continue;
    if (m.name == "flann-auto" || m.name == "faiss-ivf") continue;  // need >= 100 / nlist points; below
    auto index = built(m.name, base, d);
    const Answer a = run(*index, queries, d, 7, m.name);
    for (int q = 0; q < 2; ++q) {
      for (int i = 0; i < 3; ++i) {
        EXPECT_GE(a.ids[q * 7 + i], 0) << m.name;
        EXPECT_TRUE(std::isfinite(a.dists[q * 7 + i])) << m.name;
        if (i > 0) {
          EXPECT_LE(a.dists[q * 7 + i - 1], a.dists[q * 7 + i]) << m.name;
        }
      }
      for (int i = 3; i < 7; ++i) {
        EXPECT_EQ(a.ids[q * 7 + i], kNoId) << m.name;
        EXPECT_EQ(a.dists[q * 7 + i], kNoDistance) << m.name;
      }
    }
  }
  auto ivf = make_index("faiss-ivf(nlist=2)");
  ivf->build(MatrixView{base.data(), n, d});
  const Answer a = run(*ivf, queries, d, 7, "faiss-ivf(nlist=2,nprobe=2)");
  EXPECT_EQ(a.ids[6], kNoId);
  EXPECT_EQ(a.dists[6], kNoDistance);
}

TEST(PeersExact, BadInputIsAClearError) {
  const std::int64_t d = 6;
  const auto base = gaussian(50, d, 4);
  std::vector<float> ids_buf(0);
  for (const auto& m : posebench::search::registered_methods()) {
    if (m.library == "posebench") continue;
    const std::string spec = m.name == "faiss-ivf" ? "faiss-ivf(nlist=4)" : m.name;
    SCOPED_TRACE(spec);
    auto index = make_index(spec);
    std::int64_t id[8];
    float dist[8];
    const auto q = gaussian(1, d, 5);
    EXPECT_THROW(index->search(MatrixView{q.data(), 1, d}, 1, id, dist), SearchError);  // before build
    EXPECT_THROW(index->build(MatrixView{base.data(), 0, d}), SearchError);          // empty base
    std::vector<float> bad = base;
    bad[7] = std::nanf("");
    EXPECT_THROW(index->build(MatrixView{bad.data(), 50, d}), SearchError);  // NaN in base
    if (m.name == "flann-auto") {
      std::vector<float> big = gaussian(200, d, 6);
      index->build(MatrixView{big.data(), 200, d});
    } else {
      index->build(MatrixView{base.data(), 50, d});
    }
    EXPECT_THROW(index->search(MatrixView{q.data(), 1, d - 1}, 1, id, dist), SearchError);  // wrong dim
    EXPECT_THROW(index->search(MatrixView{q.data(), 1, d}, 0, id, dist), SearchError);      // k = 0
    std::vector<float> qnan = q;
    qnan[2] = std::numeric_limits<float>::infinity();
    EXPECT_THROW(index->search(MatrixView{qnan.data(), 1, d}, 1, id, dist), SearchError);  // inf query
    EXPECT_THROW(index->make_query_params({{"no_such_knob", "1"}}), SearchError);
    EXPECT_THROW(index->make_query_params({{"threads", "-1"}}), SearchError);
    try {
      index->make_query_params({{"no_such_knob", "1"}});
    } catch (const SearchError& e) {
      EXPECT_NE(std::string(e.what()).find("threads"), std::string::npos) << "error lists the valid ones: " << e.what();
    }
    // flann-auto may pick FLANN's linear index on so few points: nothing beyond the data, 0 bytes.
    if (m.name != "flann-auto") {
      EXPECT_GT(index->memory_bytes(), 0u) << "memory figure for " << spec;
    }
  }
  EXPECT_THROW(make_index("flann-kdtree(leaf=0)"), SearchError);
  EXPECT_THROW(make_index("hnswlib(M=x)"), SearchError);
  EXPECT_THROW(make_index("faiss-ivf(nlist=100)")->build(MatrixView{base.data(), 50, d}), SearchError);
}

// ANN bounds the TRUE distance: every returned i-th neighbour is within (1 + eps) of the true i-th.
TEST(PeersExact, AnnEpsGuaranteeHoldsOnTrueDistances) {
  const std::int64_t d = 12, n = 3000;
  const auto base = gaussian(n, d, 11);
  const auto queries = gaussian(200, d, 12);
  const int k = 10;
  const Answer truth = run(*built("brute", base, d), queries, d, k, "brute");
  for (const std::string tree : {"ann-kd", "ann-bd"}) {
    auto index = built(tree, base, d);
    for (double eps : {0.1, 0.5, 2.0}) {
      const std::string spec = tree + "(eps=" + std::to_string(eps) + ")";
      const Answer a = run(*index, queries, d, k, spec);
      for (std::size_t i = 0; i < a.dists.size(); ++i)
        ASSERT_LE(a.dists[i], (1.0 + eps) * truth.dists[i] * (1 + 1e-6) + 1e-6) << spec << " slot " << i;
    }
  }
}

// FLANN and nanoflann apply (1 + eps) to SQUARED distances: results within sqrt(1 + eps) of the truth.
TEST(PeersExact, FlannAndNanoflannEpsBoundSquaredDistances) {
  const std::int64_t d = 12, n = 3000;
  const auto base = gaussian(n, d, 21);
  const auto queries = gaussian(200, d, 22);
  const int k = 10;
  const Answer truth = run(*built("brute", base, d), queries, d, k, "brute");
  for (const std::string tree : {"flann-kdtree", "nanoflann"}) {
    auto index = built(tree, base, d);
    for (double eps : {0.5, 3.0}) {
      const std::string spec = tree + "(eps=" + std::to_string(eps) + ")";
      const Answer a = run(*index, queries, d, k, spec);
      for (std::size_t i = 0; i < a.dists.size(); ++i)
        ASSERT_LE(a.dists[i], std::sqrt(1.0 + eps) * truth.dists[i] * (1 + 1e-6) + 1e-6) << spec << " slot " << i;
    }
  }
}

// Every adapter claims search() is safe from several threads (ANN by serialising on a mutex, hnswlib by a
// shared lock on its ef). Four threads over one index must give the serial answers, also for hnswlib
// when the threads ask for different ef values at once.
TEST(PeersExact, ConcurrentSearchesMatchSerialOnes) {
  const std::int64_t d = 16, n = 3000;
  const auto base = gaussian(n, d, 31);
  const auto queries = gaussian(300, d, 32);
  const int k = 8;
  for (const auto& m : posebench::search::registered_methods()) {
    // flann-auto resolves to one of FLANN's indexes tested here, and autotuning this base takes ~60 s.
    if (m.library == "posebench" || m.name == "flann-auto") continue;
    SCOPED_TRACE(m.name);
    auto index = built(m.name, base, d);
    const std::vector<std::string> specs = m.name == "hnswlib"
        ? std::vector<std::string>{"hnswlib(ef=16)", "hnswlib(ef=64)", "hnswlib(ef=16)", "hnswlib(ef=200)"}
        : std::vector<std::string>(4, m.name);
    std::vector<Answer> serial;
    for (const auto& s : specs) serial.push_back(run(*index, queries, d, k, s));
    std::vector<Answer> parallel(4);
    std::vector<std::thread> threads;
    for (int t = 0; t < 4; ++t)
      threads.emplace_back([&, t] {
        for (int rep = 0; rep < 3; ++rep) parallel[t] = run(*index, queries, d, k, specs[t] + "");
      });
    for (auto& th : threads) th.join();
    for (int t = 0; t < 4; ++t) {
      EXPECT_EQ(parallel[t].ids, serial[t].ids) << specs[t];
      EXPECT_EQ(parallel[t].dists, serial[t].dists) << specs[t];
    }
  }
}

}  // namespace
