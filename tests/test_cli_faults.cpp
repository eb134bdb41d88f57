// Fault injection against the real `posebench` binary (ctest label "faults"; docs/faults.md):
// `data build`, `run` and `transitions` are killed with SIGKILL at seeded points (the n-th durable
// write through POSEBENCH_CRASH_AT, and timed kills after seeded delays), and made to hit a full disk
// (POSEBENCH_FAIL_WRITE_AT). After each kill nothing already recorded is lost, nothing half-written
// is accepted, and a re-run (`--resume` for `run`) reproduces the uninterrupted run's records
// (timing fields aside). Plus the regressions of issue 10: truncated or trimmed run files, a deleted
// raw folder, stale OUT.tmp-PID folders, a changed features.npy, and two concurrent builders.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "tests/cli_testing.h"
#include "bench/harness/config.h"
#include "bench/harness/cost.h"
#include "bench/harness/results.h"
#include "bench/harness/runner.h"
#include "bench/harness/streams.h"
#include "search/registry.h"
#include "datasets_tools/data_dir.h"
#include "datasets_tools/database.h"
#include "datasets_tools/npy.h"
#include "datasets_tools/sha256.h"

namespace fs = std::filesystem;
namespace pb = posebench::bench;
namespace pd = posebench::data;
using nlohmann::json;
using posebench::testing::slurp;
using posebench::testing::spit;

namespace {

struct Result {
  int status = 0;
  std::string log;
  bool killed() const { return WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL; }
  bool ok() const { return WIFEXITED(status) && WEXITSTATUS(status) == 0; }
  int code() const { return WIFEXITED(status) ? WEXITSTATUS(status) : -1; }
};

// Runs posebench with `args` in its own process group; `env` is added to the environment.
// kill_after_s > 0: SIGKILL after that long (to the command only: its children must die with it).
Result run_posebench(const std::vector<std::string>& args, const std::map<std::string, std::string>& env,
                     const fs::path& log, double kill_after_s = 0) {
  const pid_t pid = fork();
  if (pid == 0) {
    setpgid(0, 0);
    posebench::testing::exec_posebench(args, env, log);
  }
  setpgid(pid, pid);
  Result r;
  const auto t0 = std::chrono::steady_clock::now();
  while (true) {
    const pid_t w = waitpid(pid, &r.status, WNOHANG);
    if (w == pid) break;
    const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if ((kill_after_s > 0 && el >= kill_after_s) || el > 300) {
      kill(pid, SIGKILL);
      waitpid(pid, &r.status, 0);
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  // Children of a killed command die with it (PR_SET_PDEATHSIG); make sure before the next command.
  kill(-pid, SIGKILL);
  r.log = slurp(log);
  return r;
}

// Every entry under `dir` whose name has ".tmp-" in it.
std::vector<std::string> temporaries(const fs::path& dir) {
  std::vector<std::string> out;
  if (!fs::exists(dir)) return out;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.path().filename().string().find(".tmp-") != std::string::npos) out.push_back(e.path().string());
  return out;
}

class Faults : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() /
            ("posebench_faults_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()) + "_" +
             std::to_string(::getpid()));
    fs::remove_all(root_);
    fs::create_directories(root_);
    data_ = pd::resolve_data_dir();
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(root_);
  }
  std::map<std::string, std::string> env(const fs::path& cache, long crash_at = 0, long fail_at = 0) const {
    std::map<std::string, std::string> e = {{"POSEBENCH_CACHE", cache.string()}, {"POSEBENCH_DATA", data_},
                                            {"OMP_NUM_THREADS", "1"}};
    e["POSEBENCH_CRASH_AT"] = crash_at ? std::to_string(crash_at) : "";
    e["POSEBENCH_FAIL_WRITE_AT"] = fail_at ? std::to_string(fail_at) : "";
    return e;
  }
  Result posebench(const std::vector<std::string>& args, const std::map<std::string, std::string>& e,
                   double kill_after_s = 0) {
    return run_posebench(args, e, root_ / ("log-" + std::to_string(++logs_) + ".txt"), kill_after_s);
  }
  fs::path root_;
  std::string data_;
  int logs_ = 0;
};

// ---------------------------------------------------------------- data build

