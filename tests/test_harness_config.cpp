// Config validation: every bad entry is an error naming the file, the JSON path and the valid choices,
// raised before any work; a good config expands into the expected runs and shards.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>

#include "bench/harness/config.h"
#include "bench/harness/results.h"
#include "bench/harness/runner.h"
#include "harness_test_methods.h"

namespace pb = posebench::bench;
using nlohmann::json;

namespace {

const std::vector<std::string> kKnown = {"cmu", "bandai", "tiny"};

json good() {
  return json::parse(R"J({
    "name": "t", "k": 5, "threads": [1, 2], "time_budget_s": 30, "query_sets": ["heldout", "perturbed"],
    "datasets": [{"name": "cmu", "build": {"rate_hz": 30}}, "tiny"],
    "methods": [
      {"spec": "harness_test_exact(leaf=4)", "query": [{"eps": 0}, {"eps": 0.5}]},
      "harness_test_exact",
      {"spec": "harness_test_crash", "datasets": ["tiny"]}
    ]})J");
}

std::string error_of(const json& j) {
  try {
    pb::parse_config(j, "cfg.json", kKnown);
  } catch (const pb::ConfigError& e) {
    return e.what();
  }
  return "(no error)";
}

}  // namespace

TEST(HarnessConfig, GoodConfigParses) {
  const pb::Config c = pb::parse_config(good(), "cfg.json", kKnown);
  EXPECT_EQ(c.k, 5);
  ASSERT_EQ(c.datasets.size(), 2u);
  EXPECT_EQ(c.datasets[0].query_sets, (std::vector<std::string>{"heldout", "perturbed"}));
  ASSERT_EQ(c.methods.size(), 3u);
  EXPECT_EQ(c.methods[0].canonical_build_spec(), "harness_test_exact(leaf=4)");
  EXPECT_EQ(c.methods[1].canonical_build_spec(), "harness_test_exact(leaf=8)");  // default filled in
  ASSERT_EQ(c.methods[0].query_sweep.size(), 2u);
  EXPECT_EQ(c.methods[0].query_sweep[1].at("eps"), "0.5");
  EXPECT_EQ(c.methods[1].query_sweep.size(), 1u);  // defaults: one point
  // cmu x 2 methods + tiny x 3 methods (the crash method only on tiny)
  const auto runs = pb::plan_runs(c);
  ASSERT_EQ(runs.size(), 5u);
  EXPECT_EQ(runs[0].stem, "cmu__harness_test_exact_leaf-4");
  EXPECT_EQ(runs[4].stem, "tiny__harness_test_crash_leaf-8");
}

TEST(HarnessConfig, ScalingCrossSetRunsBesideTheQuerySet) {
  json j = good();
  j["datasets"] = json::array();
  j["methods"].erase(2);  // the one limited to a dataset
  j["scaling"] = json::parse(R"J({"dataset": "bandai", "sizes": [100, 1000], "query_set": "heldout",
                                 "cross": {"set": "xstyle", "hold_out": {"style": "elderly"}}})J");
  const pb::Config c = pb::parse_config(j, "cfg.json", kKnown);
  const auto runs = pb::plan_runs(c);
  ASSERT_EQ(runs.size(), 2u * c.scaling.methods.size());
  for (const auto& r : runs) {
    EXPECT_EQ(r.query_sets, (std::vector<std::string>{"heldout", "xstyle"})) << r.stem;
    EXPECT_TRUE(r.cross.enabled);
    EXPECT_EQ(r.cross.hold_out_value, "elderly");
    EXPECT_EQ(r.scale_of, "bandai-xstyle") << "bases without the held-out clips are named apart";
    EXPECT_EQ(r.source_dataset, "bandai");
  }
  j["scaling"]["cross"] = json::parse(R"J({"set": "x", "from": "cmu"})J");
  EXPECT_NE(error_of(j).find("only a \"hold_out\" cross set"), std::string::npos) << error_of(j);
  j["scaling"]["cross"] = json::parse(R"J({"set": "heldout", "hold_out": {"content": "run"}})J");
  EXPECT_NE(error_of(j).find("other than query_set"), std::string::npos) << error_of(j);
}

