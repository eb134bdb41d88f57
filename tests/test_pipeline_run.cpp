// The transitions run in process (transition_run.h): the output folder's files, resume reusing every
// record bit for bit, a changed setting redoing them; and the score table: one extra row reaches the
// records, the success test, the summary and summary.json's "scores", and a higher-is-better row counts
// its wins the other way.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <set>
#include <fstream>
#include <cmath>
#include <limits>
#include <string>
#include <unistd.h>

#include "bench/pipeline/scores.h"
#include "bench/pipeline/transition_run.h"
#include "bench/pipeline/transition_summary.h"
#include "bench/pipeline/transitions.h"
#include "datasets_tools/data_dir.h"
#include "search/brute.h"

using namespace posebench;
using namespace posebench::pipeline;
namespace fs = std::filesystem;

namespace {

struct TempDir {
  fs::path path;
  explicit TempDir(const std::string& name)
      : path(fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()))) {
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() { fs::remove_all(path); }
};

// Two walk hits on the tiny database (its own cache folder), brute and kdtree, one traced.
TransitionRunOptions small_run(const TempDir& dir) {
  ::setenv("POSEBENCH_CACHE", (dir.path / "cache").c_str(), 1);
  TransitionRunOptions o;
  o.dataset = "tiny";
  o.methods = {"kdtree"};
  o.kinds = {"walk-hit"};
  o.scenarios = 2;
  o.traces = 1;
  o.out = (dir.path / "out").string();
  o.data_dir = data::resolve_data_dir();
  o.quiet = true;
  o.environment = {{"test", true}};
  return o;
}

nlohmann::json read_json(const fs::path& p) {
  std::ifstream f(p);
  return nlohmann::json::parse(f);
}

}  // namespace

TEST(PipelineRun, WritesRecordsTracesStreamsAndSummaryAndResumesBitForBit) {
  TempDir dir("posebench_pipeline_run");
  TransitionRunOptions o = small_run(dir);
  const nlohmann::json doc = run_transitions(o);
  const fs::path out = o.out;
  ASSERT_TRUE(fs::exists(out / "summary.json"));
  EXPECT_EQ(read_json(out / "summary.json"), doc);
  EXPECT_EQ(doc["config"]["methods"], nlohmann::json({"brute", "kdtree"}));  // brute added, first
  EXPECT_EQ(doc["environment"], o.environment);
  ASSERT_EQ(doc["scenarios"].size(), 4u);  // 2 scenarios x 2 methods
  EXPECT_EQ(doc["scores"].size(), transition_scores().size());
  for (std::size_t i = 0; i < transition_scores().size(); ++i)
    EXPECT_EQ(doc["scores"][i]["name"], transition_scores()[i].name);
  int records = 0, streams = 0, traces = 0;
  for (const auto& e : fs::directory_iterator(out / "records")) {
    const std::string name = e.path().filename().string();
    records += name.size() > 5 && name.substr(name.size() - 5) == ".json" && name.find(".stream") == std::string::npos;
    streams += name.find(".stream.npy") != std::string::npos;
  }
  for (const auto& e : fs::directory_iterator(out / "traces")) traces += e.path().extension() == ".json";
  EXPECT_EQ(records, 2);
  EXPECT_EQ(streams, 2);
  // The first scenario (both methods), and the other too when it failed while the first did not: a failure
  // of a kind no trace showed yet is traced.
  std::set<std::string> failed;
  for (const auto& r : doc["scenarios"])
    if (r["success"] == false) failed.insert(r["scenario_id"].get<std::string>());
  const std::string first = doc["scenarios"][0]["scenario_id"];
  EXPECT_EQ(traces, 2 * (1 + (!failed.empty() && !failed.count(first) ? 1 : 0))) << doc["scenarios"].dump();
  EXPECT_TRUE(fs::exists(out / "streams" / "queries.npy"));
  EXPECT_EQ(doc["simulated_queries"]["rows"].get<int>(), 2);

  // Resume: every record is reused as written (latencies included), nothing is simulated again.
  o.resume = true;
  const nlohmann::json again = run_transitions(o);
  EXPECT_EQ(again["timing"]["resumed_scenarios"].get<int>(), 2);
  EXPECT_EQ(again["scenarios"], doc["scenarios"]);
  EXPECT_EQ(again["streams"]["sha256"], doc["streams"]["sha256"]);

  // A truncated trajectory is redone, not fatal; the rest is reused.
  fs::path stream;
  for (const auto& e : fs::directory_iterator(out / "records"))
    if (e.path().string().find(".stream.npy") != std::string::npos) stream = e.path();
  ASSERT_FALSE(stream.empty());
  fs::resize_file(stream, fs::file_size(stream) / 2);
  const nlohmann::json mended = run_transitions(o);
  EXPECT_EQ(mended["timing"]["resumed_scenarios"].get<int>(), 1);
  EXPECT_EQ(mended["streams"]["sha256"], doc["streams"]["sha256"]);  // the same trajectory, simulated again

  // A setting that shapes the records changes the fingerprint: resume redoes them.
  o.push_scale = 0.5;
  const nlohmann::json other = run_transitions(o);
  EXPECT_EQ(other["timing"]["resumed_scenarios"].get<int>(), 0);
  EXPECT_NE(other["scenarios"][0]["fingerprint"], doc["scenarios"][0]["fingerprint"]);
}

