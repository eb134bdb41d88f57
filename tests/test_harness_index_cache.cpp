// The harness's index cache (`"index_cache": DIR`, bench/harness/index_cache.cpp) on a tiny synthetic
// database (plumbing only: no figure here is reported anywhere): the first run builds and saves every
// method that can be saved, the second loads them and gives bit-identical raw results with
// index_source "loaded" and no build_s; a truncated, corrupt or foreign entry is reported in the record,
// rebuilt and replaced, never trusted; methods that cannot be saved are built every time.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "bench/harness/config.h"
#include "bench/harness/results.h"
#include "bench/harness/runner.h"
#include "search/registry.h"
#include "harness_test_methods.h"

namespace fs = std::filesystem;
namespace pb = posebench::bench;
using nlohmann::json;

namespace {

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

class HarnessIndexCache : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = fs::temp_directory_path() / ("posebench_harness_index_cache_" + std::to_string(::getpid()));
    fs::remove_all(root_);
    harness_test::write_synthetic_database((root_ / "db").string(), 400, 8, 30, 11);
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }

  static json config_json() {
    return {{"name", "index-cache-test"},
            {"k", 5},
            {"threads", {1}},
            {"time_budget_s", 120},
            {"index_cache", (root_ / "indexes").string()},
            {"datasets", {{{"name", "synth"}, {"path", (root_ / "db").string()}}}},
            {"methods",
             {"kdtree",
              {{"spec", "hnswlib(M=8,ef_construction=40)"}, {"query", {{{"ef", 16}}, {{"ef", 64}}}}},
              {{"spec", "faiss-ivf(nlist=8)"}, {"query", {{{"nprobe", 1}}, {{"nprobe", 4}}}}},
              "faiss-hnsw(M=8)",
              "harness_test_exact"}}};
  }
  static json run(const std::string& out, const json& j = config_json()) {
    pb::RunOptions o;
    o.out_dir = (root_ / out).string();
    o.quiet = true;
    const pb::RunSummary s = pb::run_benchmarks(pb::parse_config(j, "index-cache-test.json", {}), o);
    EXPECT_EQ(s.failed, 0) << out;
    json records = json::array();
    for (const auto& f : pb::load_run_files(o.out_dir))
      for (const auto& r : f.at("records")) records.push_back(r);
    return records;
  }
  static const json& record_of(const json& records, const std::string& build_spec_prefix, std::size_t nth = 0) {
    for (const auto& r : records)
      if (r.at("build_spec").get<std::string>().rfind(build_spec_prefix, 0) == 0 && nth-- == 0) return r;
    throw std::runtime_error("no record of " + build_spec_prefix);
  }
  static std::string raw_of(const std::string& out, const json& rec, const char* file) {
    return slurp(root_ / out / rec.at("raw").get<std::string>() / file);
  }
  static inline fs::path root_;
};

const char* const kSaveable[] = {"kdtree", "hnswlib", "faiss-ivf", "faiss-hnsw"};

}  // namespace

