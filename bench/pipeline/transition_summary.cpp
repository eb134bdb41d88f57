#include "bench/pipeline/transition_summary.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <random>

namespace posebench::pipeline {

namespace {

double num(const nlohmann::json& r, const char* key) {
  const auto it = r.find(key);
  return it != r.end() && it->is_number() ? it->get<double>() : NAN;
}
nlohmann::json num_or_null(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }

double mean_of(const std::vector<const nlohmann::json*>& rs, const char* key) {
  double s = 0;
  int n = 0;
  for (const auto* r : rs)
    if (const double v = num(*r, key); std::isfinite(v)) { s += v; ++n; }
  return n ? s / n : NAN;
}

double max_of(const std::vector<const nlohmann::json*>& rs, const char* key) {
  double m = NAN;
  for (const auto* r : rs)
    if (const double v = num(*r, key); std::isfinite(v) && !(v <= m)) m = v;
  return m;
}

// The q-quantile (nearest rank) of the finite values of `key`; NaN when there are none.
double quantile_of(const std::vector<const nlohmann::json*>& rs, const char* key, double q) {
  std::vector<double> v;
  for (const auto* r : rs)
    if (const double x = num(*r, key); std::isfinite(x)) v.push_back(x);
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  const auto i = static_cast<std::size_t>(std::ceil(q * static_cast<double>(v.size()))) ;
  return v[std::min(v.size() - 1, i == 0 ? 0 : i - 1)];
}

nlohmann::json delta_json(const BootstrapCI& ci, int wins, int losses, int ties) {
  return {{"n", ci.n},           {"mean", num_or_null(ci.mean)}, {"ci95_lo", num_or_null(ci.lo)},
          {"ci95_hi", num_or_null(ci.hi)}, {"wins", wins}, {"losses", losses}, {"ties", ties}};
}

nlohmann::json summary_of(const std::vector<const nlohmann::json*>& rs,
                          const std::map<std::string, const nlohmann::json*>* ref, int resamples, std::uint64_t seed,
                          const ScoreTable& scores) {
  const double n = static_cast<double>(rs.size());
  int ok = 0, fell = 0, rested = 0;
  for (const auto* r : rs) {
    ok += r->value("success", false);
    const bool f = r->value("fell", false);
    fell += f;
    rested += f && r->value("rest_detected", false);
  }
  nlohmann::json s = {{"n", rs.size()},
                      {"success_rate", n > 0 ? ok / n : 0.0},
                      {"fell_rate", n > 0 ? fell / n : 0.0},
                      {"rest_detected_rate", fell > 0 ? nlohmann::json(static_cast<double>(rested) / fell)
                                                      : nlohmann::json(nullptr)},
                      {"search_latency_us_mean", num_or_null(mean_of(rs, "latency_us"))},
                      {"match_dist_mean", num_or_null(mean_of(rs, "match_dist"))},
                      {"match_ratio_mean", num_or_null(mean_of(rs, "match_ratio"))},
                      {"match_ratio_p95", num_or_null(quantile_of(rs, "match_ratio", 0.95))},
                      {"match_ratio_max", num_or_null(max_of(rs, "match_ratio"))},
                      {"time_to_search_s_mean", num_or_null(mean_of(rs, "time_to_search_s"))},
                      {"handoff_delay_frames_mean", num_or_null(mean_of(rs, "handoff_delay_frames"))}};
  for (const auto& sc : scores) {
    s[sc.name + "_mean"] = num_or_null(mean_of(rs, sc.name.c_str()));
    if (sc.summary_max) s[sc.name + "_max"] = num_or_null(max_of(rs, sc.name.c_str()));
  }
  nlohmann::json deltas = nullptr;
  if (ref) {
    // Δ = value(record) − value(brute's record of the same scenario) over the pairs where both are
    // finite: mean with its bootstrap interval, and wins (Δ < −tie where lower is better), losses, ties.
    auto paired = [&](auto value, double tie, Better better) {
      std::vector<double> d;
      int wins = 0, losses = 0, ties = 0;
      for (const auto* r : rs) {
        const auto it = ref->find(r->value("scenario_id", ""));
        if (it == ref->end()) continue;
        const double a = value(*r), b = value(*it->second);
        if (!std::isfinite(a) || !std::isfinite(b)) continue;
        const double x = a - b;
        d.push_back(x);
        if (std::abs(x) < tie) ++ties;
        else if ((x < 0) == (better == Better::lower)) ++wins;
        else ++losses;
      }
      return delta_json(bootstrap_mean_ci(d, resamples, seed), wins, losses, ties);
    };
    deltas = nlohmann::json::object();
    for (const auto& sc : scores)
      deltas[sc.name] = paired([&](const nlohmann::json& r) { return num(r, sc.name.c_str()); }, sc.tie, sc.better);
    // Failure (1 when the transition failed, else 0): the mean Δ is the gap in failure rate to brute
    // on the same scenarios, with the interval that says whether a few points of success rate are
    // more than the scenarios' luck; a win is a scenario it passed where brute failed.
    deltas["failed"] = paired([](const nlohmann::json& r) { return r.value("success", false) ? 0.0 : 1.0; }, 0.5,
                              Better::lower);
  }
  s["delta_vs_brute"] = deltas;
  return s;
}

}  // namespace

BootstrapCI bootstrap_mean_ci(const std::vector<double>& deltas, int resamples, std::uint64_t seed) {
  BootstrapCI out;
  out.n = static_cast<int>(deltas.size());
  if (deltas.empty() || resamples < 1) {
    out.mean = out.lo = out.hi = NAN;
    return out;
  }
  double s = 0;
  for (double v : deltas) s += v;
  out.mean = s / deltas.size();
  std::mt19937_64 rng(seed);
  std::vector<double> means(static_cast<std::size_t>(resamples));
  const std::size_t n = deltas.size();
  for (int b = 0; b < resamples; ++b) {
    double t = 0;
    for (std::size_t i = 0; i < n; ++i) t += deltas[static_cast<std::size_t>(rng() % n)];
    means[static_cast<std::size_t>(b)] = t / n;
  }
  std::sort(means.begin(), means.end());
  const auto lo = static_cast<std::size_t>(std::floor(0.025 * resamples));
  const auto hi = static_cast<std::size_t>(std::max(0.0, std::ceil(0.975 * resamples) - 1));
  out.lo = means[std::min(lo, means.size() - 1)];
  out.hi = means[std::min(hi, means.size() - 1)];
  return out;
}

nlohmann::json summarise_methods(const nlohmann::json& records, const std::vector<std::string>& specs,
                                 const std::vector<bool>& exact, const std::vector<std::string>& kinds,
                                 const std::string& reference, int resamples, std::uint64_t seed,
                                 const ScoreTable& scores) {
  // reference records by kind ("all" included) and scenario id
  std::map<std::string, std::map<std::string, const nlohmann::json*>> ref;
  bool have_ref = false;
  for (const auto& r : records)
    if (r.value("method", "") == reference) {
      have_ref = true;
      ref["all"][r.value("scenario_id", "")] = &r;
      ref[r.value("kind", "")][r.value("scenario_id", "")] = &r;
    }
  nlohmann::json out = nlohmann::json::object();
  for (std::size_t m = 0; m < specs.size(); ++m) {
    std::map<std::string, std::vector<const nlohmann::json*>> by_kind;
    for (const auto& r : records)
      if (r.value("method", "") == specs[m]) {
        by_kind["all"].push_back(&r);
        by_kind[r.value("kind", "")].push_back(&r);
      }
    nlohmann::json k = nlohmann::json::object();
    std::vector<std::string> names = kinds;
    names.push_back("all");
    for (const auto& name : names) {
      const auto it = by_kind.find(name);
      if (it == by_kind.end()) continue;
      k[name] = summary_of(it->second, have_ref ? &ref[name] : nullptr, resamples, seed, scores);
    }
    out[specs[m]] = {{"exact", m < exact.size() && exact[m]}, {"kinds", k}};
  }
  return out;
}

}  // namespace posebench::pipeline