// The content of a database folder that must not depend on timing: every file's bytes, the manifest
// without its build time.
std::map<std::string, std::string> database_content(const fs::path& dir) {
  std::map<std::string, std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (!e.is_regular_file()) continue;
    const std::string rel = fs::relative(e.path(), dir).string();
    if (rel == "manifest.json") {
      json m = json::parse(slurp(e.path()));
      m.erase("build_seconds");
      out[rel] = m.dump();
    } else {
      out[rel] = pd::sha256_file(e.path().string());
    }
  }
  return out;
}

fs::path only_entry(const fs::path& db_dir) {
  fs::path found;
  for (const auto& e : fs::directory_iterator(db_dir))
    if (e.is_directory() && e.path().filename().string().find('.') == std::string::npos) found = e.path();
  return found;
}

TEST_F(Faults, DataBuildKilledAtEveryWriteAndAtSeededTimes) {
  const fs::path ref_cache = root_ / "ref";
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(posebench({"data", "build", "tiny"}, env(ref_cache)).ok());
  const double build_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const fs::path ref = only_entry(ref_cache / "db");
  ASSERT_FALSE(ref.empty());
  const auto want = database_content(ref);
  const fs::path cache = root_ / "cache";
  const fs::path entry = cache / "db" / ref.filename();

  // One cache for every kill: stale temporaries pile up unless the next build cleans them.
  int kills = 0, crash_points = 0;
  auto after_kill = [&](const std::string& what) {
    SCOPED_TRACE(what);
    if (fs::exists(entry)) {
      EXPECT_EQ(database_content(entry), want) << "a half-written database is in place";
      EXPECT_NO_THROW(pd::load_database(entry.string()));
    }
    const Result again = posebench({"data", "build", "tiny"}, env(cache));
    ASSERT_TRUE(again.ok()) << again.log;
    EXPECT_EQ(database_content(entry), want);
    EXPECT_EQ(temporaries(cache / "db"), std::vector<std::string>{}) << "stale OUT.tmp-PID left behind";
    fs::remove_all(entry);  // the next kill starts from a missing entry again
  };
  for (long n = 1;; ++n) {
    const Result r = posebench({"data", "build", "tiny"}, env(cache, n));
    if (r.ok()) break;  // n is past the last durable write
    ASSERT_TRUE(r.killed()) << "crash point " << n << ": " << r.log;
    ++kills;
    ++crash_points;
    after_kill("crash at write " + std::to_string(n));
    if (HasFatalFailure()) return;
  }
  EXPECT_GE(crash_points, 14);  // 13 files and the folder's commit
  fs::remove_all(entry);
  std::mt19937 rng(20240610);
  // A timed kill can land after a fast build has already finished (then it checks nothing new), so
  // draw delays until six of them have really killed a build, within the reference build's time.
  std::uniform_real_distribution<double> delay(0.02, std::max(0.05, 0.9 * build_s));
  int timed = 0;
  for (int attempt = 0; attempt < 40 && timed < 6; ++attempt) {
    const double d = delay(rng);
    const Result r = posebench({"data", "build", "tiny"}, env(cache), d);
    if (r.killed()) ++timed;
    after_kill("timed kill after " + std::to_string(d) + " s");
    if (HasFatalFailure()) return;
  }
  kills += timed;
  EXPECT_GE(kills, 20);
}

TEST_F(Faults, DataBuildOnAFullDiskFailsCleanlyNamingThePath) {
  const fs::path cache = root_ / "cache";
  for (long n = 1; n <= 14; ++n) {
    SCOPED_TRACE("write " + std::to_string(n) + " fails");
    const Result r = posebench({"data", "build", "tiny"}, env(cache, 0, n));
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.code(), 1) << r.log;
    EXPECT_NE(r.log.find("No space left on device"), std::string::npos) << r.log;
    EXPECT_NE(r.log.find(cache.string()), std::string::npos) << "the error names the path: " << r.log;
    EXPECT_EQ(temporaries(cache / "db"), std::vector<std::string>{});
    if (fs::exists(cache / "db")) {
      for (const auto& e : fs::directory_iterator(cache / "db")) {
        EXPECT_FALSE(e.is_directory()) << "a failed build left " << e.path();
      }
    }
  }
  EXPECT_TRUE(posebench({"data", "build", "tiny"}, env(cache)).ok());
}

