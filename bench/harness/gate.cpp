#include "bench/harness/gate.h"

#include <algorithm>
#include <cstdio>
#include <map>
#include <sstream>
#include <stdexcept>

#include "bench/harness/environment.h"
#include "bench/harness/results.h"

using nlohmann::json;

namespace posebench::bench {
namespace {

// Whether a record's or entry's distance guarantee held: "guarantee_held", or "bbd_guarantee_held" in
// files written before every bounded method was checked. null when the record has neither.
json guarantee_held(const json& r) {
  if (r.contains("guarantee_held")) return r["guarantee_held"];
  if (r.contains("bbd_guarantee_held")) return r["bbd_guarantee_held"];
  return nullptr;
}

std::string fmt(double v, int prec) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", prec, v);
  return buf;
}

// Entries are named by the spec as the config wrote it plus the query point, not by the canonical
// spec: a changed default (say kdtree's leaf size) is then compared against the old default's
// figures, which is what a CI gate is for.
std::string entry_key(const json& e) {
  std::string key = e.value("dataset", "?") + "/" + e.value("query_set", "?") + " " + e.value("entry", e.value("spec", "?"));
  return key;
}

std::string entry_name(const json& r) {
  const std::string spec = r.contains("config_spec") && r["config_spec"].is_string() ? r["config_spec"].get<std::string>()
                                                                                      : r.value("spec", "?");
  const std::string label = r.value("query_label", "default");
  return label == "default" ? spec : spec + " [" + label + "]";
}

double number_or(const json& j, const char* key, double fallback) {
  return j.contains(key) && j[key].is_number() ? j[key].get<double>() : fallback;
}

}  // namespace

json GateTolerances::to_json() const {
  return {{"speedup_rel_drop", speedup_rel_drop},
          {"recall_abs_drop", recall_abs_drop},
          {"dist_ratio_abs_rise", dist_ratio_abs_rise}};
}

GateTolerances GateTolerances::from_json(const json& j) {
  GateTolerances t;
  if (!j.is_object()) return t;
  t.speedup_rel_drop = number_or(j, "speedup_rel_drop", t.speedup_rel_drop);
  t.recall_abs_drop = number_or(j, "recall_abs_drop", t.recall_abs_drop);
  t.dist_ratio_abs_rise = number_or(j, "dist_ratio_abs_rise", t.dist_ratio_abs_rise);
  return t;
}

json gate_figures(const std::vector<json>& records) {
  // Speed is compared in CPU-time throughput (qps_cpu) when the records have it: it leaves out the time
  // the process spent descheduled, which on a loaded machine differs from one run to the next.
  auto speed = [](const json& r) {
    if (r.contains("qps_cpu") && r["qps_cpu"].is_number()) return r["qps_cpu"].get<double>();
    return r.contains("qps") && r["qps"].is_number() ? r["qps"].get<double>() : 0.0;
  };
  std::map<std::string, double> brute_qps;  // dataset/query_set -> speed of brute
  for (const auto& r : records)
    if (r.value("method", "") == "brute" && r.value("status", "") == "ok" && speed(r) > 0)
      brute_qps[r.value("dataset", "") + "/" + r.value("query_set", "")] = speed(r);
  json out = json::array();
  for (const auto& r : records) {
    json e;
    e["dataset"] = r.value("dataset", "");
    e["query_set"] = r.value("query_set", "");
    e["entry"] = entry_name(r);
    e["spec"] = r.value("spec", "");
    e["method"] = r.value("method", "");
    e["status"] = r.value("status", "failed");
    const bool ok = e["status"] == "ok";
    auto it = brute_qps.find(r.value("dataset", "") + "/" + r.value("query_set", ""));
    e["speedup_vs_brute"] = ok && it != brute_qps.end() && speed(r) > 0 ? json(speed(r) / it->second) : json(nullptr);
    e["recall_at_k"] = ok ? json(r.value("recall_at_k", 0.0)) : json(nullptr);
    e["mean_dist_ratio"] = ok ? json(r.value("mean_dist_ratio", 0.0)) : json(nullptr);
    if (const json held = guarantee_held(r); !held.is_null()) e["guarantee_held"] = held;
    out.push_back(e);
  }
  return out;
}

json make_baseline(const std::vector<json>& records, const GateTolerances& tol) {
  json entries = gate_figures(records);
  for (const auto& e : entries)
    if (e["status"] != "ok") throw std::runtime_error("cannot make a baseline: '" + entry_key(e) + "' failed");
  json b;
  b["schema_version"] = kResultSchemaVersion;
  b["kind"] = "gate-baseline";
  b["tolerances"] = tol.to_json();
  b["environment"] = environment_json();
  b["entries"] = entries;
  return b;
}

