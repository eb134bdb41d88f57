#include "bench/harness/config.h"

#include "bench/harness/data_access.h"
#include "datasets_tools/json_input.h"
#include "datasets_tools/limits.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <set>
#include <thread>

namespace posebench::bench {
namespace {

using nlohmann::json;

[[noreturn]] void fail(const std::string& where, const std::string& what) {
  throw ConfigError(where + ": " + what);
}

void check_keys(const json& j, const std::string& where, const std::set<std::string>& allowed) {
  if (!j.is_object()) fail(where, "expected a JSON object, got " + std::string(j.type_name()));
  for (const auto& [key, value] : j.items()) {
    if (!allowed.count(key)) {
      std::string names;
      for (const auto& a : allowed) names += (names.empty() ? "" : ", ") + a;
      fail(where, "unknown key '" + key + "'; valid keys: " + names);
    }
  }
}

std::string get_string(const json& j, const std::string& key, const std::string& where) {
  if (!j.contains(key)) fail(where, "missing '" + key + "'");
  if (!j[key].is_string()) fail(where + "." + key, "expected a string");
  return j[key].get<std::string>();
}

std::int64_t get_int(const json& j, const std::string& key, const std::string& where, std::int64_t lo,
                     std::int64_t hi, std::int64_t fallback) {
  if (!j.contains(key)) return fallback;
  const json& v = j[key];
  if (!v.is_number_integer()) fail(where + "." + key, "expected an integer, got " + v.dump());
  const auto x = v.get<std::int64_t>();
  if (x < lo || x > hi)
    fail(where + "." + key, "must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], got " +
                                std::to_string(x));
  return x;
}

std::vector<std::string> get_string_list(const json& j, const std::string& key, const std::string& where) {
  std::vector<std::string> out;
  if (!j.contains(key)) return out;
  if (!j[key].is_array()) fail(where + "." + key, "expected a list of strings");
  for (std::size_t i = 0; i < j[key].size(); ++i) {
    if (!j[key][i].is_string()) fail(where + "." + key + "[" + std::to_string(i) + "]", "expected a string");
    out.push_back(j[key][i].get<std::string>());
  }
  return out;
}

// A parameter value as the registry expects it: text. Numbers keep their shortest JSON spelling.
std::string value_text(const json& v, const std::string& where) {
  if (v.is_string()) return v.get<std::string>();
  if (v.is_number() || v.is_boolean()) return v.dump();
  fail(where, "a parameter value must be a string, number or boolean, got " + v.dump());
}

bool looks_numeric(const std::string& s) {
  if (s.empty()) return false;
  char* end = nullptr;
  std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size();
}

const search::ParamInfo* find_param(const search::MethodInfo& info, const std::string& name) {
  for (const auto& p : info.params)
    if (p.name == name) return &p;
  return nullptr;
}

std::string param_list(const search::MethodInfo& info, search::ParamInfo::Kind kind) {
  std::string out;
  for (const auto& p : info.params)
    if (p.kind == kind) out += (out.empty() ? "" : ", ") + p.name + "=" + p.default_value;
  return out.empty() ? "(none)" : out;
}

// A value whose default is numeric must itself be numeric: catches "eps": "fast" before any work.
void check_value_type(const search::ParamInfo& p, const std::string& value, const std::string& where) {
  if (looks_numeric(p.default_value) && !looks_numeric(value))
    fail(where, "parameter '" + p.name + "' must be a number (default " + p.default_value + "), got '" +
                    value + "'");
}

std::vector<int> default_threads() {
  const int cores = std::max(1u, std::thread::hardware_concurrency());
  return cores > 1 ? std::vector<int>{1, cores} : std::vector<int>{1};
}

CrossConfig parse_cross(const json& j, const std::string& where, const std::vector<std::string>& known) {
  check_keys(j, where, {"set", "hold_out", "from", "from_build", "queries"});
  CrossConfig x;
  x.enabled = true;
  x.set = get_string(j, "set", where);
  if (x.set.empty() || x.set.find_first_of("/\\ ") != std::string::npos) fail(where + ".set", "bad query set name '" + x.set + "'");
  if (j.contains("hold_out") == j.contains("from"))
    fail(where, "give exactly one of \"hold_out\": {\"style\"|\"content\": value} or \"from\": dataset");
  if (j.contains("hold_out")) {
    const json& h = j["hold_out"];
    if (!h.is_object() || h.size() != 1 || !(h.contains("style") || h.contains("content")) || !h.begin()->is_string())
      fail(where + ".hold_out", "expected {\"style\": \"elderly\"} or {\"content\": \"run\"}, got " + h.dump());
    x.hold_out_field = h.begin().key();
    x.hold_out_value = h.begin()->get<std::string>();
    if (j.contains("from_build")) fail(where + ".from_build", "only with \"from\"");
  } else {
    x.from = get_string(j, "from", where);
    if (std::find(known.begin(), known.end(), x.from) == known.end()) fail(where + ".from", "unknown dataset '" + x.from + "'");
    if (j.contains("from_build")) {
      if (!j["from_build"].is_object()) fail(where + ".from_build", "expected an object of build options");
      x.from_build = j["from_build"];
    }
    (void)database_spec(x.from, x.from_build, where + ".from_build");
  }
  x.queries = get_int(j, "queries", where, 1, 100000000, 1000);
  return x;
}

// A dataset's name in the results (a config dataset's, a stream section's label): it names result files.
void check_dataset_label(const std::string& name, const std::string& where) {
  if (name.empty()) fail(where, "empty dataset name");
  if (name.find_first_of("/\\ ") != std::string::npos || name.find("__") != std::string::npos)
    fail(where, "dataset names may not contain '/', spaces or '__' (they name result files)");
}

DatasetConfig parse_dataset(const json& j, const std::string& where, const std::vector<std::string>& known,
                            const std::vector<std::string>& default_sets, std::int64_t default_max) {
  DatasetConfig d;
  if (j.is_string()) {
    d.name = j.get<std::string>();
  } else {
    check_keys(j, where, {"name", "source", "build", "path", "query_sets", "query_files", "max_queries", "cross"});
    d.name = get_string(j, "name", where);
    if (j.contains("source")) d.source = get_string(j, "source", where);
    if (j.contains("cross")) d.cross = parse_cross(j["cross"], where + ".cross", known);
    if (j.contains("build")) {
      if (!j["build"].is_object()) fail(where + ".build", "expected an object of build options");
      d.build = j["build"];
    }
    if (j.contains("path")) d.path = get_string(j, "path", where);
    d.query_sets = get_string_list(j, "query_sets", where);
    if (j.contains("query_files")) {
      if (!j["query_files"].is_object()) fail(where + ".query_files", "expected {\"name\": \"file.npy\", ...}");
      for (const auto& [name, file] : j["query_files"].items()) {
        if (!file.is_string()) fail(where + ".query_files." + name, "expected the path of a .npy file");
        d.query_files[name] = file.get<std::string>();
      }
    }
    d.max_queries = get_int(j, "max_queries", where, 0, 100000000, default_max);
  }
  // An explicit empty list on a dataset with a cross set: that set alone.
  const bool only_cross = j.is_object() && j.contains("query_sets") && d.cross.enabled;
  if (d.query_sets.empty() && !only_cross) d.query_sets = default_sets;
  if (d.source.empty()) d.source = d.name;
  if (d.cross.enabled) {
    if (d.query_files.count(d.cross.set)) fail(where + ".cross.set", "'" + d.cross.set + "' is also a query file");
    if (std::find(d.query_sets.begin(), d.query_sets.end(), d.cross.set) == d.query_sets.end())
      d.query_sets.push_back(d.cross.set);
  }
  for (const auto& [name, file] : d.query_files)
    if (std::find(d.query_sets.begin(), d.query_sets.end(), name) == d.query_sets.end()) d.query_sets.push_back(name);
  if (j.is_string()) d.max_queries = default_max;
  check_dataset_label(d.name, where + ".name");
  if (d.path.empty() && std::find(known.begin(), known.end(), d.source) == known.end()) {
    std::string names;
    for (const auto& k : known) names += (names.empty() ? "" : ", ") + k;
    fail(where + (d.source == d.name ? ".name" : ".source"),
         "unknown dataset '" + d.source + "'; known datasets: " + names +
             " (or give \"path\" to a prebuilt database folder, or \"source\" for a labelled copy)");
  }
  if (d.query_sets.empty()) fail(where, "no query sets (give \"query_sets\" here or at the top level)");
  (void)database_spec(d.source, d.build, where + ".build");  // unknown or mistyped build options
  for (const auto& s : d.query_sets)
    if (s.empty() || s.find_first_of("/\\ ") != std::string::npos) fail(where, "bad query set name '" + s + "'");
  return d;
}

// "methods": "all": every registered method (ours and the peers') at its example specs
// (MethodTraits::examples), in registry order; examples that share a build become one entry whose
// query sweep holds each example's query parameters once. (Every method declares examples; the
// harness tests' fixture methods, which declare none, are left out.)
std::vector<MethodConfig> all_methods(const std::string& where) {
  std::vector<MethodConfig> out;
  for (const search::MethodInfo& info : search::registered_methods())
    for (const std::string& spec : info.traits.examples) {
      MethodConfig m = parse_method(json(spec), where + " (example '" + spec + "')");
      const auto same = std::find_if(out.begin(), out.end(), [&](const MethodConfig& o) {
        return o.canonical_build_spec() == m.canonical_build_spec();
      });
      if (same == out.end()) {
        out.push_back(std::move(m));
        continue;
      }
      for (const search::ParamMap& point : m.query_sweep)
        if (std::find(same->query_sweep.begin(), same->query_sweep.end(), point) == same->query_sweep.end())
          same->query_sweep.push_back(point);
    }
  return out;
}

std::vector<MethodConfig> parse_methods(const json& j, const std::string& where) {
  if (j.is_string() && j.get<std::string>() == "all") return all_methods(where);
  if (!j.is_array() || j.empty()) fail(where, "expected a non-empty list of methods, or \"all\"");
  std::vector<MethodConfig> out;
  std::set<std::string> seen;
  for (std::size_t i = 0; i < j.size(); ++i) {
    const std::string w = where + "[" + std::to_string(i) + "]";
    MethodConfig m = parse_method(j[i], w);
    const std::string id = m.canonical_build_spec();
    if (!seen.insert(id).second)
      fail(w, "method '" + id + "' listed twice with the same build parameters; merge their query sweeps");
    out.push_back(std::move(m));
  }
  return out;
}

}  // namespace

json CrossConfig::to_json() const {
  if (!enabled) return nullptr;
  json j = {{"set", set}, {"queries", queries}};
  if (!hold_out_field.empty()) j["hold_out"] = {{hold_out_field, hold_out_value}};
  if (!from.empty()) j["from"] = from, j["from_build"] = from_build;
  return j;
}

std::string MethodConfig::canonical_build_spec() const { return search::canonical_spec(method, build); }

MethodConfig parse_method(const json& j, const std::string& where) {
  MethodConfig m;
  json entry = j.is_string() ? json{{"spec", j}} : j;
  check_keys(entry, where, {"spec", "query", "datasets", "max_queries"});
  m.spec = get_string(entry, "spec", where);
  search::ParsedSpec parsed;
  try {
    parsed = search::parse_spec(m.spec);
  } catch (const std::exception& e) {
    fail(where + ".spec", e.what());
  }
  const search::MethodInfo& info = search::method_info(parsed.method);
  m.method = parsed.method;
  m.library = info.library;
  m.build = parsed.build;

  // Query parameters written inside the spec are the base every sweep point starts from.
  search::ParamMap spec_query;
  {
    const auto open = m.spec.find('(');
    if (open != std::string::npos) {
      for (const auto& p : info.params)
        if (p.kind == search::ParamInfo::Kind::Query && m.spec.find(p.name + "=", open) != std::string::npos)
          spec_query[p.name] = parsed.query.at(p.name);
    }
  }
  for (const auto& [k, v] : m.build) check_value_type(*find_param(info, k), v, where + ".spec");

  if (entry.contains("query")) {
    const json& q = entry["query"];
    if (!q.is_array() || q.empty()) fail(where + ".query", "expected a non-empty list of parameter objects");
    for (std::size_t i = 0; i < q.size(); ++i) {
      const std::string w = where + ".query[" + std::to_string(i) + "]";
      if (!q[i].is_object()) fail(w, "expected an object such as {\"eps\": 0.2}");
      search::ParamMap point = spec_query;
      for (const auto& [key, value] : q[i].items()) {
        const search::ParamInfo* p = find_param(info, key);
        if (!p)
          fail(w, "unknown query parameter '" + key + "' for method '" + m.method +
                      "'; its query parameters: " + param_list(info, search::ParamInfo::Kind::Query));
        if (p->kind != search::ParamInfo::Kind::Query)
          fail(w, "'" + key + "' is a build parameter of '" + m.method +
                      "': put it in the spec (one method entry per build); its query parameters: " +
                      param_list(info, search::ParamInfo::Kind::Query));
        point[key] = value_text(value, w + "." + key);
        check_value_type(*p, point[key], w);
      }
      if (std::find(m.query_sweep.begin(), m.query_sweep.end(), point) != m.query_sweep.end())
        fail(w, "duplicate query point");
      m.query_sweep.push_back(point);
    }
  } else {
    m.query_sweep.push_back(spec_query);
  }
  // Build values are checked by constructing the (unbuilt) index, and every sweep point by that index's
  // own make_query_params (the one home of each method's query rules, which need no built index): a
  // value that can never work, such as bbd eps=-1, fails here, not minutes later in a child process.
  std::unique_ptr<search::Index> unbuilt;
  try {
    unbuilt = info.factory(m.build);
  } catch (const std::exception& e) {
    fail(where + ".spec", std::string("bad build parameters for '") + m.canonical_build_spec() + "': " + e.what());
  }
  for (std::size_t i = 0; i < m.query_sweep.size(); ++i) {
    try {
      (void)unbuilt->make_query_params(m.query_sweep[i]);
    } catch (const std::exception& e) {
      fail(entry.contains("query") ? where + ".query[" + std::to_string(i) + "]" : where + ".spec",
           "bad query parameters for '" + m.canonical_build_spec() + "': " + e.what());
    }
  }
  m.only_datasets = get_string_list(entry, "datasets", where);
  if (entry.contains("max_queries") && entry["max_queries"].is_object()) {
    for (const auto& [ds, v] : entry["max_queries"].items()) {
      if (!v.is_number_integer() || v.get<std::int64_t>() < 1)
        fail(where + ".max_queries." + ds, "expected a positive integer, got " + v.dump());
      m.max_queries_by_dataset[ds] = v.get<std::int64_t>();
    }
  } else {
    m.max_queries = get_int(entry, "max_queries", where, 0, 100000000, 0);
  }
  return m;
}

std::vector<std::string> StreamsConfig::source_names() const {
  std::vector<std::string> out;
  const auto at = [&](double r, int every) {
    char buf[64];
    if (every > 1) std::snprintf(buf, sizeof buf, "@%ghz-every%d", r, every);
    else std::snprintf(buf, sizeof buf, "@%ghz", r);
    return std::string(buf);
  };
  for (double r : rates_hz)
    for (int n : intervals) out.push_back("heldout" + at(r, n));
  for (const auto& [by, value] : cross)
    for (double r : rates_hz)
      for (int n : intervals) out.push_back("cross-" + by + "-" + value + at(r, n));
  for (const auto& [name, dir] : folders) out.push_back("folder:" + name);
  return out;
}

namespace {
// The database a sweep section (scaling, streams) runs on: "dataset" (a catalogue name unless "path" is
// given), its "build" options and "path", checked the same way for every section.
template <class Section>
void parse_section_database(const json& s, const std::string& ws, const std::vector<std::string>& known_datasets,
                            Section& sc) {
  sc.dataset = get_string(s, "dataset", ws);
  if (s.contains("build")) {
    if (!s["build"].is_object()) fail(ws + ".build", "expected an object of build options");
    sc.build = s["build"];
  }
  if (s.contains("path")) sc.path = get_string(s, "path", ws);
  (void)database_spec(sc.dataset, sc.build, ws + ".build");
  if (sc.path.empty() && std::find(known_datasets.begin(), known_datasets.end(), sc.dataset) == known_datasets.end())
    fail(ws + ".dataset", "unknown dataset '" + sc.dataset + "'");
}

void parse_streams(const json& s, const std::string& ws, const std::vector<std::string>& known_datasets,
                   StreamsConfig& sc) {
  check_keys(s, ws, {"enabled", "name", "dataset", "build", "path", "rates_hz", "intervals", "trajectory_noise",
                     "folders", "max_clips", "baseline", "kinetic", "repeats", "methods", "cross"});
  sc.enabled = s.value("enabled", true);
  parse_section_database(s, ws, known_datasets, sc);
  if (s.contains("name")) {
    sc.name = get_string(s, "name", ws);
    check_dataset_label(sc.name, ws + ".name");
  }
  if (s.contains("intervals")) {
    if (!s["intervals"].is_array() || s["intervals"].empty())
      fail(ws + ".intervals", "expected a list of search intervals in frames, such as [1, 5, 10]");
    sc.intervals.clear();
    for (const auto& n : s["intervals"]) {
      if (!n.is_number_integer() || n.get<std::int64_t>() < 1 || n.get<std::int64_t>() > 1000)
        fail(ws + ".intervals", "intervals are whole frames in [1, 1000], got " + n.dump());
      if (std::find(sc.intervals.begin(), sc.intervals.end(), n.get<int>()) != sc.intervals.end())
        fail(ws + ".intervals", "interval " + n.dump() + " is listed twice");
      sc.intervals.push_back(n.get<int>());
    }
  }
  const bool motion_matching = sc.build.value("features", std::string("pose")) == "motion-matching";
  if (motion_matching) sc.trajectory_noise = data::TrajectoryNoise{};
  if (s.contains("trajectory_noise")) {
    const json& t = s["trajectory_noise"];
    const std::string wt = ws + ".trajectory_noise";
    if (!motion_matching && !(t.is_boolean() && !t.get<bool>()))
      fail(wt, "trajectory noise applies to motion-matching streams (build.features \"motion-matching\")");
    if (t.is_boolean()) {
      if (!t.get<bool>()) sc.trajectory_noise.reset();
    } else if (t.is_object()) {
      check_keys(t, wt, {"position_m", "direction_deg", "tau_s", "smooth", "seed"});
      const auto number = [&](const char* key, double hi, double& out) {
        if (!t.contains(key)) return;
        if (!t[key].is_number() || !(t[key].get<double>() >= 0) || t[key].get<double>() > hi)
          fail(wt + "." + key, "expected a number in [0, " + std::to_string(static_cast<int>(hi)) + "], got " + t[key].dump());
        out = t[key].get<double>();
      };
      number("position_m", 10, sc.trajectory_noise->position_m);
      number("direction_deg", 180, sc.trajectory_noise->direction_deg);
      number("tau_s", 60, sc.trajectory_noise->tau_s);
      sc.trajectory_noise->seed = static_cast<std::uint64_t>(get_int(t, "seed", wt, 0, INT64_MAX, 1));
      if (t.contains("smooth")) {
        if (!t["smooth"].is_boolean()) fail(wt + ".smooth", "expected true (a spring-smoothed stick) or false (jittery)");
        sc.trajectory_noise->smooth = t["smooth"].get<bool>();
      }
    } else {
      fail(wt, "expected false or {\"position_m\", \"direction_deg\", \"tau_s\", \"smooth\", \"seed\"}");
    }
  }
  if (s.contains("rates_hz")) {
    if (!s["rates_hz"].is_array()) fail(ws + ".rates_hz", "expected a list of frame rates such as [30, 60, 120]");
    for (const auto& r : s["rates_hz"]) {
      if (!r.is_number() || !(r.get<double>() > 0) || r.get<double>() > 10000)
        fail(ws + ".rates_hz", "rates must be numbers in (0, 10000] Hz, got " + r.dump());
      sc.rates_hz.push_back(r.get<double>());
    }
  }
  if (s.contains("folders")) {
    if (!s["folders"].is_object()) fail(ws + ".folders", "expected {\"name\": \"DIR\"} (DIR/streams/queries.npy, starts.npy)");
    for (const auto& [name, dir] : s["folders"].items()) {
      if (!dir.is_string()) fail(ws + ".folders." + name, "expected a folder path");
      sc.folders[name] = dir.get<std::string>();
    }
  }
  if (s.contains("cross")) {
    if (!s["cross"].is_array()) fail(ws + ".cross", "expected a list such as [{\"by\": \"style\", \"value\": \"exhausted\"}]");
    for (std::size_t i = 0; i < s["cross"].size(); ++i) {
      const json& e = s["cross"][i];
      const std::string wi = ws + ".cross[" + std::to_string(i) + "]";
      check_keys(e, wi, {"by", "value"});
      const std::string by = get_string(e, "by", wi), value = get_string(e, "value", wi);
      if (by != "style" && by != "content") fail(wi + ".by", "expected 'style' or 'content', got '" + by + "'");
      if (value.empty() || value.find_first_of("/@ ") != std::string::npos) fail(wi + ".value", "expected a label such as 'exhausted'");
      sc.cross.emplace_back(by, value);
    }
    if (!sc.cross.empty() && sc.rates_hz.empty()) fail(ws + ".cross", "cross splits are streamed at rates_hz: give rates_hz");
  }
  if (sc.rates_hz.empty() && sc.folders.empty()) fail(ws, "no stream sources: give rates_hz and/or folders");
  sc.max_clips = static_cast<int>(get_int(s, "max_clips", ws, 0, 1000000, 60));
  sc.repeats = static_cast<int>(get_int(s, "repeats", ws, 1, 100, 3));
  if (s.contains("baseline")) sc.baseline = get_string(s, "baseline", ws);
  try {
    if (!search::is_exact(sc.baseline)) fail(ws + ".baseline", "'" + sc.baseline + "' is not an exact method");
  } catch (const search::SearchError& e) {
    fail(ws + ".baseline", e.what());
  }
  if (s.contains("kinetic")) {
    if (!s["kinetic"].is_boolean()) fail(ws + ".kinetic", "expected true or false");
    sc.kinetic = s["kinetic"].get<bool>();
  }
  sc.methods = parse_methods(s.contains("methods") ? s["methods"] : json::array({"kdtree", "bbd(eps=0)"}), ws + ".methods");
}
}  // namespace

Config parse_config(const json& j, const std::string& file, const std::vector<std::string>& known_datasets) {
  Config c;
  c.file = file;
  c.raw = j;
  const std::string w = file;
  check_keys(j, w, {"name", "description", "k", "time_budget_s", "threads", "max_queries", "query_sets",
                    "datasets", "methods", "scaling", "streams", "index_cache", "interleave_brute"});
  if (j.contains("name")) c.name = get_string(j, "name", w);
  if (j.contains("index_cache")) {
    c.index_cache = get_string(j, "index_cache", w);
    if (c.index_cache.empty()) fail(w + ".index_cache", "expected a folder (leave the key out for no cache)");
  }
  c.k = static_cast<int>(get_int(j, "k", w, 1, 100, 10));  // query sets store 100 true neighbours
  if (j.contains("time_budget_s")) {
    if (!j["time_budget_s"].is_number() || !(j["time_budget_s"].get<double>() > 0))
      fail(w + ".time_budget_s", "expected a positive number of seconds");
    c.time_budget_s = j["time_budget_s"].get<double>();
  }
  if (j.contains("threads")) {
    if (!j["threads"].is_array() || j["threads"].empty()) fail(w + ".threads", "expected a list such as [1, 2]");
    for (const auto& t : j["threads"]) {
      if (!t.is_number_integer() || t.get<int>() < 1 || t.get<int>() > 1024)
        fail(w + ".threads", "thread counts must be integers in [1, 1024], got " + t.dump());
      c.threads.push_back(t.get<int>());
    }
    if (std::find(c.threads.begin(), c.threads.end(), 1) == c.threads.end())
      fail(w + ".threads", "must include 1 (single-thread throughput is always measured)");
    std::sort(c.threads.begin(), c.threads.end());
    c.threads.erase(std::unique(c.threads.begin(), c.threads.end()), c.threads.end());
  } else {
    c.threads = default_threads();
  }
  if (j.contains("interleave_brute")) {
    if (!j["interleave_brute"].is_boolean()) fail(w + ".interleave_brute", "expected true or false");
    c.interleave_brute = j["interleave_brute"].get<bool>();
  }
  c.max_queries = get_int(j, "max_queries", w, 0, 100000000, 1000);
  std::vector<std::string> default_sets = get_string_list(j, "query_sets", w);
  if (!j.contains("query_sets")) default_sets = {"heldout"};

  if (!j.contains("methods")) fail(w, "missing 'methods'");
  c.methods = parse_methods(j["methods"], w + ".methods");

  if (j.contains("datasets")) {
    if (!j["datasets"].is_array()) fail(w + ".datasets", "expected a list");
    std::set<std::string> names;
    for (std::size_t i = 0; i < j["datasets"].size(); ++i) {
      const std::string wi = w + ".datasets[" + std::to_string(i) + "]";
      c.datasets.push_back(parse_dataset(j["datasets"][i], wi, known_datasets, default_sets, c.max_queries));
      if (!names.insert(c.datasets.back().name).second) fail(wi, "dataset '" + c.datasets.back().name + "' listed twice");
    }
  }
  for (std::size_t i = 0; i < c.methods.size(); ++i)
    for (const auto& entry : c.methods[i].max_queries_by_dataset)  // no structured binding: clang 14 cannot capture one
      if (const std::string& d = entry.first;
          std::none_of(c.datasets.begin(), c.datasets.end(), [&](const DatasetConfig& x) { return x.name == d; }))
        fail(w + ".methods[" + std::to_string(i) + "].max_queries", "names dataset '" + d + "' that is not in 'datasets'");
  for (std::size_t i = 0; i < c.methods.size(); ++i)
    for (const auto& d : c.methods[i].only_datasets)
      if (std::none_of(c.datasets.begin(), c.datasets.end(), [&](const DatasetConfig& x) { return x.name == d; }))
        fail(w + ".methods[" + std::to_string(i) + "].datasets", "names dataset '" + d + "' that is not in 'datasets'");

  if (j.contains("scaling")) {
    const std::string ws = w + ".scaling";
    const json& s = j["scaling"];
    check_keys(s, ws, {"enabled", "dataset", "build", "path", "sizes", "query_set", "max_queries", "seed", "methods",
                       "cross"});
    ScalingConfig& sc = c.scaling;
    sc.enabled = s.value("enabled", true);
    parse_section_database(s, ws, known_datasets, sc);
    if (!s.contains("sizes") || !s["sizes"].is_array() || s["sizes"].empty())
      fail(ws + ".sizes", "expected a non-empty list of database sizes");
    for (const auto& n : s["sizes"]) {
      if (!n.is_number_integer() || n.get<std::int64_t>() < 1) fail(ws + ".sizes", "sizes must be positive integers");
      sc.sizes.push_back(n.get<std::int64_t>());
    }
    if (s.contains("query_set")) sc.query_set = get_string(s, "query_set", ws);
    sc.max_queries = get_int(s, "max_queries", ws, 1, 100000000, 200);
    sc.seed = static_cast<std::uint64_t>(get_int(s, "seed", ws, 0, INT64_MAX, 1));
    sc.methods = s.contains("methods") ? parse_methods(s["methods"], ws + ".methods") : c.methods;
    if (s.contains("cross")) {
      sc.cross = parse_cross(s["cross"], ws + ".cross", known_datasets);
      if (!sc.cross.from.empty())
        fail(ws + ".cross", "scaling takes only a \"hold_out\" cross set (its clips leave every size's base)");
      if (sc.cross.set == sc.query_set) fail(ws + ".cross.set", "the cross set needs a name other than query_set's");
    }
  }
  if (j.contains("streams")) {
    const json& s = j["streams"];
    if (!s.is_object() && !(s.is_array() && !s.empty()))
      fail(w + ".streams", "expected a stream section {\"dataset\": ..., \"rates_hz\": ...} or a non-empty list of them");
    const bool one = s.is_object();
    for (std::size_t i = 0; i < (one ? 1 : s.size()); ++i) {
      StreamsConfig sc;
      parse_streams(one ? s : s[i], w + ".streams" + (one ? std::string() : "[" + std::to_string(i) + "]"),
                    known_datasets, sc);
      c.streams.push_back(std::move(sc));
    }
  }
  if (c.datasets.empty() && !c.scaling.enabled &&
      std::none_of(c.streams.begin(), c.streams.end(), [](const StreamsConfig& s) { return s.enabled; }))
    fail(w, "no datasets, no scaling and no streams section: nothing to run");
  return c;
}

std::size_t result_buffer_bytes(std::int64_t m, std::int64_t k) {
  constexpr std::uint64_t per_neighbour = sizeof(std::int64_t) + sizeof(float);  // one id, one distance
  std::uint64_t cells = 0, bytes = 0;
  const bool overflow = m < 0 || k < 0 ||
                        __builtin_mul_overflow(static_cast<std::uint64_t>(m), static_cast<std::uint64_t>(k), &cells) ||
                        __builtin_mul_overflow(cells, per_neighbour, &bytes);
  if (overflow || bytes > kMaxResultBytes) {
    const std::uint64_t max_k = m > 0 ? kMaxResultBytes / per_neighbour / static_cast<std::uint64_t>(m) : 0;
    throw ConfigError("k = " + std::to_string(k) + " for m = " + std::to_string(m) + " queries needs " +
                      (overflow ? std::string("more than 2^64") : std::to_string(bytes)) +
                      " bytes of result ids and distances (12 per neighbour), over the limit of " +
                      std::to_string(kMaxResultBytes) + " bytes; k > n is allowed (the tail is padded with -1), "
                      "but with " + std::to_string(m) + " queries k may be at most " + std::to_string(max_k));
  }
  return static_cast<std::size_t>(bytes);
}

Config load_config(const std::string& path) {
  json j;
  try {  // a size cap (docs/limits.md) and no duplicate keys (the last one would win silently)
    j = data::parse_json_unique_keys(data::read_file_capped(path, data::limits::kMaxConfigBytes, "config"), path,
                                     /*ignore_comments=*/true);
  } catch (const data::DataError& e) {  // unreadable, too large, not JSON, or a key given twice
    throw ConfigError(e.what());
  }
  return parse_config(j, path, known_datasets());
}

}  // namespace posebench::bench
