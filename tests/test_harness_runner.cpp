// `posebench run` plumbing on a tiny synthetic database (no figure here is reported anywhere):
// result files and raw results, metrics of an exact method, a crashing run and a run over its time
// budget recorded as failed while the sweep goes on, resume, and refusing a folder of another schema.
#include <gtest/gtest.h>

#include <filesystem>

#include "bench/harness/config.h"
#include "bench/harness/results.h"
#include "bench/harness/runner.h"
#include "harness_test_methods.h"

namespace fs = std::filesystem;
namespace pb = posebench::bench;
using nlohmann::json;

namespace {

class HarnessRunner : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = fs::temp_directory_path() / ("posebench_harness_runner_" + std::to_string(::getpid()));
    fs::remove_all(root_);
    harness_test::write_synthetic_database((root_ / "db").string(), 300, 6, 20, 7);
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }

  static pb::Config config(double budget) {
    json j = {{"name", "runner-test"},
              {"k", 5},
              {"threads", {1, 2}},
              {"time_budget_s", budget},
              {"datasets", {{{"name", "synth"}, {"path", (root_ / "db").string()}}}},
              {"methods",
               {{{"spec", "harness_test_exact"}, {"query", {{{"eps", 0}}, {{"eps", 1}}}}},
                "harness_test_crash",
                "harness_test_sleep",
                "harness_test_exact(leaf=2)"}}};
    pb::Config c = pb::parse_config(j, "runner-test.json", {});
    // A sweep point that fails at run time. parse_config now refuses eps = -1 itself, so it is added
    // after parsing, to keep covering a point that fails inside the run.
    c.methods[0].query_sweep.push_back({{"eps", "-1"}});
    return c;
  }
  static pb::RunOptions options(const std::string& out) {
    pb::RunOptions o;
    o.out_dir = (root_ / out).string();
    o.quiet = true;
    return o;
  }
  static json run_file(const std::string& out, const std::string& stem) {
    return pb::read_json((root_ / out / "runs" / (stem + ".json")).string());
  }
  static inline fs::path root_;
};

}  // namespace

