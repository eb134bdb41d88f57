// Plan: a Config becomes an ordered list of runs (datasets × methods, then scaling sizes × methods),
// each with its result-file stem and signature; shards select runs by index; resume asks whether a
// run's result file already holds everything its signature plans. No measurement, no forking.
#include "bench/harness/plan.h"

#include <algorithm>
#include <filesystem>
#include <map>

#include "bench/harness/results.h"
#include "bench/harness/run_steps.h"
#include "datasets_tools/sha256.h"

namespace fs = std::filesystem;
using nlohmann::json;

namespace posebench::bench {
namespace detail {

json signature_json(const PlannedRun& r, const Config& c) {
  json sweep = json::array();
  for (const auto& q : r.method.query_sweep) sweep.push_back(params_json(q));
  json sig = {{"dataset", r.dataset},     {"build", r.build},           {"path", r.path}, {"query_files", r.query_files},
              {"spec", r.method.canonical_build_spec()}, {"query_sets", r.query_sets},
              {"max_queries", r.max_queries}, {"sweep", sweep},         {"k", c.k},
              {"threads", c.threads},     {"scale_size", r.scale_size}, {"scale_seed", r.scale_seed}};
  if (r.stream) {
    const StreamsConfig& s = c.streams.at(static_cast<std::size_t>(r.stream_section));
    sig["stream"] = {{"folders", s.folders}, {"cross", s.cross}, {"max_clips", s.max_clips},
                     {"baseline", s.baseline},
                     {"kinetic", s.kinetic},
                     {"repeats", s.repeats}};
    // Only when set: result folders of pose streams from before intervals and noise existed still resume.
    if (s.trajectory_noise) sig["stream"]["trajectory_noise"] = s.trajectory_noise->to_json();
  }
  if (r.cross.enabled) sig["cross"] = r.cross.to_json();  // absent otherwise: older result folders still resume
  if (c.interleave_brute && !r.stream) sig["interleave_brute"] = true;  // likewise
  if (r.source_dataset != r.dataset && r.scale_of.empty()) sig["source"] = r.source_dataset;
  return sig;
}

// The (query set, query label) pairs a run's records must cover, from its signature.
std::set<std::pair<std::string, std::string>> expected_points(const json& signature) {
  std::set<std::pair<std::string, std::string>> out;
  for (const auto& qs : signature.at("query_sets"))
    for (const auto& q : signature.at("sweep")) {
      search::ParamMap m;
      for (const auto& [k, v] : q.items()) m[k] = v.get<std::string>();
      out.insert({qs.get<std::string>(), query_label(m)});
    }
  return out;
}

}  // namespace detail

using detail::expected_points;
using detail::kRawFiles;
using detail::signature_json;

std::vector<PlannedRun> plan_runs(const Config& c) {
  std::vector<PlannedRun> runs;
  for (const auto& d : c.datasets)
    for (const auto& m : c.methods) {
      if (!m.only_datasets.empty() &&
          std::find(m.only_datasets.begin(), m.only_datasets.end(), d.name) == m.only_datasets.end())
        continue;
      PlannedRun r;
      r.dataset = d.name;
      r.source_dataset = d.source;
      r.cross = d.cross;
      r.build = d.build;
      r.path = d.path;
      r.query_sets = d.query_sets;
      r.query_files = d.query_files;
      r.max_queries = d.max_queries;
      if (const std::int64_t cap = m.query_cap(d.name); cap > 0)
        r.max_queries = r.max_queries > 0 ? std::min(r.max_queries, cap) : cap;
      r.method = m;
      runs.push_back(std::move(r));
    }
  if (c.scaling.enabled) {
    std::vector<std::int64_t> sizes = c.scaling.sizes;
    std::sort(sizes.begin(), sizes.end());
    sizes.erase(std::unique(sizes.begin(), sizes.end()), sizes.end());
    // With a cross set the bases lack its clips: named apart ("all-xstyle@1000000"), so results and figures
    // never mix them with the full database's sizes.
    const std::string scaled = c.scaling.dataset + (c.scaling.cross.enabled ? "-" + c.scaling.cross.set : "");
    for (std::int64_t n : sizes)
      for (const auto& m : c.scaling.methods) {
        PlannedRun r;
        r.dataset = scaled + "@" + std::to_string(n);
        r.source_dataset = c.scaling.dataset;
        r.scale_of = scaled;
        r.scale_size = n;
        r.scale_seed = c.scaling.seed;
        r.build = c.scaling.build;
        r.path = c.scaling.path;
        r.query_sets = {c.scaling.query_set};
        if (c.scaling.cross.enabled) {
          r.cross = c.scaling.cross;
          r.query_sets.push_back(c.scaling.cross.set);
        }
        r.max_queries = c.scaling.max_queries;
        if (const std::int64_t cap = m.query_cap(r.dataset); cap > 0) r.max_queries = std::min(r.max_queries, cap);
        r.method = m;
        runs.push_back(std::move(r));
      }
  }
  for (std::size_t si = 0; si < c.streams.size(); ++si) {
    const StreamsConfig& s = c.streams[si];
    if (!s.enabled) continue;
    for (const auto& m : s.methods) {
      PlannedRun r;
      r.dataset = s.label();
      r.source_dataset = s.dataset;
      r.build = s.build;
      r.path = s.path;
      r.query_sets = s.source_names();  // the intervals are in the names, hence in the signature
      r.method = m;
      r.stream = true;
      r.stream_section = static_cast<int>(si);
      runs.push_back(std::move(r));
    }
  }
  std::map<std::string, std::string> stems;
  for (std::size_t i = 0; i < runs.size(); ++i) {
    auto& r = runs[i];
    r.index = static_cast<int>(i);
    r.stem = (r.stream ? "stream-" : "") + run_stem(r.dataset, r.method.canonical_build_spec());
    const std::string id = (r.stream ? "stream " : "") + r.dataset + " " + r.method.canonical_build_spec();
    auto [it, fresh] = stems.emplace(r.stem, id);
    if (!fresh)
      throw ConfigError(c.file + ": runs '" + it->second + "' and '" + id + "' would share the result file '" +
                        r.stem + ".json'");
    r.signature = signature_json(r, c).dump();
  }
  return runs;
}

std::vector<PlannedRun> select_shard(const std::vector<PlannedRun>& runs, int shard, int count) {
  if (count < 1 || shard < 0 || shard >= count)
    throw std::invalid_argument("shard " + std::to_string(shard) + "/" + std::to_string(count) +
                                ": expected 0 <= I < N");
  std::vector<PlannedRun> out;
  for (const auto& r : runs)
    if (r.index % count == shard) out.push_back(r);
  return out;
}

std::string run_file_incomplete(const std::string& file, const std::string& signature, bool allow_failed) {
  if (!fs::exists(file)) return "no result file";
  try {
    const json j = read_json(file);
    if (j.value("schema_version", -1) != kResultSchemaVersion || j.value("kind", "") != "search-run")
      return "not a search-run file of schema_version 1";
    if (!j.value("complete", false)) return "not marked complete";
    if (j.value("signature", "") != signature) return "the config changed";
    if (!allow_failed && j.value("status", "") != "ok") return "failed (--retry-failed)";
    // Every planned sweep point once, and every ok record's raw files as they were written.
    const json& records = j.at("records");
    if (!j.contains("n_records") || j["n_records"] != records.size())
      return "holds " + std::to_string(records.size()) + " records, the file says " + j.value("n_records", json()).dump();
    std::set<std::pair<std::string, std::string>> want = expected_points(json::parse(signature)), have;
    for (const auto& rec : records) {
      const std::pair<std::string, std::string> point{rec.value("query_set", ""), rec.value("query_label", "")};
      if (!want.count(point)) return "unexpected record " + point.first + " " + point.second;
      if (!have.insert(point).second) return "duplicate record " + point.first + " " + point.second;
      if (rec.value("status", "") != "ok") continue;
      if (!rec.contains("raw") || !rec.contains("raw_sha256")) return "record " + point.first + " " + point.second + " has no raw checksums";
      const fs::path raw = fs::path(file).parent_path().parent_path() / rec["raw"].get<std::string>();
      for (const char* f : kRawFiles) {
        const fs::path p = raw / f;
        if (!fs::exists(p)) return "raw file " + p.string() + " is missing";
        if (data::sha256_file(p.string()) != rec["raw_sha256"].value(f, "")) return "raw file " + p.string() + " changed";
      }
    }
    if (have.size() != want.size())
      return std::to_string(want.size() - have.size()) + " of " + std::to_string(want.size()) + " records missing";
    return "";
  } catch (const std::exception& e) {
    return std::string("unreadable: ") + e.what();
  }
}

bool run_file_complete(const std::string& file, const std::string& signature, bool allow_failed) {
  return run_file_incomplete(file, signature, allow_failed).empty();
}

}  // namespace posebench::bench
