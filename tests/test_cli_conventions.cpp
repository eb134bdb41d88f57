// The command-line conventions scripts rely on (issue 35, docs/cli.md), run on the real binary: the exit
// codes (0 ok, 1 runtime error, 2 usage error, 3 a gate regression), "unknown subcommand 'X'", the --json
// listings, and recall@k from `posebench search` against a query set's ground truth or --ground-truth.
// Each test works in its own temporary folder with its own cache; data comes from the tiny copies in the
// data directory.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

#include "tests/cli_testing.h"
#include "bench/harness/metrics.h"
#include "datasets_tools/data_dir.h"
#include "datasets_tools/npy.h"
#include "search/recall.h"

namespace fs = std::filesystem;
namespace pd = posebench::data;
using nlohmann::json;
using posebench::testing::slurp;
using posebench::testing::spit;

namespace {

struct Result {
  int status = 0;
  std::string out, stdout_text, err;
  int code() const { return WIFEXITED(status) ? WEXITSTATUS(status) : -1; }
};

class Conventions : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() /
            ("posebench_conv_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()) + "_" +
             std::to_string(::getpid()));
    fs::remove_all(root_);
    fs::create_directories(root_ / "cache");
    data_ = pd::resolve_data_dir();
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(root_);
  }
  // stdout and stderr apart: the --json forms must print nothing but JSON on stdout. `out` holds stdout
  // then stderr, for the tests that look for a message wherever it went.
  Result posebench(const std::vector<std::string>& args) {
    const int n = ++runs_;
    const fs::path out = root_ / ("out-" + std::to_string(n)), err = root_ / ("err-" + std::to_string(n));
    const pid_t pid = fork();
    if (pid == 0) {
      setenv("POSEBENCH_CACHE", (root_ / "cache").c_str(), 1);
      setenv("POSEBENCH_DATA", data_.c_str(), 1);
      setenv("OMP_NUM_THREADS", "1", 1);
      posebench::testing::exec_posebench(args, {}, out, err);
    }
    Result r;
    waitpid(pid, &r.status, 0);
    r.stdout_text = slurp(out);
    r.err = slurp(err);
    r.out = r.stdout_text + r.err;
    return r;
  }
  fs::path tiny_db() {
    const fs::path db = root_ / "tiny";
    if (!fs::exists(db / "manifest.json")) {
      const Result r = posebench({"-q", "data", "build", "tiny", "--out", db.string()});
      EXPECT_EQ(r.code(), 0) << r.out;
    }
    return db;
  }
  fs::path root_;
  std::string data_;
  int runs_ = 0;
};