TEST_F(HarnessIndexCache, SecondRunLoadsTheSavedIndexesAndAnswersIdentically) {
  const json first = run("first");
  ASSERT_EQ(first.size(), 1u + 2u + 2u + 1u + 1u);
  for (const auto& r : first) {
    EXPECT_EQ(r.at("status"), "ok") << r.dump();
    EXPECT_EQ(r.at("index_source"), "built") << r.at("build_spec");
    EXPECT_TRUE(r.at("build_s").is_number()) << r.at("build_spec");
    EXPECT_FALSE(r.contains("load_s"));
    EXPECT_FALSE(r.contains("index_cache_note")) << r.dump();
  }
  for (const char* m : kSaveable) {
    const json& r = record_of(first, m);
    ASSERT_TRUE(r.contains("index_file")) << m;
    EXPECT_TRUE(fs::exists(r.at("index_file").get<std::string>())) << m;
    EXPECT_TRUE(fs::exists(r.at("index_file").get<std::string>() + ".json")) << m;
    EXPECT_GE(r.at("save_s").get<double>(), 0.0) << m;
    EXPECT_GT(r.at("index_file_bytes").get<std::int64_t>(), 0) << m;
  }
  // The test method has no save/load: nothing cached, no cache fields.
  EXPECT_FALSE(record_of(first, "harness_test_exact").contains("index_file"));
  // The cache holds exactly the methods whose registry traits say saveable (MethodTraits::saveable).
  for (const auto& r : first) {
    const std::string m = r.at("method");
    EXPECT_EQ(r.contains("index_file"), posebench::search::method_info(m).traits.saveable) << m;
  }

  const json second = run("second");
  ASSERT_EQ(second.size(), first.size());
  for (const char* m : kSaveable)
    for (std::size_t i = 0; i < 2; ++i) {
      if (i == 1 && (std::string(m) == "kdtree" || std::string(m) == "faiss-hnsw")) continue;  // one sweep point
      const json& a = record_of(first, m, i);
      const json& b = record_of(second, m, i);
      EXPECT_EQ(b.at("index_source"), "loaded") << m;
      EXPECT_TRUE(b.at("build_s").is_null()) << m;  // a build-time column never holds a load time
      EXPECT_TRUE(b.at("build_rss_growth_bytes").is_null()) << m;
      EXPECT_GE(b.at("load_s").get<double>(), 0.0) << m;
      EXPECT_DOUBLE_EQ(b.at("cached_build_s").get<double>(), a.at("build_s").get<double>()) << m;
      EXPECT_EQ(b.at("index_file"), a.at("index_file")) << m;
      EXPECT_EQ(b.at("query_label"), a.at("query_label")) << m;
      // Bit-identical answers: the raw ids and distances files are the same bytes.
      EXPECT_EQ(raw_of("second", b, "ids.npy"), raw_of("first", a, "ids.npy")) << m;
      EXPECT_EQ(raw_of("second", b, "dists.npy"), raw_of("first", a, "dists.npy")) << m;
      EXPECT_EQ(b.at("recall_at_k"), a.at("recall_at_k")) << m;
    }
  EXPECT_EQ(record_of(second, "harness_test_exact").at("index_source"), "built");
}

TEST_F(HarnessIndexCache, BadEntriesAreReportedRebuiltAndReplaced) {
  json j = config_json();
  j["index_cache"] = (root_ / "bad-indexes").string();
  j["methods"] = {"kdtree", "hnswlib(M=8,ef_construction=40)", "faiss-ivf(nlist=8)"};
  const json first = run("bad-first", j);
  const std::string kd = record_of(first, "kdtree").at("index_file");
  const std::string hn = record_of(first, "hnswlib").at("index_file");
  const std::string iv = record_of(first, "faiss-ivf").at("index_file");
  const std::string good_kd = slurp(kd);
  // kdtree: truncated. hnswlib: one flipped payload byte. faiss-ivf: another method's file in its place.
  std::ofstream(kd, std::ios::binary | std::ios::trunc) << good_kd.substr(0, good_kd.size() / 2);
  std::string flipped = slurp(hn);
  flipped[flipped.size() - 3] = static_cast<char>(flipped[flipped.size() - 3] ^ 1);
  std::ofstream(hn, std::ios::binary | std::ios::trunc) << flipped;
  std::ofstream(iv, std::ios::binary | std::ios::trunc) << good_kd;

  const json second = run("bad-second", j);
  const auto expect_rebuilt = [&](const std::string& m, const std::string& why) {
    const json& r = record_of(second, m);
    EXPECT_EQ(r.at("index_source"), "built") << m;
    EXPECT_TRUE(r.at("build_s").is_number()) << m;
    ASSERT_TRUE(r.contains("index_cache_note")) << r.dump();
    const std::string note = r.at("index_cache_note");
    EXPECT_NE(note.find("cached index not used, rebuilt"), std::string::npos) << note;
    EXPECT_NE(note.find(why), std::string::npos) << note;
    EXPECT_NE(note.find(r.at("index_file").get<std::string>()), std::string::npos) << note;
    // Answers are the first run's (a fresh build of a deterministic single-threaded build).
    EXPECT_EQ(raw_of("bad-second", r, "ids.npy"), raw_of("bad-first", record_of(first, m), "ids.npy")) << m;
  };
  expect_rebuilt("kdtree", "truncated");
  expect_rebuilt("hnswlib", "corrupt");
  expect_rebuilt("faiss-ivf", "holds 'kdtree");  // a whole, valid file of another spec
  // The bad entries were replaced: the third run loads all three.
  const json third = run("bad-third", j);
  for (const char* m : {"kdtree", "hnswlib", "faiss-ivf"}) {
    EXPECT_EQ(record_of(third, m).at("index_source"), "loaded") << m;
    EXPECT_FALSE(record_of(third, m).contains("index_cache_note")) << m;
  }
}

