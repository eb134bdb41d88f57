#include "bench/cli/merge_transitions.h"

#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <map>
#include <set>
#include <stdexcept>

#include "bench/harness/environment.h"
#include "bench/pipeline/scenarios.h"
#include "bench/pipeline/transition_run.h"
#include "bench/pipeline/transition_store.h"
#include "bench/pipeline/transition_summary.h"
#include "datasets_tools/npy.h"

namespace posebench::cli {

namespace fs = std::filesystem;
using nlohmann::json;

// Named, not anonymous: the CLI is a unity build, and this file's helpers must not meet another file's.
namespace merge_transitions_detail {

[[noreturn]] void refuse(const std::string& why) { throw std::runtime_error("results merge: " + why); }

json read_json_file(const fs::path& p) {
  std::ifstream f(p);
  if (!f) refuse("cannot open " + p.string());
  try {
    return json::parse(f);
  } catch (const std::exception& e) {
    refuse(p.string() + " is not valid JSON (" + e.what() + ")");
  }
}

struct Shard {
  fs::path dir;
  json summary;
  int index = 0;
};

// Every shard's summary.json read and checked against the first's; returned in shard order 0..N-1.
std::vector<Shard> load_shards(const std::vector<std::string>& dirs, bool allow_mixed_hardware) {
  std::vector<Shard> shards;
  for (const auto& d : dirs) {
    const fs::path summary = fs::path(d) / "summary.json";
    if (!fs::is_regular_file(summary))
      refuse(d + " has no summary.json: that transitions shard did not finish; finish it with the same command and "
                 "--resume (only its unrecorded scenarios run), then merge");
    Shard s{d, read_json_file(summary)};
    if (s.summary.value("kind", "") != "transitions" || s.summary.value("schema_version", 0) != 2)
      refuse(summary.string() + " is not a transitions summary of schema_version 2");
    if (!s.summary.contains("shard") || !s.summary["shard"].is_object())
      refuse(summary.string() + " records no shard (a run of an older posebench, or a merged folder); merge the "
                                "folders `posebench transitions --shard I/N` wrote");
    s.index = s.summary["shard"].value("index", -1);
    shards.push_back(std::move(s));
  }
  const Shard& first = shards.front();
  const int count = first.summary["shard"].value("count", 0);
  std::map<int, std::string> by_index;
  for (const Shard& s : shards) {
    const std::string where = (s.dir / "summary.json").string();
    if (s.summary["shard"].value("count", 0) != count)
      refuse(where + " is shard " + std::to_string(s.index) + " of " + s.summary["shard"].value("count", json()).dump() +
             ", " + (first.dir / "summary.json").string() + " one of " + std::to_string(count) + ": not one run's shards");
    if (const auto it = by_index.find(s.index); it != by_index.end())
      refuse(s.dir.string() + " and " + it->second + " are both shard " + std::to_string(s.index) + "/" +
             std::to_string(count) + "; give each shard once");
    by_index[s.index] = s.dir.string();
    const auto conflict = [&](const std::string& what, const std::string& diff, const std::string& hint = "") {
      if (!diff.empty())
        refuse("the " + what + " of " + first.dir.string() + " and " + s.dir.string() + " conflict (" + diff + ")" +
               hint + "; these shards do not belong to one run");
    };
    const std::string config_diff = bench::first_difference(first.summary["config"], s.summary["config"]);
    conflict("configs", config_diff.empty() ? "" : "config." + config_diff,
             config_diff.rfind("latency_us", 0) == 0 || config_diff.rfind("delay_frames", 0) == 0
                 ? ": each shard measured its own search latency; measure once with `posebench transitions ... "
                   "--latency-only --out L` and give every shard --latency-file L/latency.json"
                 : "");
    const std::string env = bench::environment_conflict(first.summary.value("environment", json::object()),
                                                        s.summary.value("environment", json::object()), allow_mixed_hardware);
    conflict("environments", env.empty() ? "" : "environment." + env,
             env.rfind("cpu_model", 0) == 0 || env.rfind("cores", 0) == 0
                 ? "; --allow-mixed-hardware merges shards of different machines anyway"
                 : "");
    for (const char* k : {"features_sha256", "dim", "n_base", "rows_searched"})
      if (first.summary["dataset"].value(k, json()) != s.summary["dataset"].value(k, json()))
        conflict("databases", std::string("dataset.") + k + ": " + first.summary["dataset"].value(k, json()).dump() +
                                  " vs " + s.summary["dataset"].value(k, json()).dump());
    if (first.summary["scores"] != s.summary["scores"]) conflict("score tables", "scores differ");
    if (first.summary["shard"].value("traces", 0) != s.summary["shard"].value("traces", 0))
      conflict("trace counts", "shard.traces: " + first.summary["shard"].value("traces", json()).dump() + " vs " +
                                   s.summary["shard"].value("traces", json()).dump());
  }
  std::string missing;
  for (int i = 0; i < count; ++i)
    if (!by_index.count(i)) missing += (missing.empty() ? "" : ", ") + std::to_string(i);
  if (!missing.empty())
    refuse("shard(s) " + missing + " of " + std::to_string(count) + " are missing; give every shard's folder (" +
           std::to_string(shards.size()) + " given)");
  std::sort(shards.begin(), shards.end(), [](const Shard& a, const Shard& b) { return a.index < b.index; });
  return shards;
}

// One scenario's files in its shard, read and checked.
struct Scenario {
  const Shard* shard = nullptr;
  std::string id;
  json record;
  std::vector<float> stream;
  std::vector<fs::path> traces;  // its trace files in the shard (one per method when traced)
};

// The trace files of every scenario in `dir`/traces, by scenario id ("<method>__<id>.json").
std::map<std::string, std::vector<fs::path>> trace_files(const fs::path& dir, const std::vector<std::string>& ids) {
  std::map<std::string, std::vector<fs::path>> out;
  if (!fs::is_directory(dir / "traces")) return out;
  std::set<std::string> wanted(ids.begin(), ids.end());
  for (const auto& e : fs::directory_iterator(dir / "traces")) {
    const std::string name = e.path().filename().string();
    if (name.size() < 5 || name.compare(name.size() - 5, 5, ".json") != 0) continue;
    const std::string stem = name.substr(0, name.size() - 5);
    for (std::size_t at = stem.find("__"); at != std::string::npos; at = stem.find("__", at + 1))
      if (wanted.count(stem.substr(at + 2))) {
        out[stem.substr(at + 2)].push_back(e.path());
        break;
      }
  }
  return out;
}

// The run's full draw of scenarios, from its config (the same draw every shard made).
std::vector<pipeline::Scenario> drawn_scenarios(const json& config) {
  return pipeline::make_scenarios(pipeline::scenario_kinds(config.at("kinds").get<std::vector<std::string>>()),
                                  config.at("scenarios").get<int>(), config.at("seed").get<std::uint64_t>());
}

std::vector<Scenario> load_scenarios(const std::vector<Shard>& shards, const std::vector<pipeline::Scenario>& drawn,
                                     std::size_t n_methods) {
  const std::size_t count = shards.size();
  std::vector<std::vector<std::string>> ids_of(count);
  for (std::size_t i = 0; i < drawn.size(); ++i) ids_of[i % count].push_back(drawn[i].id);
  std::vector<std::map<std::string, std::vector<fs::path>>> traces;
  for (std::size_t s = 0; s < count; ++s) traces.push_back(trace_files(shards[s].dir, ids_of[s]));
  std::vector<Scenario> out;
  std::string fingerprint;
  for (std::size_t i = 0; i < drawn.size(); ++i) {
    Scenario sc;
    sc.shard = &shards[i % count];
    sc.id = drawn[i].id;
    const fs::path rec = sc.shard->dir / "records" / (sc.id + ".json");
    if (!fs::is_regular_file(rec))
      refuse(rec.string() + " is missing: scenario " + std::to_string(i) + " belongs to shard " +
             std::to_string(sc.shard->index) + ", whose summary says it finished; rerun that shard with --resume");
    sc.record = read_json_file(rec);
    const std::string fp = sc.record.value("fingerprint", "");
    if (fingerprint.empty()) fingerprint = fp;
    if (fp != fingerprint || sc.record.value("scenario_id", "") != sc.id || !sc.record.contains("records") ||
        sc.record["records"].size() != n_methods)
      refuse(rec.string() + " was made with other settings than the first scenario's record (fingerprint, scenario "
                            "id or method count); rerun that shard with the run's command");
    const fs::path stream = sc.shard->dir / "records" / (sc.id + ".stream.npy");
    if (fs::exists(stream)) {
      try {
        sc.stream = data::read_npy<float>(stream.string()).data;
      } catch (const std::exception& e) {
        refuse(stream.string() + " is unreadable (" + e.what() + "); rerun that shard with --resume (it redoes the scenario)");
      }
    }
    if (const auto t = traces[i % count].find(sc.id); t != traces[i % count].end()) sc.traces = t->second;
    out.push_back(std::move(sc));
  }
  return out;
}

// The failure kinds of a scenario's records (transition_run.cpp's rule for extra traces).
std::set<std::string> failure_kinds(const json& record) {
  std::set<std::string> kinds;
  for (const auto& r : record["records"])
    if (!r.value("failure_reason", "").empty()) kinds.insert(pipeline::failure_kind(r.value("failure_reason", "")));
  return kinds;
}

// Per scenario: whether the merged run keeps its traces, by the rule an unsharded run applies as it goes.
std::vector<bool> traced_in_merge(const std::vector<Shard>& shards, const std::vector<pipeline::Scenario>& drawn,
                                  const std::vector<Scenario>& scenarios) {
  const int n = shards.front().summary["shard"].value("traces", 0);
  std::vector<bool> traced = pipeline::traced_scenarios(drawn, n);
  std::set<std::string> shown;
  for (std::size_t i = 0; i < scenarios.size(); ++i) {
    const std::set<std::string> kinds = failure_kinds(scenarios[i].record);
    bool new_kind = false;
    for (const auto& k : kinds) new_kind |= shown.count(k) == 0;
    traced[i] = traced[i] || (n > 0 && new_kind);
    if (traced[i]) shown.insert(kinds.begin(), kinds.end());
  }
  return traced;
}

void link_or_copy(const fs::path& from, const fs::path& to) {
  std::error_code ec;
  fs::create_hard_link(from, to, ec);  // finished results are never modified in place: sharing is safe
  if (ec) fs::copy_file(from, to);
}

// timing: the shards' sums (wall time: the longest shard, as they ran side by side).
json merged_timing(const std::vector<Shard>& shards) {
  double wall = 0, simulated = 0, sim_wall = 0, sim_cpu = 0;
  int resumed = 0;
  json per_shard = json::array();
  for (const Shard& s : shards) {
    const json& t = s.summary["timing"];
    wall = std::max(wall, t.value("wall_s", 0.0));
    simulated += t.value("simulated_s", 0.0);
    sim_wall += t.value("simulation_wall_s", 0.0);
    sim_cpu += t.value("simulation_cpu_s", 0.0);
    resumed += t.value("resumed_scenarios", 0);
    per_shard.push_back({{"index", s.index}, {"wall_s", t.value("wall_s", 0.0)},
                         {"hostname", s.summary.value("environment", json::object()).value("hostname", json())}});
  }
  return {{"wall_s", wall}, {"resumed_scenarios", resumed}, {"simulated_s", simulated}, {"simulation_wall_s", sim_wall},
          {"simulation_cpu_s", sim_cpu}, {"realtime_factor", sim_wall > 0 ? simulated / sim_wall : 0.0},
          {"realtime_factor_cpu", sim_cpu > 0 ? simulated / sim_cpu : 0.0}, {"shards", per_shard}};
}

}  // namespace merge_transitions_detail

using namespace merge_transitions_detail;

bool is_transitions_folder(const fs::path& dir) {
  if (fs::is_regular_file(dir / "summary.json")) {
    std::ifstream f(dir / "summary.json");
    try {
      return json::parse(f).value("kind", "") == "transitions";
    } catch (const std::exception&) {
      return false;
    }
  }
  return fs::is_directory(dir / "records") && fs::is_regular_file(dir / "latency.json");
}

void merge_transitions(const std::vector<std::string>& dirs, const std::string& out_text, bool allow_mixed_hardware,
                       bool quiet) {
  const std::vector<Shard> shards = load_shards(dirs, allow_mixed_hardware);
  const json& first = shards.front().summary;
  const std::vector<std::string> specs = first["config"].at("methods").get<std::vector<std::string>>();
  const std::vector<pipeline::Scenario> drawn = drawn_scenarios(first["config"]);
  const std::vector<Scenario> scenarios = load_scenarios(shards, drawn, specs.size());
  const std::vector<bool> traced = traced_in_merge(shards, drawn, scenarios);
  for (std::size_t i = 0; i < scenarios.size(); ++i)
    if (traced[i] && scenarios[i].traces.size() != specs.size())
      refuse(scenarios[i].shard->dir.string() + "/traces holds " + std::to_string(scenarios[i].traces.size()) +
             " trace(s) of scenario " + scenarios[i].id + ", which the merged run traces for each of its " +
             std::to_string(specs.size()) + " methods; rerun that shard");

  // The merged run's records, streams and hand-off queries, in scenario order (transition_run.cpp's collect).
  const std::int64_t dim = first["dataset"].at("dim").get<std::int64_t>();
  json records = json::array();
  std::vector<float> stream_rows, queries;
  std::vector<std::int64_t> starts;
  std::int64_t query_dim = 0;
  for (const Scenario& sc : scenarios) {
    for (const auto& r : sc.record["records"]) records.push_back(r);
    const json& q = sc.record["handoff_query"];
    if (q.is_array() && !q.empty()) {
      if (query_dim == 0) query_dim = static_cast<std::int64_t>(q.size());
      if (static_cast<std::int64_t>(q.size()) == query_dim)
        for (const auto& v : q) queries.push_back(v.get<float>());
    }
    if (!sc.stream.empty() && static_cast<std::int64_t>(sc.stream.size()) % dim == 0) {
      starts.push_back(static_cast<std::int64_t>(stream_rows.size()) / dim);
      stream_rows.insert(stream_rows.end(), sc.stream.begin(), sc.stream.end());
    }
  }
  std::vector<bool> exact;
  for (const auto& s : specs) exact.push_back(first["methods"].contains(s) && first["methods"][s].value("exact", false));
  json summaries = pipeline::summarise_methods(records, specs, exact, first["config"].at("kinds").get<std::vector<std::string>>(),
                                               "brute");
  for (const auto& s : specs)
    if (first["methods"].contains(s) && first["methods"][s].contains("build_s"))
      summaries[s]["build_s"] = first["methods"][s]["build_s"];  // a timing: shard 0's build

  json doc = first;
  doc.erase("streams");
  doc.erase("simulated_queries");
  doc["timing"] = merged_timing(shards);
  doc["shard"] = {{"index", 0}, {"count", 1}, {"traces", first["shard"].value("traces", 0)}, {"merged_from", shards.size()}};
  doc["methods"] = summaries;
  doc["scenarios"] = records;

  const fs::path out = fs::absolute(out_text);
  const fs::path tmp = out.string() + ".tmp-" + std::to_string(::getpid());
  fs::remove_all(tmp);
  try {
    const pipeline::TransitionStore store(tmp, true, true);
    for (std::size_t i = 0; i < scenarios.size(); ++i) {
      const Scenario& sc = scenarios[i];
      const fs::path rec_dir = sc.shard->dir / "records";
      if (fs::exists(rec_dir / (sc.id + ".stream.npy")))
        link_or_copy(rec_dir / (sc.id + ".stream.npy"), tmp / "records" / (sc.id + ".stream.npy"));
      link_or_copy(rec_dir / (sc.id + ".json"), tmp / "records" / (sc.id + ".json"));
      if (traced[i])
        for (const auto& t : sc.traces) link_or_copy(t, tmp / "traces" / t.filename());
    }
    if (fs::exists(shards.front().dir / "latency.json"))
      link_or_copy(shards.front().dir / "latency.json", tmp / "latency.json");  // every shard charged the same (config)
    store.write_query_files(stream_rows, starts, dim, queries, query_dim,
                            first["config"].value("handoff_search_hz", 0.0), doc);
    store.write_summary(doc);
    if (out.has_parent_path()) fs::create_directories(out.parent_path());
    fs::rename(tmp, out);
  } catch (...) {
    fs::remove_all(tmp);
    throw;
  }
  if (!quiet)
    std::fprintf(stderr, "posebench results merge: wrote %s (%zu scenarios x %zu methods from %zu transitions shards)\n",
                 out_text.c_str(), scenarios.size(), specs.size(), shards.size());
}

}  // namespace posebench::cli
