// The real `tiny` database (CMU, DeepMimic and Bandai clips, 30 Hz) for test suites that search real
// poses: built by the data tools into a per-process temporary cache, loaded, the cache removed.
// Lifetime: the returned databases are owned by the caller (a suite's static, deleted in TearDownTestSuite).
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <exception>
#include <filesystem>
#include <string>
#include <vector>

#include "datasets_tools/data_dir.h"
#include "datasets_tools/database.h"
#include "search/brute.h"

namespace posebench::testing {

/// The tiny database with every clip in the base (holdout_every = 0: the pipeline's getup clips must be
/// findable), built once per process into a temporary folder named by `tag`, which is removed.
inline const data::PoseDatabase& tiny_pipeline_db(const std::string& tag) {
  static const data::PoseDatabase db = [&] {
    data::DatabaseSpec spec;
    spec.name = "tiny";
    spec.holdout_every = 0;
    const std::string out =
        (std::filesystem::temp_directory_path() / ("posebench_" + tag + "_" + std::to_string(::getpid()))).string();
    data::build_database(spec, data::resolve_data_dir(), out, search::exact_knn);
    data::PoseDatabase d = data::load_database(out, false);
    std::filesystem::remove_all(out);
    return d;
  }();
  return db;
}

/// One database per velocity weight (0: the 48-d positions only). Returns "" on success, otherwise why
/// the suite must skip (no mocap data); the caller passes that to GTEST_SKIP.
inline std::string load_tiny_databases(const std::string& tag, const std::vector<double>& velocity_weights,
                                       std::vector<data::PoseDatabase*>& out) {
  std::string data_dir;
  try {
    data_dir = data::resolve_data_dir();
  } catch (const std::exception& e) {
    return std::string("no mocap data: ") + e.what();
  }
  const auto cache = std::filesystem::temp_directory_path() / ("posebench-" + tag + "-" + std::to_string(::getpid()));
  ::setenv("POSEBENCH_CACHE", cache.c_str(), 1);
  std::string skip;
  try {
    for (double w : velocity_weights) {
      data::DatabaseSpec spec;
      spec.name = "tiny";
      spec.velocity_weight = w;
      out.push_back(new data::PoseDatabase(data::load_database(data::ensure_database(spec, data_dir, search::exact_knn))));
    }
  } catch (const data::MissingDataError& e) {
    skip = e.what();
  }
  std::filesystem::remove_all(cache);
  return skip;
}

/// A suite fixture with the tiny database at d = 48 (db48_, positions) and d = 96 (db96_, velocity
/// weight 0.1), loaded once per suite and deleted after it; every test skips, saying why, when there is
/// no mocap data. Use: `class MySuite : public TinyDatabases<MySuite> { public: static constexpr const
/// char* kTag = "my-test"; };` (kTag names the suite's temporary cache).
template <class Suite>
class TinyDatabases : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    std::vector<data::PoseDatabase*> dbs;
    skip_ = load_tiny_databases(Suite::kTag, {0.0, 0.1}, dbs);
    if (skip_.empty()) {
      db48_ = dbs[0];
      db96_ = dbs[1];
    }
  }
  static void TearDownTestSuite() {
    delete db48_;
    delete db96_;
    db48_ = db96_ = nullptr;
  }
  void SetUp() override {
    if (!skip_.empty()) GTEST_SKIP() << skip_;
  }
  static inline data::PoseDatabase* db48_ = nullptr;
  static inline data::PoseDatabase* db96_ = nullptr;
  static inline std::string skip_;
};

}  // namespace posebench::testing