TEST(HarnessConfig, ErrorsNameTheProblemAndTheChoices) {
  json j = good();
  j["datasets"][0]["name"] = "cmuu";
  std::string e = error_of(j);
  EXPECT_NE(e.find("cfg.json.datasets[0].name: unknown dataset 'cmuu'"), std::string::npos) << e;
  EXPECT_NE(e.find("known datasets: cmu, bandai, tiny"), std::string::npos) << e;

  j = good();
  j["methods"][1] = "kdtreee(leaf=8)";
  e = error_of(j);
  EXPECT_NE(e.find("cfg.json.methods[1].spec"), std::string::npos) << e;
  EXPECT_NE(e.find("unknown search method 'kdtreee'"), std::string::npos) << e;
  EXPECT_NE(e.find("harness_test_exact"), std::string::npos) << e;  // the list of valid methods

  j = good();
  j["methods"][0]["spec"] = "harness_test_exact(leef=4)";
  e = error_of(j);
  EXPECT_NE(e.find("unknown parameter 'leef'"), std::string::npos) << e;
  EXPECT_NE(e.find("leaf=8"), std::string::npos) << e;

  j = good();
  j["methods"][0]["query"][0] = {{"probes", 3}};
  e = error_of(j);
  EXPECT_NE(e.find("methods[0].query[0]: unknown query parameter 'probes'"), std::string::npos) << e;
  EXPECT_NE(e.find("eps=0"), std::string::npos) << e;

  j = good();
  j["methods"][0]["query"][0] = {{"leaf", 3}};
  e = error_of(j);
  EXPECT_NE(e.find("'leaf' is a build parameter"), std::string::npos) << e;

  j = good();
  j["methods"][0]["query"][0] = {{"eps", "fast"}};
  e = error_of(j);
  EXPECT_NE(e.find("must be a number"), std::string::npos) << e;

  j = good();
  j["methods"][0]["spec"] = "harness_test_exact(leaf=0)";  // rejected by the method's factory
  e = error_of(j);
  EXPECT_NE(e.find("bad build parameters"), std::string::npos) << e;
  EXPECT_NE(e.find("leaf must be >= 1"), std::string::npos) << e;

  j = good();
  j["dataset"] = json::array();
  e = error_of(j);
  EXPECT_NE(e.find("unknown key 'dataset'"), std::string::npos) << e;

  j = good();
  j["datasets"][0]["build"] = {{"rate", 30}};
  e = error_of(j);
  EXPECT_NE(e.find("unknown database build option 'rate'"), std::string::npos) << e;
  EXPECT_NE(e.find("rate_hz"), std::string::npos) << e;

  j = good();
  j["threads"] = {2};
  EXPECT_NE(error_of(j).find("must include 1"), std::string::npos);

  j = good();
  j["k"] = 101;
  EXPECT_NE(error_of(j).find("cfg.json.k: must be in [1, 100]"), std::string::npos) << error_of(j);

  j = good();
  j["methods"].push_back("harness_test_exact(leaf=8)");
  EXPECT_NE(error_of(j).find("listed twice"), std::string::npos);

  j = good();
  j["methods"][2]["datasets"] = {"bandai"};
  EXPECT_NE(error_of(j).find("not in 'datasets'"), std::string::npos);

  EXPECT_THROW(pb::load_config("/nonexistent/config.json"), pb::ConfigError);
}