TEST_F(Faults, StaleTemporaryFoldersOfDeadBuildsAreRemoved) {
  const fs::path cache = root_ / "cache";
  ASSERT_TRUE(posebench({"data", "build", "tiny"}, env(cache)).ok());
  const fs::path entry = only_entry(cache / "db");
  // A pid that is surely dead: a child that has exited and been reaped.
  const pid_t dead = fork();
  if (dead == 0) _exit(0);
  waitpid(dead, nullptr, 0);
  const fs::path stale = entry.string() + ".tmp-" + std::to_string(dead);
  const fs::path alive = entry.string() + ".tmp-" + std::to_string(::getpid());  // a live writer: keep
  fs::create_directories(stale / "queries");
  fs::create_directories(alive);
  std::ofstream(stale / "features.npy") << "half";
  ASSERT_TRUE(posebench({"data", "build", "tiny", "--force"}, env(cache)).ok());
  EXPECT_FALSE(fs::exists(stale));
  EXPECT_TRUE(fs::exists(alive));
}

TEST_F(Faults, ConcurrentBuildersOfOneEntryBothSucceed) {
  for (const bool cache_mode : {true, false}) {
    SCOPED_TRACE(cache_mode ? "cache entry" : "--out folder");
    const fs::path cache = root_ / (cache_mode ? "cache" : "cache-out");
    const fs::path out = root_ / "out-db";
    std::vector<std::string> args = {"data", "build", "tiny"};
    if (!cache_mode) args = {"data", "build", "tiny", "--out", out.string()};
    Result a, b;
    std::thread ta([&] { a = run_posebench(args, env(cache), root_ / "a.txt"); });
    std::thread tb([&] { b = run_posebench(args, env(cache), root_ / "b.txt"); });
    ta.join();
    tb.join();
    EXPECT_TRUE(a.ok()) << a.log;
    EXPECT_TRUE(b.ok()) << b.log;
    const fs::path entry = cache_mode ? only_entry(cache / "db") : out;
    EXPECT_NO_THROW(pd::load_database(entry.string()));
    EXPECT_EQ(temporaries(entry.parent_path()), std::vector<std::string>{});
    if (cache_mode) {
      EXPECT_TRUE(a.log.find("built meanwhile") != std::string::npos || b.log.find("built meanwhile") != std::string::npos)
          << a.log << "\n----\n" << b.log;
    }
  }
}

