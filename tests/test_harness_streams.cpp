// Stream plumbing of the harness and the CLI (bench/harness/streams.h): stream starts, the folder format
// `posebench transitions` writes (OUT/streams/queries.npy + starts.npy, tested with hand-made files),
// and a whole stream run through `posebench run` on a synthetic database: one record per method with
// its speed-up over cold kdtree, its warm fraction and bit-identity to cold kdtree, and resume.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <random>

#include "bench/harness/config.h"
#include "bench/harness/plan.h"
#include "bench/harness/results.h"
#include "bench/harness/runner.h"
#include "bench/harness/streams.h"
#include "datasets_tools/data_dir.h"
#include "datasets_tools/npy.h"
#include "harness_test_methods.h"
#include "search/brute.h"
#include "search/registry.h"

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
  for (const std::string stem : {"stream-synth__kdtree_bounds-box_codes-f32_leaf-64_pcs-16_residual-norm_rotate-pca_split-median", "stream-synth__bbd_leaf-32_pcs-16",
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
  EXPECT_EQ(pb::parse_config(j, "c.json", {}).streams.at(0).source_names(),
            (std::vector<std::string>{"heldout@30hz", "cross-style-exhausted@30hz"}));
  j["streams"]["intervals"] = {1, 5};
  EXPECT_EQ(pb::parse_config(j, "c.json", {}).streams.at(0).source_names(),
            (std::vector<std::string>{"heldout@30hz", "heldout@30hz-every5", "cross-style-exhausted@30hz",
                                      "cross-style-exhausted@30hz-every5"}));
  for (const json& bad : {json::array({0}), json::array({5, 5}), json::array(), json("5")}) {
    j["streams"]["intervals"] = bad;
    EXPECT_NE(error_of([&] { pb::parse_config(j, "c.json", {}); }).find("c.json.streams.intervals"), std::string::npos)
        << bad.dump();
  }
  // A player's noise is for motion-matching streams, where it is on unless turned off.
  j = base;
  j["streams"]["trajectory_noise"] = {{"tau_s", 0.2}};
  EXPECT_NE(error_of([&] { pb::parse_config(j, "c.json", {}); }).find("c.json.streams.trajectory_noise"), std::string::npos);
  j["streams"]["build"] = {{"features", "motion-matching"}};
  const pb::Config mm = pb::parse_config(j, "c.json", {});
  ASSERT_TRUE(mm.streams.at(0).trajectory_noise.has_value());
  EXPECT_EQ(mm.streams.at(0).trajectory_noise->tau_s, 0.2);
  EXPECT_EQ(mm.streams.at(0).trajectory_noise->position_m, 0.1);
  j["streams"]["trajectory_noise"] = {{"sigma", 1}};
  EXPECT_NE(error_of([&] { pb::parse_config(j, "c.json", {}); }).find("sigma"), std::string::npos);
  j["streams"]["trajectory_noise"] = false;
  EXPECT_FALSE(pb::parse_config(j, "c.json", {}).streams.at(0).trajectory_noise.has_value());
  j["streams"].erase("trajectory_noise");
  EXPECT_TRUE(pb::parse_config(j, "c.json", {}).streams.at(0).trajectory_noise.has_value());
  // Several sections, each labelled; a label and method given twice would share a result file.
  json two = base;
  json a = base["streams"], b = base["streams"];
  a["name"] = "synth-a";
  b["name"] = "synth-b";
  two["streams"] = {a, b};
  const auto runs = pb::plan_runs(pb::parse_config(two, "c.json", {}));
  ASSERT_EQ(runs.size(), 4u);
  EXPECT_EQ(runs[0].dataset, "synth-a");
  EXPECT_EQ(runs[2].dataset, "synth-b");
  EXPECT_EQ(runs[2].stream_section, 1);
  two["streams"][1]["name"] = "synth-a";
  EXPECT_NE(error_of([&] { pb::plan_runs(pb::parse_config(two, "c.json", {})); }).find("would share the result file"),
            std::string::npos);
  two["streams"][1]["name"] = "a b";
  EXPECT_NE(error_of([&] { pb::parse_config(two, "c.json", {}); }).find("c.json.streams[1].name"), std::string::npos);
  two["streams"] = json::array();
  EXPECT_NE(error_of([&] { pb::parse_config(two, "c.json", {}); }).find("c.json.streams"), std::string::npos);
  EXPECT_EQ(pb::bandai_label("x/dataset-2_walk-turn-left_exhausted_012.bvh", "style"), "exhausted");
  EXPECT_EQ(pb::bandai_label("x/dataset-2_walk-turn-left_exhausted_012.bvh", "content"), "walk-turn-left");
  EXPECT_EQ(pb::bandai_label("x/01_01.bvh", "style"), "");
}

// Motion-matching streams of the real tiny data at 60 Hz (two held-out BVH clips; the DeepMimic one is
// skipped and counted): the rows are the builder's own (every held-out query row is among them), an
// interval takes every n-th row from each clip's first, a player's noise moves only the trajectory
// columns and is fixed by its seed, and warm kdtree and bbd(eps=0) streams answer every one of these
// sources exactly as cold brute force does (ids and distance bits).
TEST(HarnessStreams, MotionMatchingStreamsAreTheBuildersRowsWithAPlayersNoiseAndEqualColdSearch) {
  std::string data_dir;
  try {
    data_dir = data::resolve_data_dir();
  } catch (const std::exception& e) {
    GTEST_SKIP() << "no mocap data: " << e.what();
  }
  const fs::path root = temp_root("mm");
  data::DatabaseSpec spec;
  spec.name = "tiny";
  spec.rate_hz = 60;
  spec.holdout_every = 2;
  spec.feature_kind = "motion-matching";
  const std::string folder = (root / "db").string();
  data::build_database(spec, data_dir, folder, posebench::search::exact_knn);
  const data::PoseDatabase db = data::load_database(folder);
  ASSERT_EQ(db.dim(), 27);

  const pb::StreamQueries plain = pb::heldout_clip_streams(folder, 60, 0, "heldout@60hz");
  EXPECT_EQ(plain.starts.size(), 2u);
  EXPECT_EQ(plain.meta["clips_deepmimic_not_streamed"], 1);
  const data::QuerySet& held = db.query_set("heldout");
  std::int64_t checked = 0;
  for (std::int64_t i = 0; i < held.queries.rows; ++i) {
    if (db.manifest["sources"][held.frames(i, 0)].value("family", "") == "deepmimic") continue;  // not streamed
    ++checked;
    bool found = false;
    for (std::int64_t r = 0; r < plain.queries.rows && !found; ++r) {
      float worst = 0;
      for (int c = 0; c < 27; ++c) worst = std::max(worst, std::abs(plain.queries(r, c) - held.queries(i, c)));
      found = worst <= 1e-5f;
    }
    ASSERT_TRUE(found) << "held-out query " << i << " is not a row of the re-read clips";
  }
  EXPECT_GT(checked, 50);

  pb::StreamShape every5;
  every5.interval = 5;
  const pb::StreamQueries fifth = pb::heldout_clip_streams(folder, 60, 0, "heldout@60hz-every5", every5);
  ASSERT_EQ(fifth.starts.size(), plain.starts.size());
  std::int64_t expected_rows = 0;
  for (std::size_t s = 0; s < plain.starts.size(); ++s) {
    const std::int64_t begin = plain.starts[s];
    const std::int64_t end = s + 1 < plain.starts.size() ? plain.starts[s + 1] : plain.queries.rows;
    EXPECT_EQ(fifth.starts[s], expected_rows);
    for (std::int64_t t = begin; t < end; t += 5, ++expected_rows)
      for (int c = 0; c < 27; ++c) ASSERT_EQ(fifth.queries(expected_rows, c), plain.queries(t, c)) << t;
  }
  EXPECT_EQ(fifth.queries.rows, expected_rows);
  pb::StreamShape none;
  none.interval = 0;
  EXPECT_NE(error_of([&] { pb::heldout_clip_streams(folder, 60, 0, "x", none); }).find("search interval must be >= 1"),
            std::string::npos);
  EXPECT_EQ(fifth.meta["search_hz"], 12.0);

  pb::StreamShape noisy;
  noisy.trajectory_noise = data::TrajectoryNoise{};
  const pb::StreamQueries player = pb::heldout_clip_streams(folder, 60, 0, "heldout@60hz", noisy);
  ASSERT_EQ(player.queries.rows, plain.queries.rows);
  std::int64_t moved = 0;
  for (std::int64_t r = 0; r < plain.queries.rows; ++r) {
    for (int c = 0; c < 15; ++c) ASSERT_EQ(player.queries(r, c), plain.queries(r, c)) << "feet/hip column " << c;
    bool m = false;
    for (int c = 15; c < 27; ++c) m = m || player.queries(r, c) != plain.queries(r, c);
    moved += m;
  }
  EXPECT_EQ(moved, plain.queries.rows);
  EXPECT_EQ(pb::heldout_clip_streams(folder, 60, 0, "again", noisy).queries.data, player.queries.data);
  pb::StreamShape jittery = noisy, every10 = noisy;
  jittery.trajectory_noise->smooth = false;
  every10.interval = 10;
  every10.trajectory_noise->tau_s = 0;

  // Every source, warm, equals cold brute force bit for bit.
  auto brute = posebench::search::make_index("brute");
  brute->build(db.view());
  std::vector<pb::StreamQueries> sources = {plain, fifth, player,
                                            pb::heldout_clip_streams(folder, 60, 0, "rough", jittery),
                                            pb::heldout_clip_streams(folder, 60, 0, "iid@6hz", every10)};
  for (const std::string spec_text : {"kdtree", "bbd(eps=0)"}) {
    auto index = posebench::search::make_index(spec_text);
    index->build(db.view());
    const auto qp = index->make_query_params({});
    for (const auto& src : sources) {
      const posebench::search::MatrixView qv{src.queries.data.data(), src.queries.rows, src.queries.cols};
      const pb::StreamPass cold = pb::time_cold(*brute, qv, 10, nullptr);
      const pb::StreamPass warm = pb::time_stream(*index, qv, src.starts, 10, qp.get(), {});
      EXPECT_EQ(pb::count_mismatches(warm, cold), 0) << spec_text << " " << src.name;
      if (&src == &sources[0] || &src == &sources[2]) {  // every frame: most queries are warm
        EXPECT_GT(warm.stats.warm_queries, static_cast<std::uint64_t>(qv.rows / 2)) << spec_text << " " << src.name;
      }
    }
  }

  // Noise needs a motion-matching database: a pose one is refused by name.
  data::DatabaseSpec pose = spec;
  pose.feature_kind = "pose";
  const std::string pose_folder = (root / "pose").string();
  data::build_database(pose, data_dir, pose_folder, posebench::search::exact_knn);
  EXPECT_NE(error_of([&] { pb::heldout_clip_streams(pose_folder, 60, 0, "p", noisy); })
                .find("trajectory noise applies to motion-matching databases"),
            std::string::npos);
  EXPECT_EQ(pb::heldout_clip_streams(pose_folder, 60, 0, "p").queries.cols, 48);
  fs::remove_all(root);
}