// Query values that can never work used to pass the config and fail in every run's child process.
TEST(HarnessConfig, QueryValuesAreValidatedByTheMethodAtLoadTime) {
  json j = good();
  j["methods"][1] = "bbd(eps=-1)";
  std::string e = error_of(j);
  EXPECT_NE(e.find("cfg.json.methods[1].spec: bad query parameters for 'bbd(leaf=32,pcs=16)': bbd: eps must be a "
                   "finite number >= 0, got -1"), std::string::npos) << e;

  j = good();
  j["methods"][1] = {{"spec", "bbd"}, {"query", {{{"eps", 0}}, {{"eps", -0.5}}}}};
  e = error_of(j);
  EXPECT_NE(e.find("cfg.json.methods[1].query[1]: bad query parameters for 'bbd(leaf=32,pcs=16)': bbd: eps must be a "
                   "finite number >= 0, got -0.5"), std::string::npos) << e;

  j = good();
  j["methods"][1] = {{"spec", "lsh"}, {"query", {{{"probes", 5000}}}}};
  e = error_of(j);
  EXPECT_NE(e.find("cfg.json.methods[1].query[0]: bad query parameters for 'lsh(bits=12,rerank=0.1,seed=1,tables=8,w=auto)': lsh: "
                   "probes must be 'auto' or in [0, 4096], got 5000"), std::string::npos) << e;

  j = good();
  j["methods"][0]["query"][1] = {{"eps", -2}};  // a registered test method's own rule
  e = error_of(j);
  EXPECT_NE(e.find("cfg.json.methods[0].query[1]: bad query parameters for 'harness_test_exact(leaf=4)': eps must be "
                   ">= 0, got -2"), std::string::npos) << e;

  j = good();
  j["methods"][1] = {{"spec", "decoupled"}, {"query", {{{"combine", "average"}}}}};
  e = error_of(j);
  EXPECT_NE(e.find("cfg.json.methods[1].query[0]: bad query parameters for 'decoupled"), std::string::npos) << e;
  EXPECT_NE(e.find("combine must be 'rerank' or 'vote', got 'average'"), std::string::npos) << e;
}

// k = 10^9 used to end in std::bad_alloc; in a config it is outside [1, 100], and any search's result
// buffers are bounded by result_buffer_bytes.
TEST(HarnessConfig, HugeKIsAClearError) {
  json j = good();
  j["k"] = 1000000000;
  EXPECT_NE(error_of(j).find("cfg.json.k: must be in [1, 100], got 1000000000"), std::string::npos) << error_of(j);

  EXPECT_EQ(pb::result_buffer_bytes(1000, 10), 120000u);
  EXPECT_EQ(pb::result_buffer_bytes(0, 1000000000), 0u);
  EXPECT_EQ(pb::result_buffer_bytes(1, 357913941), 4294967292u);  // the largest k for one query
  auto message = [](std::int64_t m, std::int64_t k) {
    try {
      pb::result_buffer_bytes(m, k);
    } catch (const pb::ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("(no error)");
  };
  EXPECT_EQ(message(1000, 1000000000),
            "k = 1000000000 for m = 1000 queries needs 12000000000000 bytes of result ids and distances (12 per "
            "neighbour), over the limit of 4294967296 bytes; k > n is allowed (the tail is padded with -1), but with "
            "1000 queries k may be at most 357913");
  EXPECT_NE(message(INT64_MAX, INT64_MAX).find("needs more than 2^64 bytes"), std::string::npos);
  EXPECT_NE(message(1, 357913942).find("over the limit"), std::string::npos);
}

TEST(HarnessConfig, NumberTooLargeForADoubleIsAConfigErrorNamingTheFile) {
  // nlohmann's parser throws out_of_range, not parse_error, for this (found by tests/fuzz/fuzz_config).
  const std::string path = ::testing::TempDir() + "/huge_number_config.json";
  std::ofstream(path) << R"({"name": "x", "k": 9999e99999999999999})";
  try {
    pb::load_config(path);
    FAIL() << "accepted";
  } catch (const pb::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(path + ": not valid JSON"), std::string::npos) << e.what();
  }
  std::remove(path.c_str());
}

// A key written twice in a config used to be settled silently by the last one; a config is read with a
// size cap (a path to a device or a huge file grew memory without end).
TEST(HarnessConfig, DuplicateKeysAndOversizedFilesAreConfigErrorsNamingTheFile) {
  const std::string path = ::testing::TempDir() + "/duplicate_key_config.json";
  std::ofstream(path) << R"({"name": "x", "k": 10, "datasets": [{"name": "tiny", "build": {"rate_hz": 30, "rate_hz": 60}}],
                             "methods": ["brute"]})";
  auto message = [](const std::string& p) {
    try {
      pb::load_config(p);
    } catch (const pb::ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("(no error)");
  };
  EXPECT_EQ(message(path), path + ": duplicate key 'rate_hz' in the object at 'datasets[0].build' (JSON keeps only one "
                                  "of them; write it once)");
  std::remove(path.c_str());
  EXPECT_EQ(message("/dev/zero"), "/dev/zero: more than the limit of 16777216 bytes for a config file (docs/limits.md)");
  EXPECT_NE(message(::testing::TempDir()).find("is a folder, not a config file"), std::string::npos);
}

