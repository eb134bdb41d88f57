// Stream plumbing of the harness and the CLI (bench/harness/streams.h): stream starts, the folder format
// `posebench transitions` writes (OUT/streams/queries.npy + starts.npy, tested with hand-made files),
// and a whole stream run through `posebench run` on a synthetic database: one record per method with
// its speed-up over cold kdtree, its warm fraction and bit-identity to cold kdtree, and resume.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <random>

#include "bench/harness/config.h"
#include "bench/harness/results.h"
#include "bench/harness/runner.h"
#include "bench/harness/streams.h"
#include "datasets_tools/npy.h"
#include "harness_test_methods.h"

namespace fs = std::filesystem;
namespace pb = posebench::bench;
namespace data = posebench::data;
using nlohmann::json;

namespace {

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

fs::path temp_root(const std::string& what) {
  const fs::path p = fs::temp_directory_path() / ("posebench_streams_" + what + "_" + std::to_string(::getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

// Three random-walk streams of 40, 25 and 35 rows in d dims, written as OUT/streams/{queries,starts}.npy.
void write_stream_folder(const fs::path& out, std::int64_t d) {
  std::mt19937 rng(5);
  std::normal_distribution<float> g(0.f, 1.f);
  const std::vector<std::int64_t> starts = {0, 40, 65};
  data::Array2D<float> q(100, d);
  for (std::int64_t i = 0; i < q.rows; ++i)
    for (std::int64_t j = 0; j < d; ++j) {
      const bool first = std::find(starts.begin(), starts.end(), i) != starts.end();
      q(i, j) = first ? g(rng) : q(i - 1, j) + 0.02f * g(rng);
    }
  fs::create_directories(out / "streams");
  data::write_npy((out / "streams" / "queries.npy").string(), q);
  data::write_npy((out / "streams" / "starts.npy").string(), starts.data(), 3, 1);
}

}  // namespace

TEST(HarnessStreams, StartsAreChecked) {
  EXPECT_EQ(error_of([] { pb::check_stream_starts({0, 5, 9}, 10, "s"); }), "");
  EXPECT_NE(error_of([] { pb::check_stream_starts({}, 10, "s"); }).find("no stream starts"), std::string::npos);
  EXPECT_NE(error_of([] { pb::check_stream_starts({1, 5}, 10, "s"); }).find("must start at row 0"), std::string::npos);
  EXPECT_NE(error_of([] { pb::check_stream_starts({0, 5, 5}, 10, "s"); }).find("increase strictly; entry 2"),
            std::string::npos);
  EXPECT_NE(error_of([] { pb::check_stream_starts({0, 10}, 10, "s"); }).find("only 10 rows"), std::string::npos);
  EXPECT_NE(error_of([] { pb::check_stream_starts({0}, 0, "s"); }).find("no query rows"), std::string::npos);
}

TEST(HarnessStreams, HandMadeFolderIsRead) {
  const fs::path root = temp_root("folder");
  write_stream_folder(root / "out", 6);
  const pb::StreamQueries s = pb::read_stream_folder((root / "out").string(), 6, "folder:hand");
  EXPECT_EQ(s.queries.rows, 100);
  EXPECT_EQ(s.queries.cols, 6);
  EXPECT_EQ(s.starts, (std::vector<std::int64_t>{0, 40, 65}));
  // The two files directly in DIR work too.
  const pb::StreamQueries direct = pb::read_stream_folder((root / "out" / "streams").string(), 6, "x");
  EXPECT_EQ(direct.starts.size(), 3u);
  // Wrong dimension, missing starts, float starts, bad starts: errors naming the file.
  EXPECT_NE(error_of([&] { pb::read_stream_folder((root / "out").string(), 48, "x"); }).find("have 6 columns, the base has 48"),
            std::string::npos);
  fs::create_directories(root / "nostarts" / "streams");
  fs::copy_file(root / "out" / "streams" / "queries.npy", root / "nostarts" / "streams" / "queries.npy");
  EXPECT_NE(error_of([&] { pb::read_stream_folder((root / "nostarts").string(), 6, "x"); }).find("starts.npy does not exist"),
            std::string::npos);
  const float fstarts[] = {0.f, 40.f};
  data::write_npy((root / "nostarts" / "streams" / "starts.npy").string(), fstarts, 2, 1);
  EXPECT_NE(error_of([&] { pb::read_stream_folder((root / "nostarts").string(), 6, "x"); }).find("starts.npy"),
            std::string::npos);
  const std::int64_t bad[] = {0, 40, 30};
  data::write_npy((root / "nostarts" / "streams" / "starts.npy").string(), bad, 3, 1);
  EXPECT_NE(error_of([&] { pb::read_stream_folder((root / "nostarts").string(), 6, "x"); }).find("increase strictly"),
            std::string::npos);
  fs::remove_all(root);
}

TEST(HarnessStreams, StreamRunRecordsSpeedupWarmFractionAndIdentity) {
  const fs::path root = temp_root("run");
  harness_test::write_synthetic_database((root / "db").string(), 2000, 6, 5, 3);
  write_stream_folder(root / "ragdoll", 6);
  const json j = {{"name", "stream-test"},
                  {"k", 5},
                  {"threads", {1}},
                  {"time_budget_s", 120},
                  {"methods", {"kdtree"}},
                  {"streams",
                   {{"dataset", "synth"},
                    {"path", (root / "db").string()},
                    {"folders", {{"hand", (root / "ragdoll").string()}}},
                    {"repeats", 2},
                    {"methods", {"kdtree", "bbd(eps=0)", "brute"}}}}};
  const pb::Config c = pb::parse_config(j, "stream-test.json", {});
  pb::RunOptions o;
  o.out_dir = (root / "results").string();
  o.quiet = true;
  const pb::RunSummary s = pb::run_benchmarks(c, o);
  EXPECT_EQ(s.planned, 3);
  EXPECT_EQ(s.ok, 3);
  for (const std::string stem : {"stream-synth__kdtree_bounds-box_leaf-64_pcs-16_residual-norm_rotate-pca_split-median", "stream-synth__bbd_leaf-32_pcs-16",
                                 "stream-synth__brute"}) {
    const json f = pb::read_json((root / "results" / "runs" / (stem + ".json")).string());
    ASSERT_EQ(f["records"].size(), 1u) << stem;
    const json& r = f["records"][0];
    EXPECT_EQ(r["status"], "ok") << stem << r.dump();
    EXPECT_EQ(r["kind"], "stream");
    EXPECT_EQ(r["query_set"], "folder:hand");
    EXPECT_EQ(r["n_query"], 100);
    EXPECT_EQ(r["n_streams"], 3);
    EXPECT_TRUE(r["identical_to_cold"].get<bool>()) << stem;
    EXPECT_EQ(r["mismatched_cells"], 0);
    EXPECT_GT(r["speedup_vs_cold"].get<double>(), 0.0);
    EXPECT_GE(r["warm_fraction"].get<double>(), 0.0);
    EXPECT_LE(r["warm_fraction"].get<double>(), 1.0);
    if (stem == "stream-synth__brute") {
      EXPECT_EQ(r["warm_fraction"].get<double>(), 0.0);  // no warm start: the cold default
    }
    EXPECT_GT(r["latency_us_mean"].get<double>(), 0.0);
    EXPECT_GT(r["cold_latency_us_mean"].get<double>(), 0.0);
    EXPECT_EQ(r["cold_spec"], "kdtree");
  }
  // Resume: every stream run's file is complete (raw files checked), so nothing is redone.
  o.resume = true;
  const pb::RunSummary again = pb::run_benchmarks(c, o);
  EXPECT_EQ(again.skipped, 3);
  // A missing folder is an error before any run.
  json bad = j;
  bad["streams"]["folders"]["hand"] = (root / "nowhere").string();
  o.resume = false;
  o.out_dir = (root / "results2").string();
  EXPECT_NE(error_of([&] { pb::run_benchmarks(pb::parse_config(bad, "b.json", {}), o); }).find("does not exist"),
            std::string::npos);
  fs::remove_all(root);
}

TEST(HarnessStreams, ConfigErrorsNameTheEntry) {
  const json base = {{"methods", {"kdtree"}}, {"streams", {{"dataset", "synth"}, {"path", "/x"}, {"rates_hz", {30}}}}};
  EXPECT_EQ(error_of([&] { pb::parse_config(base, "c.json", {}); }), "");
  json j = base;
  j["streams"]["rates_hz"] = {0};
  EXPECT_NE(error_of([&] { pb::parse_config(j, "c.json", {}); }).find("c.json.streams.rates_hz"), std::string::npos);
  j = base;
  j["streams"].erase("rates_hz");
  EXPECT_NE(error_of([&] { pb::parse_config(j, "c.json", {}); }).find("no stream sources"), std::string::npos);
  j = base;
  j["streams"]["baseline"] = "lsh";
  EXPECT_NE(error_of([&] { pb::parse_config(j, "c.json", {}); }).find("not an exact method"), std::string::npos);
  j = base;
  j["streams"]["cross"] = {{{"by", "colour"}, {"value", "red"}}};
  EXPECT_NE(error_of([&] { pb::parse_config(j, "c.json", {}); }).find("'style' or 'content'"), std::string::npos);
  j = base;
  j["streams"]["cross"] = {{{"by", "style"}, {"value", "exhausted"}}};
  EXPECT_EQ(pb::parse_config(j, "c.json", {}).streams.source_names(),
            (std::vector<std::string>{"heldout@30hz", "cross-style-exhausted@30hz"}));
  EXPECT_EQ(pb::bandai_label("x/dataset-2_walk-turn-left_exhausted_012.bvh", "style"), "exhausted");
  EXPECT_EQ(pb::bandai_label("x/dataset-2_walk-turn-left_exhausted_012.bvh", "content"), "walk-turn-left");
  EXPECT_EQ(pb::bandai_label("x/01_01.bvh", "style"), "");
}