TEST(PipelineRun, BadOptionsFailBeforeAnyWork) {
  TempDir dir("posebench_pipeline_run_bad");
  TransitionRunOptions o = small_run(dir);
  o.kinds = {"no-such-kind"};
  EXPECT_THROW(run_transitions(o), std::runtime_error);
  o = small_run(dir);
  o.push_scale = -1;
  EXPECT_THROW(run_transitions(o), std::runtime_error);
  for (double bad : {-0.1, std::nan(""), std::numeric_limits<double>::infinity()}) {
    o = small_run(dir);
    o.external_budget = bad;
    try {
      run_transitions(o);
      ADD_FAILURE() << "external budget " << bad << " was accepted";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("--external-budget"), std::string::npos) << e.what();
    }
  }
  o = small_run(dir);
  o.methods = {"no_such_method"};
  EXPECT_ANY_THROW(run_transitions(o));
  const auto refused = [&](TransitionRunOptions bad, const std::string& names) {
    try {
      run_transitions(bad);
      ADD_FAILURE() << names << ": accepted";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(names), std::string::npos) << e.what();
    }
  };
  o = small_run(dir);
  o.handoff = "sometimes";
  refused(o, "--handoff");
  o = small_run(dir);
  o.characters = 0;
  refused(o, "--characters");
  o = small_run(dir);
  o.frame_budget_us = 0;
  refused(o, "--frame-budget-us");
  o = small_run(dir);
  o.latency_us = {{"hnswlib", 3.0}};
  refused(o, "hnswlib");
  o = small_run(dir);
  o.set = {{"blend_time=-1", "--set"}};
  refused(o, "blend_time");
  o = small_run(dir);
  o.set = {{"max_jerk_ratio=9", "--set"}};  // a success threshold is not a tunable
  refused(o, "unknown tunable");
  EXPECT_FALSE(fs::exists(dir.path / "out" / "summary.json"));
}

TEST(PipelineRun, InLoopAndSharedHandOffsAgreeForExactMethodsOnTime) {
  TempDir dir("posebench_pipeline_run_modes");
  TransitionRunOptions o = small_run(dir);
  o.scenarios = 4;
  o.traces = 0;
  o.latency_us = {{"brute", 0.0}, {"kdtree", 0.0}};
  o.handoff = "in-loop";
  const nlohmann::json in_loop = run_transitions(o);
  o.handoff = "shared";
  o.out = (dir.path / "shared").string();
  const nlohmann::json shared = run_transitions(o);
  const auto strip = [](nlohmann::json r) {
    r.erase("latency_us");  // the timed search's wall time
    return r;
  };
  ASSERT_EQ(in_loop["scenarios"].size(), shared["scenarios"].size());
  for (std::size_t i = 0; i < shared["scenarios"].size(); ++i)
    EXPECT_EQ(strip(in_loop["scenarios"][i]), strip(shared["scenarios"][i])) << i;
  EXPECT_EQ(in_loop["streams"]["sha256"], shared["streams"]["sha256"]);
  EXPECT_EQ(in_loop["config"]["latency_us"]["kdtree"].get<double>(), 0.0);
  // Charged latency: kdtree a frame late changes its own records only, and resume keeps the charge.
  o.handoff = "in-loop";
  o.latency_us = {{"brute", 0.0}, {"kdtree", 40.0}};
  o.out = (dir.path / "late").string();
  const nlohmann::json late = run_transitions(o);
  EXPECT_EQ(late["config"]["delay_frames"]["kdtree"].get<int>(), 1);
  for (const auto& r : late["scenarios"])
    EXPECT_EQ(r["handoff_delay_frames"].get<int>(), r["method"] == "brute" ? 0 : 1) << r["method"];
  o.latency_us.clear();  // measured now, were it not for the run's own latency.json
  o.resume = true;
  const nlohmann::json resumed = run_transitions(o);
  EXPECT_EQ(resumed["timing"]["resumed_scenarios"].get<int>(), 4);
  EXPECT_EQ(resumed["config"]["latency_us"], late["config"]["latency_us"]);
}

