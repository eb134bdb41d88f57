// Test-only search methods for the harness tests (registered from this header, which exactly one
// test file per executable includes): an exact scan with a build and a query parameter, a method
// whose search crashes the process, and one whose search never finishes in time. Plus a tiny
// synthetic pose database written with the data library's npy/database writers (plumbing only:
// reported figures always come from real data).
#pragma once

#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>
#include <random>
#include <thread>

#include "datasets_tools/database.h"
#include "search/registry.h"

namespace harness_test {

using namespace posebench;

struct ExactParams : search::QueryParams {
  double eps = 0;
};

enum class Behaviour { Exact, Crash, Sleep };

class TestIndex : public search::Index {
 public:
  TestIndex(std::string name, Behaviour b, int leaf) : name_(std::move(name)), b_(b), leaf_(leaf) {}
  std::string spec() const override { return name_ + "(leaf=" + std::to_string(leaf_) + ")"; }
  void build(search::MatrixView base) override { base_ = base; }
  std::unique_ptr<search::QueryParams> make_query_params(const search::ParamMap& p) const override {
    auto out = std::make_unique<ExactParams>();
    for (const auto& [k, v] : p) {
      if (k != "eps") throw search::SearchError("unknown query parameter '" + k + "'");
      out->eps = search::param_double(p, "eps");
      if (out->eps < 0) throw search::SearchError("eps must be >= 0, got " + v);
    }
    return out;
  }
  void search(search::MatrixView q, int k, std::int64_t* ids, float* dists, const search::QueryParams*,
              search::SearchStats* stats) const override {
    if (b_ == Behaviour::Crash) raise(SIGSEGV);
    if (b_ == Behaviour::Sleep) std::this_thread::sleep_for(std::chrono::seconds(60));
    for (std::int64_t i = 0; i < q.rows; ++i) {
      std::vector<std::pair<float, std::int64_t>> all;
      for (std::int64_t j = 0; j < base_.rows; ++j) {
        double s = 0;
        for (std::int64_t c = 0; c < q.cols; ++c) s += std::pow(double(q.row(i)[c]) - base_.row(j)[c], 2);
        all.push_back({static_cast<float>(std::sqrt(s)), j});
      }
      std::sort(all.begin(), all.end());
      for (int r = 0; r < k; ++r) {
        ids[i * k + r] = r < base_.rows ? all[r].second : search::kNoId;
        dists[i * k + r] = r < base_.rows ? all[r].first : search::kNoDistance;
      }
      if (stats) stats->dist_evals += static_cast<std::uint64_t>(base_.rows);
    }
  }
  std::size_t memory_bytes() const override { return 0; }
  std::int64_t size() const override { return base_.rows; }
  std::int64_t dim() const override { return base_.cols; }

 private:
  std::string name_;
  Behaviour b_;
  int leaf_;
  search::MatrixView base_;
};

inline search::MethodInfo test_method(const std::string& name, Behaviour b) {
  return {name, "posebench-test", "harness test method",
          {{"leaf", "8", search::ParamInfo::Kind::Build, "unused"}, {"eps", "0", search::ParamInfo::Kind::Query, "unused"}},
          [name, b](const search::ParamMap& p) {
            const int leaf = search::param_int(p, "leaf");
            if (leaf < 1) throw search::SearchError("leaf must be >= 1");
            return std::make_unique<TestIndex>(name, b, leaf);
          }};
}

POSEBENCH_REGISTER_INDEX(test_method("harness_test_exact", Behaviour::Exact));
POSEBENCH_REGISTER_INDEX(test_method("harness_test_crash", Behaviour::Crash));
POSEBENCH_REGISTER_INDEX(test_method("harness_test_sleep", Behaviour::Sleep));

/// Writes a random n × d database with a "heldout" query set of m queries and exact ground truth
/// (100 neighbours, computed by a plain double-precision scan) to `path`.
inline void write_synthetic_database(const std::string& path, std::int64_t n, std::int64_t d, std::int64_t m,
                                     std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> g(0.f, 1.f);
  data::PoseDatabase db;
  db.features = data::Array2D<float>(n, d);
  for (auto& v : db.features.data) v = g(rng);
  db.frames = data::Array2D<std::int32_t>(n, 2);
  db.manifest = {{"schema_version", data::kDatabaseSchemaVersion}, {"dataset", "synthetic"}, {"rate_hz", 30.0},
                 {"sources", nlohmann::json::array()}};
  data::QuerySet qs;
  qs.name = "heldout";
  qs.queries = data::Array2D<float>(m, d);
  for (auto& v : qs.queries.data) v = g(rng);
  qs.frames = data::Array2D<std::int32_t>(m, 2, -1);
  const int gk = data::kGroundTruthK;
  qs.gt_ids = data::Array2D<std::int64_t>(m, gk, -1);
  qs.gt_dists = data::Array2D<float>(m, gk, search::kNoDistance);
  for (std::int64_t i = 0; i < m; ++i) {
    std::vector<std::pair<double, std::int64_t>> all;
    for (std::int64_t j = 0; j < n; ++j) {
      double s = 0;
      for (std::int64_t c = 0; c < d; ++c) s += std::pow(double(qs.queries(i, c)) - db.features(j, c), 2);
      all.push_back({std::sqrt(s), j});
    }
    std::sort(all.begin(), all.end());
    for (int r = 0; r < gk && r < n; ++r) {
      qs.gt_ids(i, r) = all[r].second;
      qs.gt_dists(i, r) = static_cast<float>(all[r].first);
    }
  }
  qs.meta = {{"set", "heldout"}, {"m", m}, {"k", gk}};
  db.query_sets.emplace("heldout", std::move(qs));
  data::write_database(path, db);
}

}  // namespace harness_test