TEST(HarnessConfig, ShardsCoverEveryRunExactlyOnce) {
  json j = good();
  j["datasets"].push_back({{"name", "bandai"}});
  const pb::Config c = pb::parse_config(j, "cfg.json", kKnown);
  const auto runs = pb::plan_runs(c);
  ASSERT_EQ(runs.size(), 7u);
  for (int n : {1, 2, 3, 7, 10}) {
    std::multiset<int> seen;
    for (int i = 0; i < n; ++i)
      for (const auto& r : pb::select_shard(runs, i, n)) seen.insert(r.index);
    ASSERT_EQ(seen.size(), runs.size()) << "N = " << n;
    for (const auto& r : runs) EXPECT_EQ(seen.count(r.index), 1u) << "N = " << n << ", run " << r.index;
  }
  EXPECT_EQ(pb::parse_shard("2/5"), std::make_pair(2, 5));
  EXPECT_THROW(pb::parse_shard("5/5"), std::invalid_argument);
  EXPECT_THROW(pb::parse_shard("1-4"), std::invalid_argument);
  EXPECT_THROW(pb::parse_shard("a/4"), std::invalid_argument);
  EXPECT_THROW(pb::select_shard(runs, 0, 0), std::invalid_argument);
}

// --shard auto: a Slurm array's or Kubernetes Indexed Job's variables give I and N; whatever cannot tell
// both refuses to start, naming what it looked for.
TEST(HarnessConfig, ShardAutoReadsSlurmAndKubernetesAndRefusesWhatCannotTellItsCount) {
  using Env = std::map<std::string, std::string>;
  const auto with = [](const Env& env) {
    return pb::EnvLookup([env](const char* name) -> const char* {
      const auto it = env.find(name);
      return it == env.end() ? nullptr : it->second.c_str();
    });
  };
  const auto refused = [&](const std::string& text, int count, const Env& env, const std::string& names) {
    try {
      pb::resolve_shard(text, count, with(env));
      ADD_FAILURE() << "accepted " << text << " with " << env.size() << " variables";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(names), std::string::npos) << e.what();
    }
  };
  // Slurm: --array=3-6 is tasks 3..6, shards 0..3.
  const Env slurm = {{"SLURM_ARRAY_TASK_ID", "5"}, {"SLURM_ARRAY_TASK_COUNT", "4"}, {"SLURM_ARRAY_TASK_MIN", "3"},
                     {"SLURM_ARRAY_TASK_MAX", "6"}, {"SLURM_ARRAY_TASK_STEP", "1"}};
  pb::ShardChoice c = pb::resolve_shard("auto", 0, with(slurm));
  EXPECT_EQ(c.index, 2);
  EXPECT_EQ(c.count, 4);
  EXPECT_EQ(c.source, "slurm");
  EXPECT_EQ(pb::resolve_shard("auto", 4, with(slurm)).index, 2);  // a --shard-count that agrees
  Env stepped = slurm;
  stepped["SLURM_ARRAY_TASK_STEP"] = "2";
  refused("auto", 0, stepped, "SLURM_ARRAY_TASK_STEP=2");
  Env gaps = slurm;
  gaps["SLURM_ARRAY_TASK_MAX"] = "9";  // --array=3,4,5,9
  refused("auto", 0, gaps, "not 4 consecutive tasks");
  refused("auto", 0, {{"SLURM_ARRAY_TASK_ID", "1"}, {"SLURM_ARRAY_TASK_MIN", "0"}}, "SLURM_ARRAY_TASK_COUNT");
  refused("auto", 0, {{"SLURM_ARRAY_TASK_ID", "x"}, {"SLURM_ARRAY_TASK_COUNT", "2"}, {"SLURM_ARRAY_TASK_MIN", "0"}},
          "SLURM_ARRAY_TASK_ID='x'");
  refused("auto", 0, {{"SLURM_ARRAY_TASK_ID", "2"}, {"SLURM_ARRAY_TASK_COUNT", "2"}, {"SLURM_ARRAY_TASK_MIN", "0"}},
          "outside the array's 0..1");
  refused("auto", 3, slurm, "--shard-count 3 disagrees with SLURM_ARRAY_TASK_COUNT=4");
  // Kubernetes: the index from the Job, the count from the flag or POSEBENCH_SHARD_COUNT.
  c = pb::resolve_shard("auto", 5, with({{"JOB_COMPLETION_INDEX", "4"}}));
  EXPECT_EQ(std::make_pair(c.index, c.count), std::make_pair(4, 5));
  EXPECT_EQ(c.source, "kubernetes");
  c = pb::resolve_shard("auto", 0, with({{"JOB_COMPLETION_INDEX", "0"}, {"POSEBENCH_SHARD_COUNT", "3"}}));
  EXPECT_EQ(std::make_pair(c.index, c.count), std::make_pair(0, 3));
  refused("auto", 0, {{"JOB_COMPLETION_INDEX", "1"}}, "--shard-count N or set POSEBENCH_SHARD_COUNT");
  refused("auto", 2, {{"JOB_COMPLETION_INDEX", "2"}}, "JOB_COMPLETION_INDEX=2 is not below the shard count 2");
  // Neither scheduler: the variables looked for are named.
  refused("auto", 0, {}, "SLURM_ARRAY_TASK_ID (Slurm job arrays) and JOB_COMPLETION_INDEX");
  // Explicit I/N: --shard-count must agree; the environment is not read.
  EXPECT_EQ(pb::resolve_shard("1/3", 0, with(slurm)).index, 1);
  EXPECT_EQ(pb::resolve_shard("1/3", 0, with(slurm)).source, "explicit");
  refused("1/3", 4, {}, "--shard-count 4 disagrees with --shard 1/3");
  refused("3/3", 0, {}, "expected I/N");
}