GateResult compare_with_baseline(const json& baseline, const std::vector<json>& records) {
  if (baseline.value("kind", "") != "gate-baseline")
    throw std::runtime_error("baseline file is not a gate baseline (kind \"gate-baseline\")");
  if (baseline.value("schema_version", -1) != kResultSchemaVersion)
    throw std::runtime_error("baseline schema_version " + baseline.value("schema_version", json(nullptr)).dump() +
                             " is not " + std::to_string(kResultSchemaVersion));
  const GateTolerances tol = GateTolerances::from_json(baseline.value("tolerances", json::object()));
  const json now_entries = gate_figures(records);
  std::map<std::string, json> now;
  for (const auto& e : now_entries) now[entry_key(e)] = e;

  GateResult res;
  auto add = [&](const std::string& entry, const std::string& metric, const std::string& b, const std::string& n,
                 const std::string& t, bool ok) {
    res.rows.push_back({entry, metric, b, n, t, ok, false});
    if (!ok) ++res.regressions;
  };
  std::map<std::string, bool> seen;
  for (const auto& be : baseline.value("entries", json::array())) {
    const std::string key = entry_key(be);
    seen[key] = true;
    auto it = now.find(key);
    if (it == now.end()) {
      add(key, "status", "ok", "missing", "must be present", false);
      continue;
    }
    const json& ne = it->second;
    if (ne["status"] != "ok") {
      add(key, "status", "ok", "failed", "must be ok", false);
      continue;
    }
    if (be["method"] != "brute" && be["speedup_vs_brute"].is_number()) {
      const double b = be["speedup_vs_brute"].get<double>();
      if (!ne["speedup_vs_brute"].is_number()) {
        add(key, "speedup_vs_brute", fmt(b, 2) + "x", "no brute", "brute in same run", false);
      } else {
        const double n = ne["speedup_vs_brute"].get<double>();
        add(key, "speedup_vs_brute", fmt(b, 2) + "x", fmt(n, 2) + "x",
            ">= " + fmt(b * (1 - tol.speedup_rel_drop), 2) + "x (-" + fmt(100 * tol.speedup_rel_drop, 0) + "%)",
            n >= b * (1 - tol.speedup_rel_drop));
      }
    }
    if (be["recall_at_k"].is_number()) {
      const double b = be["recall_at_k"].get<double>(), n = ne["recall_at_k"].get<double>();
      add(key, "recall_at_k", fmt(b, 4), fmt(n, 4), ">= " + fmt(b - tol.recall_abs_drop, 4),
          n >= b - tol.recall_abs_drop - 1e-12);
    }
    if (be["mean_dist_ratio"].is_number()) {
      const double b = be["mean_dist_ratio"].get<double>(), n = ne["mean_dist_ratio"].get<double>();
      add(key, "mean_dist_ratio", fmt(b, 4), fmt(n, 4), "<= " + fmt(b + tol.dist_ratio_abs_rise, 4),
          n <= b + tol.dist_ratio_abs_rise + 1e-12);
    }
    if (guarantee_held(be) == true) {
      const bool held = guarantee_held(ne) == true;
      add(key, "guarantee", "held", held ? "held" : "VIOLATED", "must hold", held);
    }
  }
  for (const auto& e : now_entries) {
    const std::string key = entry_key(e);
    if (seen.count(key)) continue;
    GateRow row{key, "status", "-", e.value("status", "?"), "not in baseline", true, true};
    res.rows.push_back(row);
  }
  return res;
}

std::string format_gate_table(const GateResult& r) {
  const std::vector<std::string> head = {"entry", "metric", "baseline", "now", "tolerance", "verdict"};
  std::vector<std::vector<std::string>> rows;
  for (const auto& g : r.rows)
    rows.push_back({g.entry, g.metric, g.baseline, g.now, g.tolerance,
                    g.informational ? "new" : (g.ok ? "OK" : "REGRESSED")});
  std::vector<std::size_t> w(head.size());
  for (std::size_t c = 0; c < head.size(); ++c) {
    w[c] = head[c].size();
    for (const auto& row : rows) w[c] = std::max(w[c], row[c].size());
  }
  std::ostringstream out;
  auto line = [&](const std::vector<std::string>& cells) {
    for (std::size_t c = 0; c < cells.size(); ++c) {
      out << cells[c];
      if (c + 1 < cells.size()) out << std::string(w[c] - cells[c].size() + 2, ' ');
    }
    out << "\n";
  };
  line(head);
  std::vector<std::string> rule;
  for (auto x : w) rule.push_back(std::string(x, '-'));
  line(rule);
  for (const auto& row : rows) line(row);
  const int checks = static_cast<int>(std::count_if(r.rows.begin(), r.rows.end(), [](const GateRow& g) { return !g.informational; }));
  out << "\n" << (r.passed() ? "gate PASSED: " : "gate FAILED: ") << r.regressions << " regression(s) in " << checks
      << " checks\n";
  return out.str();
}

}  // namespace posebench::bench