bool has(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

// ---------------------------------------------------------------- exit codes

TEST_F(Conventions, ExitCodesTellUsageErrorsFromRuntimeErrors) {
  EXPECT_EQ(posebench({"--help"}).code(), 0);
  EXPECT_EQ(posebench({"--version"}).code(), 0);
  EXPECT_EQ(posebench({"search", "--help"}).code(), 0);

  // Usage errors: 2, whatever CLI11's own code for them (104, 109, 106, 105, ...).
  const fs::path db = tiny_db();
  const std::string base = (db / "features.npy").string(), queries = (db / "queries/heldout/queries.npy").string();
  const std::vector<std::string> search = {"search", "--index", "brute", "--base", base, "--queries", queries};
  auto with = [&](std::vector<std::string> extra) {
    std::vector<std::string> a = search;
    a.insert(a.end(), extra.begin(), extra.end());
    return a;
  };
  const std::string out = (root_ / "s").string();
  Result r = posebench(with({"--k", "abc", "--out", out}));
  EXPECT_EQ(r.code(), 2) << r.out;
  EXPECT_TRUE(has(r.out, "--k")) << r.out;
  r = posebench(with({"--bogus", "--out", out}));
  EXPECT_EQ(r.code(), 2) << r.out;
  EXPECT_TRUE(has(r.out, "--bogus")) << r.out;
  r = posebench(with({"--k", "0", "--out", out}));
  EXPECT_EQ(r.code(), 2) << r.out;
  EXPECT_TRUE(has(r.out, "--k must be at least 1")) << r.out;
  r = posebench(with({}));  // no --out
  EXPECT_EQ(r.code(), 2) << r.out;
  EXPECT_TRUE(has(r.out, "--out")) << r.out;
  r = posebench(with({"--stream-starts", base, "--out", out}));
  EXPECT_EQ(r.code(), 2) << r.out;
  r = posebench({"data", "build", "tiny", "--rate", "-30", "--out", (root_ / "neg").string()});  // a CLI11 check
  EXPECT_EQ(r.code(), 2) << r.out;
  r = posebench({"results", "export", (root_ / "nowhere").string(), "--format", "xml"});
  EXPECT_EQ(r.code(), 2) << r.out;
  r = posebench({"transitions", "--push-scale", "-1", "--out", (root_ / "t").string()});
  EXPECT_EQ(r.code(), 2) << r.out;
  EXPECT_TRUE(has(r.out, "--push-scale must be a finite number >= 0")) << r.out;
  for (const std::vector<std::string>& bad : {std::vector<std::string>{"--set", "blend_tim=0.3"},
                                             {"--set", "blend_time=0"}, {"--latency-us", "kdtree=-1"},
                                             {"--handoff", "sometimes"}, {"--characters", "0"},
                                             {"--frame-budget-us", "0"}, {"--rerank-velocity", "-0.1"},
                                             {"--rerank-velocity", "nan"}}) {
    std::vector<std::string> args = {"transitions", "--out", (root_ / "t").string()};
    args.insert(args.end(), bad.begin(), bad.end());
    r = posebench(args);
    EXPECT_EQ(r.code(), 2) << bad[0] << " " << bad[1] << ": " << r.out;
  }
  r = posebench({"run", "--shard", "5/2", "--out", (root_ / "r").string()});
  EXPECT_EQ(r.code(), 2) << r.out;
  r = posebench({});
  EXPECT_EQ(r.code(), 2) << r.out;
  r = posebench({"data"});
  EXPECT_EQ(r.code(), 2) << r.out;
  EXPECT_FALSE(fs::exists(out)) << "a usage error writes nothing";

  // Runtime errors: 1. A missing input file, and a bad number that comes from a config file (input, not
  // the command line).
  r = posebench({"search", "--index", "brute", "--base", (root_ / "missing.npy").string(), "--queries", queries,
                 "--out", out});
  EXPECT_EQ(r.code(), 1) << r.out;
  EXPECT_TRUE(has(r.out, "missing.npy")) << r.out;
  spit(root_ / "bad.json", R"({"push_scale": -1})");
  r = posebench({"transitions", "--config", (root_ / "bad.json").string(), "--out", (root_ / "t").string()});
  EXPECT_EQ(r.code(), 1) << r.out;
  EXPECT_TRUE(has(r.out, "--push-scale must be a finite number >= 0")) << r.out;
  spit(root_ / "bad-rerank.json", R"({"rerank_velocity": -2})");
  r = posebench({"transitions", "--config", (root_ / "bad-rerank.json").string(), "--out", (root_ / "t").string()});
  EXPECT_EQ(r.code(), 1) << r.out;
  EXPECT_TRUE(has(r.out, "--rerank-velocity must be a finite number >= 0")) << r.out;
  // --latency-file: a missing file, malformed JSON and a bad latency are named with the file.
  spit(root_ / "lat-bad.json", R"({"kdtree": -3})");
  spit(root_ / "lat-broken.json", R"({"kdtree": )");
  for (const char* f : {"lat-missing.json", "lat-bad.json", "lat-broken.json"}) {
    r = posebench({"transitions", "--latency-file", (root_ / f).string(), "--out", (root_ / "t").string()});
    EXPECT_EQ(r.code(), 1) << f << ": " << r.out;
    EXPECT_TRUE(has(r.out, "--latency-file")) << r.out;
    EXPECT_TRUE(has(r.out, f)) << r.out;
  }

  // And success: 0.
  r = posebench(with({"-q", "--out", out}));
  EXPECT_EQ(r.code(), 0) << r.out;
}

TEST_F(Conventions, AnUnknownSubcommandIsNamedAtEitherDepth) {
  Result r = posebench({"serach", "--index", "kdtree"});
  EXPECT_EQ(r.code(), 2) << r.out;
  EXPECT_TRUE(has(r.out, "unknown subcommand 'serach'")) << r.out;
  EXPECT_TRUE(has(r.out, "search")) << "the valid names are listed: " << r.out;
  EXPECT_FALSE(has(r.out, "A subcommand is required")) << r.out;
  r = posebench({"data", "lsit"});
  EXPECT_EQ(r.code(), 2) << r.out;
  EXPECT_TRUE(has(r.out, "unknown subcommand 'lsit' of 'data'")) << r.out;
  // A global option's value is not taken for a subcommand, before or after it.
  r = posebench({"--data", data_, "data", "list"});
  EXPECT_EQ(r.code(), 0) << r.out;
  r = posebench({"data", "--data", data_, "list"});
  EXPECT_EQ(r.code(), 0) << r.out;
  r = posebench({"--data", data_, "nonesuch"});
  EXPECT_EQ(r.code(), 2) << r.out;
  EXPECT_TRUE(has(r.out, "unknown subcommand 'nonesuch'")) << r.out;
  // A subcommand's positional argument is not a subcommand.
  r = posebench({"results", "export", (root_ / "nowhere").string()});
  EXPECT_EQ(r.code(), 1) << r.out;
  EXPECT_FALSE(has(r.out, "unknown subcommand")) << r.out;
}

// The gate: 0 when the figures hold, 3 on a regression, 1 when it cannot compare, 2 on a usage error.
TEST_F(Conventions, GateExitsThreeOnARegressionOnly) {
  auto results = [&](const std::string& name, double kdtree_speedup, const std::string& status) {
    const json recs = json::array(
        {{{"dataset", "cmu"}, {"query_set", "heldout"}, {"method", "brute"}, {"spec", "brute"}, {"status", "ok"},
          {"library", "posebench"}, {"recall_at_k", 1.0}, {"mean_dist_ratio", 1.0}, {"speedup_vs_brute_interleaved", 1.0}},
         {{"dataset", "cmu"}, {"query_set", "heldout"}, {"method", "kdtree"}, {"spec", "kdtree"}, {"status", status},
          {"library", "posebench"}, {"recall_at_k", 1.0}, {"mean_dist_ratio", 1.0},
          {"speedup_vs_brute_interleaved", kdtree_speedup}}});
    const json run = {{"schema_version", 1}, {"kind", "search-run"}, {"complete", true},
                      {"environment", {{"cpu_signature", "AuthenticAMD family 25 model 1"}, {"simd", "avx2"}}},
                      {"records", recs}};
    spit(root_ / name / "runs" / "all.json", run.dump());
    return (root_ / name).string();
  };
  const std::string baseline = (root_ / "baseline.json").string();
  ASSERT_EQ(posebench({"gate", "--results", results("base", 3.0, "ok"), "--write-baseline", baseline}).code(), 0);
  Result r = posebench({"gate", "--baseline", baseline, "--results", results("same", 2.9, "ok")});
  EXPECT_EQ(r.code(), 0) << r.out;
  r = posebench({"gate", "--baseline", baseline, "--results", results("slow", 1.2, "ok")});  // -60%: past 35%
  EXPECT_EQ(r.code(), 3) << r.out;
  EXPECT_TRUE(has(r.out, "REGRESSED")) << r.out;
  r = posebench({"gate", "--baseline", baseline, "--results", results("failed", 3.0, "failed")});
  EXPECT_EQ(r.code(), 3) << r.out;
  r = posebench({"gate", "--baseline", (root_ / "no-baseline.json").string(), "--results", results("x", 3.0, "ok")});
  EXPECT_EQ(r.code(), 1) << r.out;
  r = posebench({"gate", "--baseline", baseline, "--results", (root_ / "empty").string()});
  EXPECT_EQ(r.code(), 1) << r.out;
  r = posebench({"gate", "--results", results("y", 3.0, "ok"), "--merge"});
  EXPECT_EQ(r.code(), 2) << r.out;
  EXPECT_TRUE(has(r.out, "--write-baseline")) << r.out;
}

// ---------------------------------------------------------------- --json listings

TEST_F(Conventions, SearchListJsonHoldsEveryMethodOfTheTextListing) {
  const Result text = posebench({"search", "--list"});
  ASSERT_EQ(text.code(), 0) << text.out;
  const Result r = posebench({"search", "--list", "--json"});
  ASSERT_EQ(r.code(), 0) << r.out;
  const json j = json::parse(r.stdout_text);  // stdout holds the JSON alone
  ASSERT_TRUE(j.at("methods").is_array());
  std::set<std::string> names;
  for (const auto& m : j["methods"]) {
    names.insert(m.at("name").get<std::string>());
    // Every method is a line of the text listing: "name  [library]".
    EXPECT_TRUE(has(text.out, m["name"].get<std::string>() + "  [" + m.at("library").get<std::string>() + "]"))
        << m.dump();
    const std::string exact = m.at("exact");
    EXPECT_TRUE(exact == "always" || exact == "never" || exact == "when-param") << m.dump();
    EXPECT_EQ(m.contains("exact_when"), exact == "when-param") << m.dump();
    for (const auto& p : m.at("params")) {
      EXPECT_TRUE(p.at("kind") == "build" || p.at("kind") == "query") << p.dump();
      EXPECT_TRUE(p.at("default").is_string() && p.at("help").is_string()) << p.dump();
    }
  }
  for (const char* want : {"brute", "kdtree", "bbd", "lsh", "hnswlib"}) EXPECT_TRUE(names.count(want)) << want;
  for (const auto& m : j["methods"]) {
    if (m["name"] == "brute" || m["name"] == "kdtree") {
      EXPECT_EQ(m["exact"], "always") << m.dump();
    }
    if (m["name"] == "lsh") {
      EXPECT_EQ(m["exact"], "never") << m.dump();
    }
    if (m["name"] == "kdtree") {
      bool leaf = false;
      for (const auto& p : m["params"]) leaf |= p["name"] == "leaf" && p["kind"] == "build";
      EXPECT_TRUE(leaf) << m.dump();
    }
  }
  EXPECT_EQ(posebench({"search", "--json", "--index", "brute"}).code(), 2) << "--json goes with --list";
}

TEST_F(Conventions, DataListJsonNamesDatasetsAndDatabases) {
  const fs::path db = tiny_db();
  const Result r = posebench({"data", "list", "--json"});
  ASSERT_EQ(r.code(), 0) << r.out;
  const json j = json::parse(r.stdout_text);
  EXPECT_EQ(j.at("data_directory"), data_);
  bool tiny = false;
  for (const auto& d : j.at("datasets")) {
    for (const char* f : {"name", "path", "status", "clips", "frames", "bytes", "source", "licence"})
      EXPECT_TRUE(d.contains(f)) << f << " in " << d.dump();
    if (d["name"] == "tiny") {
      tiny = true;
      EXPECT_EQ(d["status"], "found") << d.dump();
      EXPECT_GT(d["clips"].get<int>(), 0) << d.dump();
      EXPECT_GT(d["frames"].get<long long>(), 0) << d.dump();
    }
  }
  EXPECT_TRUE(tiny) << r.out;
  EXPECT_TRUE(j.at("databases").is_array());
  // The database built with --out is listed with its manifest's figures.
  const json manifest = json::parse(slurp(db / "manifest.json"));
  bool found = false;
  for (const auto& e : j.at("databases_built_with_out"))
    if (e.at("path") == fs::absolute(db).lexically_normal().string()) {
      found = true;
      EXPECT_EQ(e.at("n"), manifest.at("n")) << e.dump();
      EXPECT_EQ(e.at("dim"), manifest.at("dim")) << e.dump();
      EXPECT_GT(e.at("bytes").get<long long>(), 0) << e.dump();
    }
  EXPECT_TRUE(found) << r.out;
  // The text listing shows the same database.
  const Result text = posebench({"data", "list"});
  EXPECT_TRUE(has(text.out, fs::absolute(db).lexically_normal().string())) << text.out;
}

// ---------------------------------------------------------------- recall from posebench search

// Tie-tolerant recall@k of `ids` against true distances recomputed from `gt` (search/recall.h), computed
// here from the files, apart from the binary's own computation.
double recall_from_files(const fs::path& base_f, const fs::path& queries_f, const fs::path& ids_f,
                         const fs::path& gt_f, int k) {
  const auto base = pd::read_npy<float>(base_f.string());
  const auto queries = pd::read_npy<float>(queries_f.string());
  const auto ids = pd::read_npy<std::int64_t>(ids_f.string());
  const auto gt = pd::read_npy<std::int64_t>(gt_f.string());
  const posebench::search::MatrixView b{base.data.data(), base.rows, base.cols};
  std::vector<double> got(ids.data.size()), truth(gt.data.size());
  for (std::int64_t q = 0; q < queries.rows; ++q) {
    for (int i = 0; i < k; ++i) {
      const std::int64_t id = ids.data[q * k + i];
      got[q * k + i] = id < 0 ? INFINITY : posebench::bench::true_distance(b, queries.data.data() + q * queries.cols, id);
    }
    for (std::int64_t i = 0; i < gt.cols; ++i) {
      const std::int64_t id = gt.data[q * gt.cols + i];
      truth[q * gt.cols + i] = id < 0 ? INFINITY : posebench::bench::true_distance(b, queries.data.data() + q * queries.cols, id);
    }
  }
  for (std::int64_t q = 0; q < queries.rows; ++q)  // nearest first, as the binary orders them
    std::sort(truth.begin() + q * gt.cols, truth.begin() + (q + 1) * gt.cols);
  return posebench::search::tie_tolerant_recall(got.data(), ids.data.data(), queries.rows, k, truth.data(),
                                                static_cast<int>(gt.cols));
}

TEST_F(Conventions, SearchReportsRecallAgainstTheQuerySetsGroundTruth) {
  const fs::path db = tiny_db();
  const fs::path base = db / "features.npy", qdir = db / "queries/heldout", queries = qdir / "queries.npy";
  ASSERT_TRUE(fs::exists(qdir / "gt_ids.npy"));
  auto search = [&](const std::string& spec, const std::string& out, std::vector<std::string> extra = {},
                    const std::string& k = "10") {
    std::vector<std::string> a = {"-q", "search", "--index", spec, "--base", base.string(), "--queries",
                                  queries.string(), "--k", k, "--out", (root_ / out).string()};
    a.insert(a.end(), extra.begin(), extra.end());
    return posebench(a);
  };
  // Exact search: recall 1, in timing.json and on stdout even with -q.
  Result r = search("brute", "brute");
  ASSERT_EQ(r.code(), 0) << r.out;
  json t = json::parse(slurp(root_ / "brute/timing.json"));
  EXPECT_EQ(t.at("recall_at_k").get<double>(), 1.0) << t.dump();
  EXPECT_EQ(t.at("ground_truth"), (qdir / "gt_ids.npy").string());
  EXPECT_TRUE(has(r.stdout_text, "recall@10 1.0000 (against " + (qdir / "gt_ids.npy").string() + ")")) << r.out;
  // The cost pass (docs/search.md, "Cost counters"): brute measures every row; with ground truth the
  // oracle's minimum stands beside it, at least the k answers and at most what brute measured.
  const double n_base = static_cast<double>(t.at("n_base").get<std::int64_t>());
  EXPECT_DOUBLE_EQ(t.at("cost_dists_mean").get<double>(), n_base) << t.dump();
  EXPECT_GE(t.at("oracle_dists_mean").get<double>(), 10.0);
  EXPECT_LE(t.at("oracle_dists_mean").get<double>(), n_base);
  EXPECT_GT(t.at("cost_base_bytes_mean").get<double>(), 0.0);

  // An approximate method: the recall printed is the one computed from its ids here, and below 1.
  r = search("lsh(tables=1,bits=16,probes=1)", "lsh");
  ASSERT_EQ(r.code(), 0) << r.out;
  t = json::parse(slurp(root_ / "lsh/timing.json"));
  const double want = recall_from_files(base, queries, root_ / "lsh/ids.npy", qdir / "gt_ids.npy", 10);
  EXPECT_NEAR(t.at("recall_at_k").get<double>(), want, 1e-12);
  EXPECT_LT(want, 1.0) << "the case must tell a scored answer from a constant";
  EXPECT_GT(want, 0.0);

  // Queries that are not a query set (no gt_ids.npy beside them): no recall, no error.
  fs::create_directories(root_ / "loose");
  fs::copy_file(queries, root_ / "loose/q.npy");
  r = posebench({"-q", "search", "--index", "brute", "--base", base.string(), "--queries",
                 (root_ / "loose/q.npy").string(), "--out", (root_ / "loose-out").string()});
  ASSERT_EQ(r.code(), 0) << r.out;
  EXPECT_FALSE(json::parse(slurp(root_ / "loose-out/timing.json")).contains("recall_at_k"));
  EXPECT_TRUE(json::parse(slurp(root_ / "loose-out/timing.json")).at("oracle_dists_mean").is_null());  // no truth
  EXPECT_FALSE(has(r.out, "recall@"));

  // --ground-truth names the file for those. The query set's own file, copied: lsh scores what it scored
  // against it beside the queries.
  fs::copy_file(qdir / "gt_ids.npy", root_ / "loose/truth.npy");
  r = posebench({"-q", "search", "--index", "lsh(tables=1,bits=16,probes=1)", "--base", base.string(), "--queries",
                 (root_ / "loose/q.npy").string(), "--ground-truth", (root_ / "loose/truth.npy").string(), "--out",
                 (root_ / "lsh2").string()});
  ASSERT_EQ(r.code(), 0) << r.out;
  EXPECT_EQ(json::parse(slurp(root_ / "lsh2/timing.json")).at("recall_at_k").get<double>(), want);
  // Ids in any order: they are sorted by their recomputed distances, so a file listing each query's true
  // neighbours farthest first still gives brute a recall of 1 (unsorted, its first k would be ranks 91-100).
  const auto gt = pd::read_npy<std::int64_t>((qdir / "gt_ids.npy").string());
  pd::Array2D<std::int64_t> reversed(gt.rows, gt.cols);
  for (std::int64_t q = 0; q < gt.rows; ++q)
    for (std::int64_t i = 0; i < gt.cols; ++i) reversed.data[q * gt.cols + i] = gt.data[q * gt.cols + gt.cols - 1 - i];
  const fs::path farthest_first = root_ / "reversed_gt.npy";
  pd::write_npy(farthest_first.string(), reversed);
  r = posebench({"-q", "search", "--index", "brute", "--base", base.string(), "--queries",
                 (root_ / "loose/q.npy").string(), "--ground-truth", farthest_first.string(), "--out",
                 (root_ / "w").string()});
  ASSERT_EQ(r.code(), 0) << r.out;
  t = json::parse(slurp(root_ / "w/timing.json"));
  EXPECT_EQ(t.at("ground_truth"), farthest_first.string());
  EXPECT_EQ(t.at("recall_at_k").get<double>(), 1.0);

  // A ground truth of the wrong shape is refused naming the file and the shapes, before any output.
  pd::Array2D<std::int64_t> short_rows(gt.rows - 1, gt.cols);
  std::copy(gt.data.begin(), gt.data.begin() + short_rows.data.size(), short_rows.data.begin());
  const fs::path rows_f = root_ / "rows_gt.npy";
  pd::write_npy(rows_f.string(), short_rows);
  r = search("brute", "bad1", {"--ground-truth", rows_f.string()});
  EXPECT_EQ(r.code(), 1) << r.out;
  EXPECT_TRUE(has(r.out, "ground truth " + rows_f.string() + " holds " + std::to_string(gt.rows - 1) + " x " +
                             std::to_string(gt.cols) + " ids"))
      << r.out;
  EXPECT_TRUE(has(r.out, std::to_string(gt.rows) + " queries")) << r.out;
  EXPECT_FALSE(fs::exists(root_ / "bad1"));
  r = search("brute", "bad2", {"--ground-truth", (qdir / "gt_ids.npy").string()}, "101");
  EXPECT_EQ(r.code(), 1) << r.out;
  EXPECT_TRUE(has(r.out, "fewer than --k 101")) << r.out;
  pd::Array2D<std::int64_t> outside = gt;
  outside.data[3] = 1 << 30;
  const fs::path outside_f = root_ / "outside_gt.npy";
  pd::write_npy(outside_f.string(), outside);
  r = search("brute", "bad3", {"--ground-truth", outside_f.string()});
  EXPECT_EQ(r.code(), 1) << r.out;
  EXPECT_TRUE(has(r.out, outside_f.string()) && has(r.out, "outside the")) << r.out;
  r = search("brute", "bad4", {"--ground-truth", (root_ / "no_gt.npy").string()});
  EXPECT_EQ(r.code(), 1) << r.out;
  EXPECT_TRUE(has(r.out, "no_gt.npy")) << r.out;

  // Found beside the queries but narrower than k: the search runs and says why there is no recall.
  r = search("brute", "deep", {}, "150");
  ASSERT_EQ(r.code(), 0) << r.out;
  EXPECT_FALSE(json::parse(slurp(root_ / "deep/timing.json")).contains("recall_at_k"));
  EXPECT_TRUE(has(r.out, "no recall")) << r.out;
}

// The push benchmark's document records what it stood on, as the transitions summary does: the database
// (name, path, size, its features' checksum from the manifest) and the build; the standing idle pose
// comes from the full DeepMimic data (skipped without it).
TEST_F(Conventions, PushesRecordTheDatabaseChecksumAndTheBuild) {
  if (!fs::exists(fs::path(data_) / "deepmimic" / "humanoid3d_jump.txt"))
    GTEST_SKIP() << "no full DeepMimic data (jump clip) under " << data_;
  const fs::path out = root_ / "pushes";
  const Result r = posebench({"-q", "pushes", "--dataset", "tiny", "--out", out.string(), "--directions", "forward",
                              "--magnitudes", "5", "--starts", "1", "--min-held", "1", "--no-walking"});
  ASSERT_EQ(r.code(), 0) << r.out;
  const json doc = json::parse(slurp(out / "pushes.json"));
  const json& ds = doc.at("dataset");
  EXPECT_EQ(ds.at("name"), "tiny");
  const json manifest = json::parse(slurp(fs::path(ds.at("path").get<std::string>()) / "manifest.json"));
  EXPECT_EQ(ds.at("features_sha256"), manifest.at("features_sha256"));
  EXPECT_EQ(ds.at("features_sha256").get<std::string>().size(), 64u);
  EXPECT_EQ(ds.at("n_base"), manifest.at("n"));
  EXPECT_TRUE(doc.at("environment").contains("git_commit")) << doc.at("environment").dump();
  EXPECT_EQ(doc.at("standing").size(), 1u);
}

}  // namespace