TEST(HarnessConfig, CommittedConfigsAndBaselineAreValid) {
  // The run configs in bench/configs (every one but the `posebench transitions` configs) name real
  // datasets, methods and parameters of this build; a renamed method or parameter must fail here, not
  // minutes into `make bench`. Listed from the folder, so a new config is checked without being named.
  int checked = 0;
  for (const auto& entry : std::filesystem::directory_iterator(std::string(POSEBENCH_SOURCE_DIR) + "/bench/configs")) {
    const std::string name = entry.path().filename().string();
    if (entry.path().extension() != ".json" || name.rfind("transitions", 0) == 0) continue;
    ++checked;
    const std::string path = entry.path().string();
    EXPECT_NO_THROW({
      const pb::Config c = pb::load_config(path);
      EXPECT_FALSE(pb::plan_runs(c).empty()) << path;
    }) << path;
  }
  EXPECT_GE(checked, 9);  // default, gate, hard, scaling x3, simulated, streams x2
  const json b = pb::read_json(std::string(POSEBENCH_SOURCE_DIR) + "/bench/baselines/gate.json");
  EXPECT_EQ(b["kind"], "gate-baseline");
  EXPECT_EQ(b["schema_version"], 1);
  ASSERT_FALSE(b["entries"].empty());
  bool has_brute = false;
  for (const auto& e : b["entries"]) {
    has_brute = has_brute || e["method"] == "brute";
    EXPECT_NO_THROW(posebench::search::method_info(e["method"].get<std::string>())) << e.dump();
  }
  EXPECT_TRUE(has_brute);
  // The gate times speed-ups beside brute, and the baseline must have been timed the same way (the gate
  // refuses to compare the two kinds), on machines it can recognise.
  EXPECT_TRUE(pb::load_config(std::string(POSEBENCH_SOURCE_DIR) + "/bench/configs/gate.json").interleave_brute);
  for (const auto& e : b["entries"]) EXPECT_EQ(e.value("speedup_timing", ""), "interleaved") << e.dump();
  ASSERT_FALSE(b["environments"].empty());
  for (const auto& env : b["environments"]) EXPECT_TRUE(env.contains("cpu_signature")) << env.dump();
}

