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
          {"speedup_rel_drop_other_cpu", speedup_rel_drop_other_cpu},
          {"recall_abs_drop", recall_abs_drop},
          {"dist_ratio_abs_rise", dist_ratio_abs_rise}};
}

GateTolerances GateTolerances::from_json(const json& j) {
  GateTolerances t;
  if (!j.is_object()) return t;
  t.speedup_rel_drop = number_or(j, "speedup_rel_drop", t.speedup_rel_drop);
  t.speedup_rel_drop_other_cpu = number_or(j, "speedup_rel_drop_other_cpu", t.speedup_rel_drop_other_cpu);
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
    e["library"] = r.value("library", "posebench");
    e["status"] = r.value("status", "failed");
    const bool ok = e["status"] == "ok";
    auto it = brute_qps.find(r.value("dataset", "") + "/" + r.value("query_set", ""));
    if (ok && r.contains("speedup_vs_brute_interleaved") && r["speedup_vs_brute_interleaved"].is_number()) {
      e["speedup_vs_brute"] = r["speedup_vs_brute_interleaved"];
      e["speedup_timing"] = "interleaved";
    } else {
      e["speedup_vs_brute"] = ok && it != brute_qps.end() && speed(r) > 0 ? json(speed(r) / it->second) : json(nullptr);
      e["speedup_timing"] = "separate";
    }
    e["recall_at_k"] = ok ? json(r.value("recall_at_k", 0.0)) : json(nullptr);
    e["mean_dist_ratio"] = ok ? json(r.value("mean_dist_ratio", 0.0)) : json(nullptr);
    if (const json held = guarantee_held(r); !held.is_null()) e["guarantee_held"] = held;
    out.push_back(e);
  }
  return out;
}

json make_baseline(const std::vector<json>& records, const GateTolerances& tol, const json& machine) {
  json entries = gate_figures(records);
  for (const auto& e : entries)
    if (e["status"] != "ok") throw std::runtime_error("cannot make a baseline: '" + entry_key(e) + "' failed");
  json b;
  b["schema_version"] = kResultSchemaVersion;
  b["kind"] = "gate-baseline";
  b["tolerances"] = tol.to_json();
  b["environments"] = json::array({machine.is_null() ? environment_json() : machine});
  b["entries"] = entries;
  return b;
}

json merge_baselines(const json& old_baseline, const json& fresh) {
  json out = fresh;
  std::map<std::string, json> old;
  for (const auto& e : old_baseline.value("entries", json::array())) old[entry_key(e)] = e;
  for (auto& e : out["entries"]) {
    auto it = old.find(entry_key(e));
    if (it == old.end()) continue;
    const json& o = it->second;
    auto weaker = [&](const char* key, bool lower) {
      if (!e[key].is_number() || !o.contains(key) || !o[key].is_number()) return;
      const double a = e[key].get<double>(), b = o[key].get<double>();
      e[key] = lower ? std::min(a, b) : std::max(a, b);
    };
    if (o.value("speedup_timing", "separate") == e.value("speedup_timing", "separate")) weaker("speedup_vs_brute", true);
    weaker("recall_at_k", true);
    weaker("mean_dist_ratio", false);
  }
  // One environment per machine kind (CPU signature and SIMD level): the newest recording of it.
  json envs = json::array();
  for (const auto& env : old_baseline.value("environments", json::array()))
    if (!machine_in_baseline(fresh, env)) envs.push_back(env);
  for (const auto& env : fresh["environments"]) envs.push_back(env);
  out["environments"] = envs;
  return out;
}

bool machine_in_baseline(const json& baseline, const json& machine) {
  if (!machine.is_object() || !machine.contains("cpu_signature")) return false;
  for (const auto& env : baseline.value("environments", json::array()))
    if (env.value("cpu_signature", "") == machine["cpu_signature"] && env.value("simd", "") == machine.value("simd", "?"))
      return true;
  return false;
}