// A process id that is not alive: a child that has exited and been reaped.
pid_t dead_pid() {
  const pid_t pid = ::fork();
  if (pid == 0) ::_exit(0);
  int status = 0;
  ::waitpid(pid, &status, 0);
  return pid;
}

// A load that died (a reader's crash, or the time budget killing a hanging load) leaves its marker; the
// next run drops that entry and rebuilds instead of dying on it again (it used to hit the time budget
// every run). A killed writer's sidecar temporary (<entry>.json.tmp-PID) is removed too.
TEST_F(HarnessIndexCache, AnEntryWhoseLoadDiedIsDroppedAndStaleSidecarTemporariesRemoved) {
  json j = config_json();
  j["index_cache"] = (root_ / "died-indexes").string();
  j["methods"] = {"kdtree"};
  const json first = run("died-first", j);
  const std::string kd = record_of(first, "kdtree").at("index_file");
  const pid_t dead = dead_pid();
  const std::string marker = kd + ".loading-" + std::to_string(dead), stale = kd + ".json.tmp-" + std::to_string(dead);
  std::ofstream(marker) << "\n";
  std::ofstream(stale) << "{";
  const json second = run("died-second", j);
  const json& r = record_of(second, "kdtree");
  EXPECT_EQ(r.at("index_source"), "built") << r.dump();
  EXPECT_NE(r.value("index_cache_note", "").find("an earlier run died while loading " + kd), std::string::npos) << r.dump();
  EXPECT_FALSE(fs::exists(marker));
  EXPECT_FALSE(fs::exists(stale));
  // Rebuilt and saved again: the next run loads it, and leaves no marker of its own.
  const json third = run("died-third", j);
  EXPECT_EQ(record_of(third, "kdtree").at("index_source"), "loaded");
  for (const auto& e : fs::directory_iterator(fs::path(kd).parent_path()))
    EXPECT_EQ(e.path().string().find(".loading-"), std::string::npos) << e.path();
}

TEST_F(HarnessIndexCache, AnUnwritableCacheIsANoteNotAFailedRun) {
  json j = config_json();
  fs::create_directories(root_ / "blocked");
  std::ofstream(root_ / "blocked" / "file") << "not a folder";
  j["index_cache"] = (root_ / "blocked" / "file" / "indexes").string();
  j["methods"] = {"kdtree"};
  const json recs = run("blocked", j);
  ASSERT_EQ(recs.size(), 1u);
  EXPECT_EQ(recs[0].at("status"), "ok");
  EXPECT_EQ(recs[0].at("index_source"), "built");
  EXPECT_NE(recs[0].value("index_cache_note", "").find("index not saved to the cache"), std::string::npos)
      << recs[0].dump();
}

TEST(HarnessIndexCacheConfig, IndexCacheMustBeAFolderName) {
  json j = {{"name", "x"},
            {"datasets", {{{"name", "synth"}, {"path", "/tmp"}}}},
            {"methods", {"kdtree"}},
            {"index_cache", ""}};
  EXPECT_THROW(
      {
        try {
          pb::parse_config(j, "c.json", {});
        } catch (const pb::ConfigError& e) {
          EXPECT_NE(std::string(e.what()).find("c.json.index_cache"), std::string::npos) << e.what();
          throw;
        }
      },
      pb::ConfigError);
  j["index_cache"] = 3;
  EXPECT_THROW(pb::parse_config(j, "c.json", {}), pb::ConfigError);
  j["index_cache"] = "{cache}/indexes";
  EXPECT_EQ(pb::parse_config(j, "c.json", {}).index_cache, "{cache}/indexes");
  j.erase("index_cache");
  EXPECT_EQ(pb::parse_config(j, "c.json", {}).index_cache, "");  // off by default
}