TEST(HarnessConfig, MethodsAllIsEveryRegisteredMethodAtItsExampleSpecs) {
  json j = good();
  j["methods"] = "all";
  const pb::Config c = pb::parse_config(j, "cfg.json", kKnown);
  // What each example alone would be as a config entry: its build and its one query point.
  std::set<std::pair<std::string, posebench::search::ParamMap>> want;
  std::set<std::string> methods;
  for (const auto& info : posebench::search::registered_methods()) {
    if (!info.traits.examples.empty()) methods.insert(info.name);  // the harness's test fixtures have none
    for (const auto& spec : info.traits.examples) {
      const pb::MethodConfig m = pb::parse_method(json(spec), "example");
      ASSERT_EQ(m.query_sweep.size(), 1u) << spec;
      want.insert({m.canonical_build_spec(), m.query_sweep[0]});
    }
  }
  std::set<std::pair<std::string, posebench::search::ParamMap>> got;
  std::set<std::string> builds, got_methods;
  std::size_t points = 0;
  for (const auto& m : c.methods) {
    EXPECT_TRUE(builds.insert(m.canonical_build_spec()).second) << "one entry per build: " << m.canonical_build_spec();
    got_methods.insert(m.method);
    for (const auto& p : m.query_sweep) got.insert({m.canonical_build_spec(), p});
    points += m.query_sweep.size();
  }
  EXPECT_EQ(got, want);
  EXPECT_EQ(points, want.size()) << "no query point twice";
  EXPECT_EQ(got_methods, methods);
  EXPECT_GT(methods.count("kdtree") + methods.count("hnswlib"), 1u) << "ours and the peers are registered here";
  EXPECT_EQ(pb::plan_runs(c).size(), 2 * c.methods.size());  // two datasets, every method on both

  j["methods"] = "every";
  EXPECT_NE(error_of(j).find("cfg.json.methods: expected a non-empty list of methods, or \"all\""),
            std::string::npos)
      << error_of(j);
}

TEST(HarnessConfig, EveryMethodIsInAMakeBenchConfig) {
  // The README promises that a registered method appears in the benchmarks and the report with no other
  // edit; `make bench`'s configs are hand-written (their sweeps and caps fit its 15 minutes), so this is
  // where that promise is kept: a new method fails here until one of them names it.
  const std::string configs = std::string(POSEBENCH_SOURCE_DIR) + "/bench/configs/";
  std::map<std::string, std::string> in;  // method -> the first make bench config naming it
  for (const char* name : {"default.json", "simulated.json"}) {
    const pb::Config c = pb::load_config(configs + name);
    std::vector<pb::MethodConfig> all = c.methods;
    all.insert(all.end(), c.scaling.methods.begin(), c.scaling.methods.end());
    for (const auto& st : c.streams) all.insert(all.end(), st.methods.begin(), st.methods.end());
    for (const auto& m : all) in.emplace(m.method, name);
  }
  // `posebench transitions` config: a list of specs (which may include the pipeline's own rank(r=R)).
  const nlohmann::json transitions = pb::read_json(configs + "transitions.json");  // kept: the loop reads into it
  for (const auto& spec : transitions.at("methods")) {
    const std::string s = spec.get<std::string>();
    in.emplace(s.substr(0, s.find('(')), "transitions.json");
  }
  // Registered methods that need not be in make bench, and why.
  const std::map<std::string, std::string> exempt = {
      {"harness_test_exact", "a test fixture (tests/harness_test_methods.h), registered only in the harness tests"},
      {"harness_test_crash", "a test fixture (tests/harness_test_methods.h), registered only in the harness tests"},
      {"harness_test_sleep", "a test fixture (tests/harness_test_methods.h), registered only in the harness tests"},
  };
  int checked = 0;
  for (const auto& info : posebench::search::registered_methods()) {
    if (exempt.count(info.name)) continue;
    ++checked;
    EXPECT_TRUE(in.count(info.name))
        << "registered method '" << info.name << "' (" << info.library << ") is in none of make bench's configs "
        << "(bench/configs/default.json, transitions.json, simulated.json): add it to bench/configs/default.json "
        << "with a small sweep (" << info.traits.examples.front() << ", capped by max_queries to keep make bench "
        << "within 15 minutes), or add it to `exempt` in this test with the reason";
  }
  EXPECT_GE(checked, 20);  // ours and the five peer libraries
}