GateResult compare_with_baseline(const json& baseline, const std::vector<json>& records, const json& machine) {
  if (baseline.value("kind", "") != "gate-baseline")
    throw std::runtime_error("baseline file is not a gate baseline (kind \"gate-baseline\")");
  if (baseline.value("schema_version", -1) != kResultSchemaVersion)
    throw std::runtime_error("baseline schema_version " + baseline.value("schema_version", json(nullptr)).dump() +
                             " is not " + std::to_string(kResultSchemaVersion));
  const GateTolerances tol = GateTolerances::from_json(baseline.value("tolerances", json::object()));
  const json now_entries = gate_figures(records);
  GateResult res;
  // A CPU the baseline was not recorded on moves ratios to brute by more than noise does: our methods
  // get the wider tolerance, and peers, whose kernels the libraries pick per CPU, are shown, not gated.
  const bool recorded = machine.is_null() || machine_in_baseline(baseline, machine);
  if (!recorded)
    res.note = "this CPU (" + machine.value("cpu_signature", std::string("unknown")) + ", " +
               machine.value("simd", std::string("?")) +
               ") is not among the baseline's environments: our methods' speed-ups are held to -" +
               fmt(100 * tol.speedup_rel_drop_other_cpu, 0) +
               "%, peers' speed-ups are shown, not gated. To gate this CPU like the others: posebench gate "
               "--results DIR --write-baseline bench/baselines/gate.json --merge (docs/benchmarks.md).";
  const double speed_drop = recorded ? tol.speedup_rel_drop : tol.speedup_rel_drop_other_cpu;
  std::map<std::string, json> now;
  for (const auto& e : now_entries) now[entry_key(e)] = e;

  auto add = [&](const std::string& entry, const std::string& metric, const std::string& b, const std::string& n,
                 const std::string& t, bool ok, bool informational = false) {
    res.rows.push_back({entry, metric, b, n, t, ok || informational, informational, informational ? "shown" : ""});
    if (!ok && !informational) ++res.regressions;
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
      const std::string b_timing = be.value("speedup_timing", "separate"), n_timing = ne.value("speedup_timing", "separate");
      if (!ne["speedup_vs_brute"].is_number()) {
        add(key, "speedup_vs_brute", fmt(b, 2) + "x", "no brute", "brute in same run", false);
      } else if (b_timing != n_timing) {
        // Interleaved and separately timed ratios differ by more than the tolerance on a loaded machine.
        add(key, "speedup_vs_brute", b_timing, n_timing, "timed like the baseline (config key interleave_brute)", false);
      } else {
        const double n = ne["speedup_vs_brute"].get<double>();
        const bool peer = ne.value("library", "posebench") != "posebench";
        add(key, "speedup_vs_brute", fmt(b, 2) + "x", fmt(n, 2) + "x",
            ">= " + fmt(b * (1 - speed_drop), 2) + "x (-" + fmt(100 * speed_drop, 0) + "%)",
            n >= b * (1 - speed_drop), /*informational=*/peer && !recorded);
      }
    } else if (be["method"] != "brute" && be.contains("speedup_vs_brute") && be["speedup_vs_brute"].is_null()) {
      // An entry whose speed-up no recorded machine kind has measured yet (a method changed on a machine
      // of another kind): its accuracy is gated, its speed shown until a --merge on a recorded kind.
      GateRow row{key, "speedup_vs_brute", "not recorded",
                  ne["speedup_vs_brute"].is_number() ? fmt(ne["speedup_vs_brute"].get<double>(), 2) + "x" : "-",
                  "recorded by the next --merge", true, true, "shown"};
      res.rows.push_back(row);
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
    GateRow row{key, "status", "-", e.value("status", "?"), "not in baseline", true, true, "new"};
    res.rows.push_back(row);
  }
  return res;
}

std::string format_gate_table(const GateResult& r) {
  const std::vector<std::string> head = {"entry", "metric", "baseline", "now", "tolerance", "verdict"};
  std::vector<std::vector<std::string>> rows;
  for (const auto& g : r.rows)
    rows.push_back({g.entry, g.metric, g.baseline, g.now, g.tolerance,
                    g.informational ? g.label : (g.ok ? "OK" : "REGRESSED")});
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
  // Repeated below the table: a CI log is often read from its tail.
  if (!r.passed()) {
    out << "\nregressed:\n";
    for (const auto& g : r.rows)
      if (!g.ok) out << "  " << g.entry << "  " << g.metric << "  baseline " << g.baseline << ", now " << g.now << " (" << g.tolerance << ")\n";
  }
  if (!r.note.empty()) out << "\nnote: " << r.note << "\n";
  const int checks = static_cast<int>(std::count_if(r.rows.begin(), r.rows.end(), [](const GateRow& g) { return !g.informational; }));
  out << "\n" << (r.passed() ? "gate PASSED: " : "gate FAILED: ") << r.regressions << " regression(s) in " << checks
      << " checks\n";
  return out.str();
}

}  // namespace posebench::bench