TEST_F(Faults, ChangedFeaturesAreRefusedNamingTheDatabase) {
  const fs::path out = root_ / "db";
  ASSERT_TRUE(posebench({"data", "build", "tiny", "--out", out.string()}, env(root_ / "cache")).ok());
  ASSERT_NO_THROW(pd::load_database(out.string()));
  {
    std::fstream f(out / "features.npy", std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(200);
    f.put('\x7f');
  }
  try {
    pd::load_database(out.string());
    FAIL() << "a changed features.npy was accepted";
  } catch (const pd::DataError& e) {
    EXPECT_NE(std::string(e.what()).find("database " + out.string()), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("features_sha256"), std::string::npos) << e.what();
  }
}

// ---------------------------------------------------------------- search

TEST_F(Faults, SearchOnAFullDiskLeavesNoTruncatedIds) {
  const fs::path db = root_ / "db";
  ASSERT_TRUE(posebench({"data", "build", "tiny", "--out", db.string()}, env(root_ / "cache")).ok());
  const fs::path out = root_ / "search";
  const std::vector<std::string> args = {"search", "--index", "kdtree", "--base", (db / "features.npy").string(),
                                         "--queries", (db / "queries/heldout/queries.npy").string(), "--k", "5",
                                         "--out", out.string()};
  ASSERT_TRUE(posebench(args, env(root_ / "cache")).ok());
  const std::string ids = slurp(out / "ids.npy");
  for (long n = 1; n <= 3; ++n) {
    SCOPED_TRACE("write " + std::to_string(n) + " fails");
    const Result r = posebench(args, env(root_ / "cache", 0, n));
    EXPECT_EQ(r.code(), 1) << r.log;
    EXPECT_NE(r.log.find("No space left on device"), std::string::npos) << r.log;
    EXPECT_NE(r.log.find(out.string()), std::string::npos) << r.log;
    EXPECT_FALSE(fs::exists(out / "ids.npy")) << "outputs of a failed search are removed";
    EXPECT_FALSE(fs::exists(out / "timing.json"));
    EXPECT_EQ(temporaries(out), std::vector<std::string>{});
  }
  for (long n = 1; n <= 3; ++n) {
    const Result r = posebench(args, env(root_ / "cache", n));
    EXPECT_TRUE(r.killed());
    EXPECT_FALSE(fs::exists(out / "timing.json"));
    if (fs::exists(out / "ids.npy")) {
      EXPECT_EQ(slurp(out / "ids.npy"), ids);
    }
  }
  ASSERT_TRUE(posebench(args, env(root_ / "cache")).ok());
  EXPECT_EQ(slurp(out / "ids.npy"), ids);
}

TEST_F(Faults, SearchStreamOptionsAreCheckedAndStreamsEqualColdSearch) {
  const fs::path db = root_ / "db";
  ASSERT_TRUE(posebench({"data", "build", "tiny", "--out", db.string()}, env(root_ / "cache")).ok());
  const std::vector<std::string> base = {"search", "--index", "kdtree", "--base", (db / "features.npy").string(),
                                         "--queries", (db / "queries/heldout/queries.npy").string(), "--k", "5"};
  auto with = [&](std::vector<std::string> extra, const fs::path& out) {
    std::vector<std::string> a = base;
    a.insert(a.end(), extra.begin(), extra.end());
    a.insert(a.end(), {"--out", out.string()});
    return a;
  };
  ASSERT_TRUE(posebench(with({}, root_ / "cold"), env(root_ / "cache")).ok());
  ASSERT_TRUE(posebench(with({"--stream"}, root_ / "warm"), env(root_ / "cache")).ok());
  EXPECT_EQ(slurp(root_ / "warm" / "ids.npy"), slurp(root_ / "cold" / "ids.npy")) << "streams are exact";
  EXPECT_EQ(slurp(root_ / "warm" / "dists.npy"), slurp(root_ / "cold" / "dists.npy"));
  // timing.json's stream block reports the stream's work per query beside its latency, under the names
  // of posebench run's stream records (bench::stream_fields and the cost pass's bench::stream_cost_json):
  // exactly those fields, no others.
  const json stream = pb::read_json((root_ / "warm" / "timing.json").string()).at("stream");
  EXPECT_EQ(stream.at("n_streams"), 1);
  EXPECT_EQ(stream.at("mismatched_cells"), 0);
  EXPECT_EQ(stream.at("identical_to_cold"), true);
  EXPECT_LE(stream.at("latency_us_p50").get<double>(), stream.at("latency_us_p99").get<double>());
  for (const char* f : {"dist_evals_mean", "nodes_visited_mean", "candidates_mean"})
    EXPECT_TRUE(stream.at(f).is_number() && stream.at(f).get<double>() >= 0.0) << f << ": " << stream.dump();
  pb::StreamPass one{{0}, {0.f}, {1.0}, {}};
  const std::vector<float> row = {0.f};
  json harness = pb::stream_fields(one, one, 0, {row.data(), 1, 1}, {0}, 1);
  auto tiny = posebench::search::make_index("brute");
  tiny->build({row.data(), 1, 1});
  harness.update(pb::stream_cost_json(*tiny, {row.data(), 1, 1}, {0}, 1, nullptr, {}, {row.data(), 1, 1}));
  std::set<std::string> want, got;
  for (const auto& [key, v] : harness.items()) want.insert(key);
  for (const auto& [key, v] : stream.items()) got.insert(key);
  EXPECT_EQ(got, want) << stream.dump();

  const fs::path starts = root_ / "starts.npy";
  posebench::data::write_npy_1d<std::int64_t>(starts.string(), {0, 3});
  Result r = posebench(with({"--stream-starts", starts.string()}, root_ / "x"), env(root_ / "cache"));
  EXPECT_EQ(r.code(), 2) << r.log;  // a usage error (docs/cli.md)
  EXPECT_NE(r.log.find("--stream-starts needs --stream"), std::string::npos) << r.log;
  posebench::data::write_npy_1d<std::int64_t>(starts.string(), {3, 7});  // must start at row 0
  r = posebench(with({"--stream", "--stream-starts", starts.string()}, root_ / "y"), env(root_ / "cache"));
  EXPECT_EQ(r.code(), 1) << r.log;
  EXPECT_NE(r.log.find("--stream-starts: "), std::string::npos) << r.log;
  EXPECT_NE(r.log.find(starts.string()), std::string::npos) << "the file is named: " << r.log;
}

// A real full disk where the test may mount one (root, as in CI): a tiny tmpfs with a filler file;
// elsewhere the same check through the hook, so the test never skips.
TEST_F(Faults, SearchOnARealFullDisk) {
  const fs::path db = root_ / "db";
  ASSERT_TRUE(posebench({"data", "build", "tiny", "--out", db.string()}, env(root_ / "cache")).ok());
  const fs::path mnt = root_ / "small-disk";
  fs::create_directories(mnt);
  const bool mounted = std::system(("mount -t tmpfs -o size=128k tmpfs '" + mnt.string() + "' 2>/dev/null").c_str()) == 0;
  long fail_at = 0;
  if (mounted) {
    std::ofstream filler(mnt / "filler", std::ios::binary);
    const std::string block(1024, 'x');
    while (filler.write(block.data(), block.size()) && filler.flush()) {
    }
  } else {
    fail_at = 1;
    std::cerr << "(no tmpfs here: the full disk comes from POSEBENCH_FAIL_WRITE_AT)\n";
  }
  if (mounted) fs::resize_file(mnt / "filler", fs::file_size(mnt / "filler") - 1024);  // room for a little only
  const fs::path out = mnt / "search";
  const Result r = posebench({"search", "--index", "brute", "--base", (db / "features.npy").string(), "--queries",
                              (db / "queries/perturbed/queries.npy").string(), "--k", "50", "--out", out.string()},
                             env(root_ / "cache", 0, fail_at));
  EXPECT_EQ(r.code(), 1) << r.log;
  EXPECT_NE(r.log.find("No space left on device"), std::string::npos) << r.log;
  EXPECT_NE(r.log.find((out / "ids.npy").string()), std::string::npos) << r.log;
  EXPECT_FALSE(fs::exists(out / "ids.npy"));
  EXPECT_EQ(temporaries(out), std::vector<std::string>{});
  if (mounted) {
    EXPECT_EQ(std::system(("umount '" + mnt.string() + "'").c_str()), 0);
  }
}

// ---------------------------------------------------------------- run

// Records of a results folder keyed by (file, query set, query label), timing fields dropped, plus the
// ids and distances of every raw folder.
std::map<std::string, std::string> run_records(const fs::path& results) {
  std::map<std::string, std::string> out;
  if (!fs::exists(results / "runs")) return out;
  for (const auto& rec : pb::load_records(results.string())) {
    json r = rec;
    for (const char* k : {"latency_us_mean", "latency_us_p50", "latency_us_p99", "latency_us_max", "latency_cpu_us_mean",
                          "single_pass_cpu_share", "qps", "qps_cpu", "qps_all_threads", "qps_by_threads", "build_s",
                          "build_rss_growth_bytes", "build_peak_rss_growth_bytes", "combine_us_mean", "raw_sha256",
                          // the cost pass: cycles are timing, and distinct lines depend on where each
                          // process's allocator put the arrays (a box may straddle one line more)
                          "cost_cycles_mean", "cost_instructions_mean", "cost_cache_misses_mean",
                          "cost_index_bytes_mean", "cost_base_bytes_mean", "oracle_index_bytes_mean",
                          "oracle_base_bytes_mean"})
      r.erase(k);
    const std::string key = rec["_file"].get<std::string>() + " " + rec.value("query_set", "") + " " +
                            rec.value("query_label", "");
    if (rec.contains("raw") && rec["raw"].is_string()) {
      const fs::path raw = results / rec["raw"].get<std::string>();
      r["ids_sha256"] = pd::sha256_file((raw / "ids.npy").string());
      r["dists_sha256"] = pd::sha256_file((raw / "dists.npy").string());
    }
    out[key] = r.dump();
  }
  return out;
}

json tiny_config() {
  return {{"name", "faults"},
          {"k", 5},
          {"threads", {1}},
          {"time_budget_s", 60},
          {"query_sets", {"heldout", "perturbed"}},
          {"max_queries", 12},
          {"datasets", {{{"name", "tiny"}}}},
          {"methods", {"brute", "kdtree", {{"spec", "bbd"}, {"query", {{{"eps", 0}}, {{"eps", 0.2}}}}}}}};
}

class RunFaults : public Faults {
 protected:
  void SetUp() override {
    Faults::SetUp();
    cache_ = root_ / "cache";
    config_ = root_ / "faults.json";
    std::ofstream(config_) << tiny_config().dump(1);
    ASSERT_TRUE(posebench({"data", "build", "tiny"}, env(cache_)).ok());  // runs alone are killed below
    const fs::path ref = root_ / "ref";
    const auto t0 = std::chrono::steady_clock::now();
    ASSERT_TRUE(posebench({"run", "--config", config_.string(), "--out", ref.string()}, env(cache_)).ok());
    run_s_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    want_ = run_records(ref);
    ASSERT_EQ(want_.size(), 8u);  // brute 2 + kdtree 2 + bbd 4
    for (const auto& r : pb::plan_runs(pb::load_config(config_.string()))) signatures_[r.stem + ".json"] = r.signature;
  }
  std::vector<std::string> run_args(const fs::path& out, bool resume) const {
    std::vector<std::string> a = {"run", "--config", config_.string(), "--out", out.string()};
    if (resume) a.push_back("--resume");
    return a;
  }
  // Complete run files (as resume judges them) and their bytes.
  std::map<std::string, std::string> complete_runs(const fs::path& out) const {
    std::map<std::string, std::string> done;
    for (const auto& [file, sig] : signatures_) {
      const fs::path p = out / "runs" / file;
      if (pb::run_file_complete(p.string(), sig, true)) done[file] = slurp(p);
    }
    return done;
  }
  // After a kill: every file in place is whole, and --resume keeps what was done and redoes the rest.
  void check_resume(const fs::path& out) {
    if (fs::exists(out / "runs")) {
      for (const auto& e : fs::directory_iterator(out / "runs")) {
        if (e.path().extension() == ".json") {
          EXPECT_NO_THROW(pb::read_json(e.path().string())) << e.path();
        }
      }
    }
    const auto kept = complete_runs(out);
    const Result r = posebench(run_args(out, true), env(cache_));
    ASSERT_TRUE(r.ok()) << r.log;
    EXPECT_EQ(run_records(out), want_) << r.log;
    for (const auto& [file, bytes] : kept) EXPECT_EQ(slurp(out / "runs" / file), bytes) << file << " was redone";
    EXPECT_EQ(temporaries(out), std::vector<std::string>{});
    for (const auto& e : fs::directory_iterator(out / "runs")) {
      EXPECT_NE(e.path().extension(), ".partial");
    }
  }
  fs::path cache_, config_;
  double run_s_ = 1;
  std::map<std::string, std::string> want_;
  std::map<std::string, std::string> signatures_;
};

TEST_F(RunFaults, KilledAtSeededWritesAndTimesThenResumed) {
  // A whole run makes 42 durable writes: the marker, then per run two progress files, per sweep point
  // one progress file and three raw files, and the run file.
  std::mt19937 rng(1010);
  std::set<long> points = {1, 2, 3};  // the marker, the first partial, the first raw file
  while (points.size() < 17) points.insert(std::uniform_int_distribution<long>(4, 42)(rng));
  int kills = 0;
  for (long n : points) {
    SCOPED_TRACE("crash at write " + std::to_string(n));
    const fs::path out = root_ / ("crash-" + std::to_string(n));
    const Result r = posebench(run_args(out, false), env(cache_, n));
    if (!r.killed()) {
      EXPECT_TRUE(r.ok()) << r.log;
      continue;
    }
    ++kills;
    check_resume(out);
    if (HasFatalFailure()) return;
  }
  std::uniform_real_distribution<double> delay(0.05, std::max(0.1, 0.9 * run_s_));  // most land mid-run
  // Draw delays until six timed kills have landed (a kill after the run finished checks nothing new).
  for (int i = 0, timed = 0; i < 40 && timed < 6; ++i) {
    const double d = delay(rng);
    SCOPED_TRACE("timed kill after " + std::to_string(d) + " s");
    const fs::path out = root_ / ("timed-" + std::to_string(i));
    if (posebench(run_args(out, false), env(cache_), d).killed()) { ++kills; ++timed; }
    check_resume(out);
    if (HasFatalFailure()) return;
  }
  EXPECT_GE(kills, 20);
}

TEST_F(RunFaults, DamagedRunFilesAndRawFoldersAreRedoneOnResume) {
  const fs::path out = root_ / "out";
  ASSERT_TRUE(posebench(run_args(out, false), env(cache_)).ok());
  const fs::path brute = out / "runs" / "tiny__brute.json";
  const fs::path bbd = out / "runs" / "tiny__bbd_leaf-32_pcs-16.json";
  ASSERT_TRUE(fs::exists(brute));
  ASSERT_TRUE(fs::exists(bbd)) << "stems changed; adjust the test";
  // 1. A truncated run file: reported, that run redone, the others kept.
  const std::string full = slurp(brute);
  std::ofstream(brute, std::ios::trunc) << full.substr(0, full.size() / 2);
  // 2. A run file with a record removed.
  json j = pb::read_json(bbd.string());
  j["records"].erase(j["records"].begin());
  j["n_records"] = j["records"].size();
  std::ofstream(bbd, std::ios::trunc) << j.dump(1);
  // 3. A raw folder deleted.
  fs::remove_all(out / "raw" / "tiny__kdtree_bounds-box_codes-f32_leaf-64_pcs-16_residual-norm_rotate-pca_split-median");
  const Result r = posebench(run_args(out, true), env(cache_));
  ASSERT_TRUE(r.ok()) << r.log;
  EXPECT_NE(r.log.find(brute.string()), std::string::npos) << "the bad file is named: " << r.log;
  EXPECT_NE(r.log.find("redoing tiny__bbd"), std::string::npos) << r.log;
  EXPECT_NE(r.log.find("redoing tiny__kdtree"), std::string::npos) << r.log;
  EXPECT_NE(r.log.find("0 already done"), std::string::npos) << r.log;
  EXPECT_EQ(run_records(out), want_);
  // Without n_records matching, a trimmed file is caught too.
  j = pb::read_json(bbd.string());
  j["records"].erase(j["records"].begin());
  std::ofstream(bbd, std::ios::trunc) << j.dump(1);
  EXPECT_FALSE(pb::run_file_complete(bbd.string(), signatures_.at(bbd.filename().string()), true));
}

TEST_F(RunFaults, FullDiskFailsCleanly) {
  // The marker is the first write: the command stops with the path and errno, leaving no 0-byte temp.
  const fs::path out = root_ / "out";
  const Result r = posebench(run_args(out, false), env(cache_, 0, 1));
  EXPECT_NE(r.code(), 0);
  EXPECT_NE(r.log.find("posebench-results.json"), std::string::npos) << r.log;
  EXPECT_NE(r.log.find("No space left on device"), std::string::npos) << r.log;
  EXPECT_EQ(temporaries(out), std::vector<std::string>{});
  // Later writes fail inside runs: recorded as failed, then redone by --resume --retry-failed.
  for (long n : {4L, 9L, 20L}) {
    SCOPED_TRACE("write " + std::to_string(n) + " fails");
    const fs::path o = root_ / ("out-" + std::to_string(n));
    const Result f = posebench(run_args(o, false), env(cache_, 0, n));
    EXPECT_TRUE(f.ok()) << f.log;
    EXPECT_NE(f.log.find("No space left on device"), std::string::npos) << f.log;
    EXPECT_EQ(temporaries(o), std::vector<std::string>{});
    std::vector<std::string> args = run_args(o, true);
    args.push_back("--retry-failed");
    ASSERT_TRUE(posebench(args, env(cache_)).ok());
    EXPECT_EQ(run_records(o), want_);
  }
}

// ---------------------------------------------------------------- transitions

// summary.json scenarios without timing, simulated queries, and trace files.
std::map<std::string, std::string> transition_records(const fs::path& out) {
  std::map<std::string, std::string> got;
  const json s = pb::read_json((out / "summary.json").string());
  for (auto rec : s.at("scenarios")) {
    for (const char* k : {"latency_us", "search_s"}) rec.erase(k);
    got["scenario " + rec.value("method", "") + " " + rec.value("scenario_id", "")] = rec.dump();
  }
  got["simulated_queries.npy"] = pd::sha256_file((out / "simulated_queries.npy").string());
  got["streams/queries.npy"] = pd::sha256_file((out / "streams" / "queries.npy").string());
  got["streams/starts.npy"] = pd::sha256_file((out / "streams" / "starts.npy").string());
  for (const auto& e : fs::directory_iterator(out / "traces")) got["trace " + e.path().filename().string()] = "present";
  return got;
}

TEST_F(Faults, TransitionsKilledAtEveryWriteAndAtSeededTimes) {
  const std::vector<std::string> base = {"transitions", "--dataset", "tiny", "--methods", "brute,kdtree",
                                         "--scenarios", "2", "--traces", "2", "--seed", "3"};
  auto args = [&](const fs::path& out) {
    auto a = base;
    a.push_back("--out");
    a.push_back(out.string());
    return a;
  };
  const fs::path ref = root_ / "ref";
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(posebench(args(ref), env(root_ / "ref-cache")).ok());
  const double run_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const auto want = transition_records(ref);
  int kills = 0, reused = 0;
  auto after_kill = [&](const fs::path& out, const fs::path& cache) {
    // Whatever is in place is whole: a summary only with its simulated queries, every trace parses.
    if (fs::exists(out / "summary.json")) {
      const json s = pb::read_json((out / "summary.json").string());
      EXPECT_EQ(s["simulated_queries"]["sha256"], pd::sha256_file((out / "simulated_queries.npy").string()));
    }
    if (fs::exists(out / "traces")) {
      for (const auto& e : fs::directory_iterator(out / "traces")) {
        if (e.path().extension() == ".json") {
          EXPECT_NO_THROW(pb::read_json(e.path().string()));
        }
      }
    }
    // --resume keeps every scenario record the killed run finished and must give the same result.
    auto resume = args(out);
    resume.push_back("--resume");
    const Result again = posebench(resume, env(cache));
    ASSERT_TRUE(again.ok()) << again.log;
    reused += pb::read_json((out / "summary.json").string())["timing"].value("resumed_scenarios", 0) > 0;
    EXPECT_EQ(transition_records(out), want);
    EXPECT_EQ(temporaries(out), std::vector<std::string>{});
    EXPECT_EQ(temporaries(cache / "db"), std::vector<std::string>{});
  };
  // With the database cached: the command's own writes (the charged latencies first; per scenario 2
  // traces, its stream part and its record; then the stream queries and starts, the simulated queries,
  // the summary).
  const fs::path cache = root_ / "cache";
  ASSERT_TRUE(posebench({"data", "build", "tiny", "--holdout", "0"}, env(cache)).ok());
  int own = 0;
  for (long n = 1;; ++n) {
    SCOPED_TRACE("crash at write " + std::to_string(n));
    const fs::path out = root_ / ("crash-" + std::to_string(n));
    const Result r = posebench(args(out), env(cache, n));
    if (r.ok()) break;
    ASSERT_TRUE(r.killed()) << r.log;
    ++kills;
    ++own;
    after_kill(out, cache);
    if (HasFatalFailure()) return;
  }
  EXPECT_EQ(own, 13);
  // From an empty cache: the database the command builds first (13 files and the commit).
  for (long n = 1; n <= 14; ++n) {
    SCOPED_TRACE("empty cache, crash at write " + std::to_string(n));
    const fs::path fresh = root_ / ("cache-" + std::to_string(n));
    const fs::path out = root_ / ("fresh-" + std::to_string(n));
    const Result r = posebench(args(out), env(fresh, n));
    ASSERT_TRUE(r.killed()) << r.log;
    ++kills;
    after_kill(out, fresh);
    fs::remove_all(fresh);
    if (HasFatalFailure()) return;
  }
  std::mt19937 rng(77);
  std::uniform_real_distribution<double> delay(0.05, std::max(0.2, run_s));
  for (int i = 0, timed = 0; i < 30 && timed < 4; ++i) {
    const double d = delay(rng);
    SCOPED_TRACE("timed kill after " + std::to_string(d) + " s");
    const fs::path out = root_ / ("timed-" + std::to_string(i));
    if (posebench(args(out), env(cache), d).killed()) { ++kills; ++timed; }
    after_kill(out, cache);
    if (HasFatalFailure()) return;
  }
  EXPECT_GE(kills, 20);
  EXPECT_GE(reused, 3);  // kills after a scenario's record: the resumed run used it
}

}  // namespace