TEST_F(HarnessRunner, CrashAndTimeoutAreRecordedAndTheSweepGoesOn) {
  const pb::Config c = config(3.0);
  const pb::RunSummary s = pb::run_benchmarks(c, options("a"));
  EXPECT_EQ(s.planned, 4);
  // 4 runs: exact (one bad sweep point, eps = -1, makes the run "failed"), crash, sleep, exact(leaf=2).
  EXPECT_EQ(s.ok, 1);
  EXPECT_EQ(s.failed, 3);

  const json exact = run_file("a", "synth__harness_test_exact_leaf-8");
  EXPECT_EQ(exact["schema_version"], 1);
  EXPECT_EQ(exact["kind"], "search-run");
  EXPECT_TRUE(exact["complete"].get<bool>());
  ASSERT_EQ(exact["records"].size(), 3u);
  const json& r0 = exact["records"][0];
  EXPECT_EQ(r0["status"], "ok");
  EXPECT_EQ(r0["query_params"]["eps"], "0");
  EXPECT_DOUBLE_EQ(r0["recall_at_k"].get<double>(), 1.0);  // exact method vs exact ground truth
  EXPECT_DOUBLE_EQ(r0["recall_at_1"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(r0["exact_nn_rate"].get<double>(), 1.0);
  EXPECT_NEAR(r0["mean_dist_ratio"].get<double>(), 1.0, 1e-6);
  EXPECT_EQ(r0["n_base"], 300);
  EXPECT_EQ(r0["n_query"], 20);
  EXPECT_EQ(r0["dim"], 6);
  EXPECT_DOUBLE_EQ(r0["dist_evals_mean"].get<double>(), 300.0);
  EXPECT_GT(r0["qps"].get<double>(), 0);
  EXPECT_GT(r0["qps_all_threads"].get<double>(), 0);
  EXPECT_GT(r0["latency_us_p99"].get<double>(), 0);
  EXPECT_EQ(r0["single_vs_batch_mismatches"], 0);
  EXPECT_EQ(exact["records"][1]["status"], "ok");
  EXPECT_EQ(exact["records"][2]["status"], "failed");
  EXPECT_NE(exact["records"][2]["error"].get<std::string>().find("eps must be >= 0"), std::string::npos);
  EXPECT_EQ(exact["status"], "failed");
  EXPECT_EQ(exact["dataset"]["n_base"], 300);
  EXPECT_EQ(exact["dataset"]["features_sha256"].get<std::string>().size(), 64u);
  EXPECT_TRUE(exact["environment"].contains("cpu_model"));
  // Raw results, readable with the npy reader.
  const fs::path raw = root_ / "a" / r0["raw"].get<std::string>();
  const auto ids = posebench::data::read_npy<std::int64_t>((raw / "ids.npy").string());
  EXPECT_EQ(ids.rows, 20);
  EXPECT_EQ(ids.cols, 5);
  EXPECT_EQ(posebench::data::read_npy<float>((raw / "latency_us.npy").string()).rows, 20);

  const json crash = run_file("a", "synth__harness_test_crash_leaf-8");
  EXPECT_EQ(crash["status"], "failed");
  ASSERT_EQ(crash["records"].size(), 1u);
  const std::string crash_error = crash["records"][0]["error"].get<std::string>();
  // Plain builds report the signal; under AddressSanitizer its SEGV handler turns it into exit code 1.
  EXPECT_TRUE(crash_error.find("signal 11") != std::string::npos ||
              crash_error.find("exited with code") != std::string::npos)
      << crash_error;
  EXPECT_NE(crash_error.find("query heldout"), std::string::npos) << crash_error;  // the phase it died in

  const json sleep = run_file("a", "synth__harness_test_sleep_leaf-8");
  EXPECT_EQ(sleep["status"], "failed");
  const std::string sleep_error = sleep["records"][0]["error"].get<std::string>();
  EXPECT_NE(sleep_error.find("exceeded the time budget of 3 s"), std::string::npos) << sleep_error;
  EXPECT_LT(sleep["run"]["wall_s"].get<double>(), 10.0);

  // The run after the crash and the timeout still ran.
  const json after = run_file("a", "synth__harness_test_exact_leaf-2");
  EXPECT_EQ(after["status"], "ok");
  EXPECT_FALSE(fs::exists(root_ / "a" / "runs" / "synth__harness_test_crash_leaf-8.json.partial"));

  // Resume: everything is complete (ok or failed) -> nothing runs.
  pb::RunOptions o = options("a");
  o.resume = true;
  const auto mtime = fs::last_write_time(root_ / "a" / "runs" / "synth__harness_test_exact_leaf-2.json");
  const pb::RunSummary again = pb::run_benchmarks(c, o);
  EXPECT_EQ(again.skipped, 4);
  EXPECT_EQ(again.ok + again.failed, 0);
  EXPECT_EQ(fs::last_write_time(root_ / "a" / "runs" / "synth__harness_test_exact_leaf-2.json"), mtime);

  // --only with --retry-failed re-runs just the crashing run.
  o.retry_failed = true;
  o.only = "crash";
  const pb::RunSummary retry = pb::run_benchmarks(c, o);
  EXPECT_EQ(retry.selected, 1);
  EXPECT_EQ(retry.failed, 1);
  EXPECT_EQ(fs::last_write_time(root_ / "a" / "runs" / "synth__harness_test_exact_leaf-2.json"), mtime);
}

TEST_F(HarnessRunner, ResumeRerunsWhenTheWorkChanged) {
  json j = {{"name", "resume-test"}, {"k", 3}, {"threads", {1}},
            {"datasets", {{{"name", "synth"}, {"path", (root_ / "db").string()}}}},
            {"methods", {"harness_test_exact"}}};
  pb::RunOptions o = options("b");
  o.resume = true;
  EXPECT_EQ(pb::run_benchmarks(pb::parse_config(j, "r.json", {}), o).ok, 1);
  EXPECT_EQ(pb::run_benchmarks(pb::parse_config(j, "r.json", {}), o).skipped, 1);
  j["k"] = 4;  // different work: the old file does not count as done
  const auto s = pb::run_benchmarks(pb::parse_config(j, "r.json", {}), o);
  EXPECT_EQ(s.skipped, 0);
  EXPECT_EQ(s.ok, 1);
  EXPECT_EQ(run_file("b", "synth__harness_test_exact_leaf-8")["records"][0]["k"], 4);
}

TEST_F(HarnessRunner, OtherSchemaVersionIsRefusedBeforeWork) {
  fs::create_directories(root_ / "c" / "runs");
  pb::write_json_atomic((root_ / "c" / "runs" / "old.json").string(),
                        {{"schema_version", 0}, {"kind", "search-run"}, {"records", json::array()}});
  try {
    pb::run_benchmarks(config(3.0), options("c"));
    FAIL() << "expected an error";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("old.json' has schema_version 0"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(root_ / "c" / "raw"));  // no work started
}

TEST_F(HarnessRunner, MissingQuerySetIsAnErrorBeforeWork) {
  json j = {{"k", 3}, {"threads", {1}}, {"query_sets", {"perturbed"}},
            {"datasets", {{{"name", "synth"}, {"path", (root_ / "db").string()}}}},
            {"methods", {"harness_test_exact"}}};
  try {
    pb::run_benchmarks(pb::parse_config(j, "q.json", {}), options("d"));
    FAIL() << "expected an error";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("no query set 'perturbed'"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(root_ / "d" / "runs" / "synth__harness_test_exact_leaf-8.json"));
}

TEST_F(HarnessRunner, QueryFilesGetExactGroundTruth) {
  // A query set from a .npy file (as ragdoll poses would be): ground truth is computed with brute,
  // cached, and an exact method scores recall 1 on it.
  const fs::path file = root_ / "extra_queries.npy";
  posebench::data::Array2D<float> q(12, 6);
  for (std::int64_t i = 0; i < q.rows; ++i)
    for (std::int64_t j = 0; j < q.cols; ++j) q(i, j) = 0.1f * static_cast<float>((i * 7 + j * 3) % 11) - 0.5f;
  posebench::data::write_npy(file.string(), q);
  json j = {{"k", 4}, {"threads", {1}},
            {"datasets", {{{"name", "synth"}, {"path", (root_ / "db").string()}, {"query_sets", {"heldout"}},
                           {"query_files", {{"simulated", file.string()}}}}}},
            {"methods", {"harness_test_exact"}}};
  const pb::Config c = pb::parse_config(j, "f.json", {});
  EXPECT_EQ(c.datasets[0].query_sets, (std::vector<std::string>{"heldout", "simulated"}));
  const auto s = pb::run_benchmarks(c, options("e"));
  EXPECT_EQ(s.ok, 1);
  const json f = run_file("e", "synth__harness_test_exact_leaf-8");
  ASSERT_EQ(f["records"].size(), 2u);
  EXPECT_EQ(f["records"][1]["query_set"], "simulated");
  EXPECT_EQ(f["records"][1]["n_query"], 12);
  EXPECT_DOUBLE_EQ(f["records"][1]["recall_at_k"].get<double>(), 1.0);
  EXPECT_TRUE(fs::exists(root_ / "e" / "gt" / "synth"));

  // "{out}/" names the results folder, wherever it is.
  fs::create_directories(root_ / "g");
  fs::copy_file(file, root_ / "g" / "poses.npy");
  j["datasets"][0]["query_files"]["simulated"] = "{out}/poses.npy";
  EXPECT_EQ(pb::run_benchmarks(pb::parse_config(j, "f.json", {}), options("g")).ok, 1);
  EXPECT_EQ(run_file("g", "synth__harness_test_exact_leaf-8")["records"][1]["n_query"], 12);

  j["datasets"][0]["query_files"]["simulated"] = (root_ / "missing.npy").string();
  try {
    pb::run_benchmarks(pb::parse_config(j, "f.json", {}), options("f"));
    FAIL() << "expected an error";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("missing.npy' of set 'simulated' does not exist"), std::string::npos)
        << e.what();
  }
}

TEST_F(HarnessRunner, InterleavedBruteTimingIsRecordedPerPoint) {
  // interleave_brute: every sweep point also carries its speed-up over brute timed slice by slice on
  // the same queries. Brute timed beside itself is the control: its ratio is near 1 whatever the load.
  json j = {{"k", 4}, {"threads", {1}}, {"interleave_brute", true},
            {"datasets", {{{"name", "synth"}, {"path", (root_ / "db").string()}}}},
            {"methods", {"brute", "harness_test_exact"}}};
  const pb::Config c = pb::parse_config(j, "i.json", {});
  EXPECT_TRUE(c.interleave_brute);
  EXPECT_EQ(pb::run_benchmarks(c, options("i")).ok, 2);
  for (const char* stem : {"synth__brute", "synth__harness_test_exact_leaf-8"}) {
    const json f = run_file("i", stem);
    ASSERT_EQ(f["records"].size(), 1u) << stem;
    const json& r = f["records"][0];
    ASSERT_TRUE(r.contains("speedup_vs_brute_interleaved")) << stem;
    const double med = r["speedup_vs_brute_interleaved"].get<double>();
    const auto range = r["speedup_vs_brute_interleaved_range"];
    EXPECT_GT(med, 0) << stem;
    EXPECT_LE(range[0].get<double>(), med) << stem;
    EXPECT_GE(range[1].get<double>(), med) << stem;
    EXPECT_GE(r["speedup_vs_brute_interleaved_rounds"].get<int>(), 7) << stem;
    EXPECT_LE(r["speedup_vs_brute_interleaved_rounds"].get<int>(), 21) << stem;
    if (std::string(stem) == "synth__brute") {
      EXPECT_GT(med, 0.5);
      EXPECT_LT(med, 2.0);
    }
  }
  // Without the key, records have no such field (and the default benchmarks pay nothing for it).
  j.erase("interleave_brute");
  EXPECT_EQ(pb::run_benchmarks(pb::parse_config(j, "i.json", {}), options("i2")).ok, 2);
  EXPECT_FALSE(run_file("i2", "synth__brute")["records"][0].contains("speedup_vs_brute_interleaved"));
  j["interleave_brute"] = "yes";
  EXPECT_THROW(pb::parse_config(j, "i.json", {}), std::exception);
}