TEST(PipelineScores, AddingAScoreIsOneRowInTheTable) {
  TempDir dir("posebench_pipeline_scores");
  ::setenv("POSEBENCH_CACHE", (dir.path / "cache").c_str(), 1);
  data::DatabaseSpec spec;
  spec.name = "tiny";
  spec.holdout_every = 0;
  const data::PoseDatabase db =
      data::load_database(data::ensure_database(spec, data::resolve_data_dir(), search::exact_knn, nullptr), false);
  TransitionRunner runner(db, data::resolve_data_dir());
  const MethodUnderTest brute = runner.make_method("brute");
  const double t = 12 * 0.033332;  // walk frame 12: a transition from the mocap state that succeeds
  const Scenario s{"no_impact", "tiny/deepmimic/humanoid3d_walk.txt", t, "chest", 0, 0, "", false};
  const ScenarioResult r = runner.finish(s, runner.handoff_from_mocap(s.clip, t), brute);
  ASSERT_TRUE(r.success) << r.failure_reason;

  // The row: the number of trace frames, a success test that fails past 10 frames.
  ScoreTable table = transition_scores();
  table.push_back({"trace_frames", "frames", "trace length", Better::lower, 0.5,
                   [](const TransitionConfig&) { return 10.0; }, "", [](const ScenarioResult& x) {
                     return static_cast<double>(x.trace.frames.size());
                   }});
  const double frames = static_cast<double>(r.trace.frames.size());
  ASSERT_GT(frames, 10.0);
  const nlohmann::json rec = record_json(r, table);
  EXPECT_EQ(rec["trace_frames"].get<double>(), frames);
  EXPECT_FALSE(r.to_json().contains("trace_frames"));  // the built-in table is untouched

  ScenarioResult judged = r;
  judged.failures.clear();
  judged.failure_reason.clear();
  judge(runner.config(), judged, table);
  EXPECT_FALSE(judged.success);
  ASSERT_EQ(judged.failures.size(), 1u);
  char want[96];
  std::snprintf(want, sizeof want, "trace length %.2f frames over 10.00 frames", frames);
  EXPECT_EQ(judged.failures[0], want);

  nlohmann::json other = rec;
  other["method"] = "other";
  other["trace_frames"] = frames + 3;
  const auto sum = summarise_methods(nlohmann::json::array({rec, other}), {"brute", "other"}, {true, false},
                                     {"walk-hit"}, "brute", 100, 12, table);
  EXPECT_EQ(sum["other"]["kinds"]["all"]["trace_frames_mean"].get<double>(), frames + 3);
  EXPECT_EQ(sum["other"]["kinds"]["all"]["delta_vs_brute"]["trace_frames"]["mean"].get<double>(), 3.0);
  EXPECT_EQ(sum["other"]["kinds"]["all"]["delta_vs_brute"]["trace_frames"]["losses"].get<int>(), 1);

  // Higher is better: the same difference is a win.
  table.back().better = Better::higher;
  const auto up = summarise_methods(nlohmann::json::array({rec, other}), {"brute", "other"}, {true, false},
                                    {"walk-hit"}, "brute", 100, 12, table);
  EXPECT_EQ(up["other"]["kinds"]["all"]["delta_vs_brute"]["trace_frames"]["wins"].get<int>(), 1);

  const nlohmann::json rows = scores_json(runner.config(), table);
  ASSERT_EQ(rows.size(), table.size());
  EXPECT_EQ(rows.back()["name"], "trace_frames");
  EXPECT_EQ(rows.back()["better"], "higher");
  EXPECT_EQ(rows.back()["threshold"].get<double>(), 10.0);
  EXPECT_TRUE(rows[1]["threshold"].is_null());  // blend_jump_cm is no success test
  EXPECT_EQ(rows[0]["threshold"].get<double>(), runner.config().success_residual_cm);
}

TEST(PipelineRun, TracesSpreadOverTheKindsAndFailureKindsAreNamedAlike) {
  // Draw order walk, walk, walk, fall, stand, walk, fall: --traces 3 takes one of each kind first.
  std::vector<Scenario> sc;
  for (const char* k : {"walk-hit", "walk-hit", "walk-hit", "fall", "stand-push", "walk-hit", "fall"}) {
    Scenario s;
    s.kind = k;
    sc.push_back(s);
  }
  EXPECT_EQ(traced_scenarios(sc, 3), (std::vector<bool>{true, false, false, true, true, false, false}));
  EXPECT_EQ(traced_scenarios(sc, 5), (std::vector<bool>{true, true, false, true, true, false, true}));
  EXPECT_EQ(traced_scenarios(sc, 0), std::vector<bool>(7, false));
  EXPECT_EQ(traced_scenarios(sc, 100), std::vector<bool>(7, true));   // no more than there are
  EXPECT_EQ(failure_kind("fell: root below 0.35 m at 1.20 s"), "fell");
  EXPECT_EQ(failure_kind("blend jump 12.5 cm  > 8"), "blend jump # cm > #");   // as reason_kind groups them
  EXPECT_EQ(failure_kind("exploding: joint 3 separated by 0.11 m"), "exploding");
  EXPECT_EQ(failure_kind(""), "");
}
