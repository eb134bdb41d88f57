#include "bench/pipeline/transition_run.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <regex>
#include <set>
#include <stdexcept>

#include "bench/pipeline/loop_latency.h"
#include "bench/pipeline/rank_method.h"
#include "bench/pipeline/scenarios.h"
#include "bench/pipeline/scores.h"
#include "bench/pipeline/transition_store.h"
#include "bench/pipeline/transition_summary.h"
#include "bench/pipeline/transitions.h"
#include "bench/pipeline/tunables.h"
#include "datasets_tools/sha256.h"
#include "search/brute.h"
#include "search/registry.h"

namespace posebench::pipeline {

namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// What the scenarios add up to: simulated time and its cost, and the rows that go to the output files.
struct Totals {
  double sim_seconds = 0, sim_wall = 0, sim_cpu = 0;
  int resumed = 0;
  nlohmann::json records = nlohmann::json::array();
  std::vector<float> simulated_queries;  // hand-off poses, row-major, d = the runner's dim
  std::vector<float> stream_rows;        // every trajectory's features, row-major, d = the database's dim
  std::vector<std::int64_t> starts;
};

// Everything a run holds while its scenarios go by.
struct Run {
  explicit Run(const TransitionRunOptions& options) : o(options) {}
  const TransitionRunOptions& o;
  std::vector<std::string> specs, kind_names;
  std::vector<ScenarioKind> kinds;
  std::string db_path;
  data::PoseDatabase db;
  std::unique_ptr<TransitionRunner> runner;
  std::vector<MethodUnderTest> methods;
  std::vector<double> latency_us;  // per method: charged in-loop (fixed, recorded or measured)
  std::vector<int> delay_frames;   // per method: its hand-off searches' delay (0 in shared mode)
  std::vector<Scenario> scenarios;
  nlohmann::json config;
  std::string fingerprint;
  Totals t;
  std::vector<bool> traced;                 // per scenario: chosen for traces (traced_scenarios)
  std::set<std::string> traced_reasons;     // failure kinds some written trace shows
};

// The method's traits from the registry travel with its trace, so the report needs no list of methods.
nlohmann::json with_traits(nlohmann::json trace, const std::string& spec) {
  if (is_ratio_spec(spec)) {
    trace["exact"] = parse_ratio_spec(spec) == 0;
    trace["guarantee"] = nullptr;
    return trace;
  }
  if (is_rank_spec(spec)) {
    trace["exact"] = parse_rank_spec(spec) == 1;
    trace["guarantee"] = nullptr;
    return trace;
  }
  const search::ParsedSpec parsed = search::parse_spec(spec);
  const std::string& guarantee = search::method_info(parsed.method).traits.guarantee;
  trace["exact"] = search::is_exact(parsed);
  trace["guarantee"] = guarantee.empty() ? nlohmann::json(nullptr) : nlohmann::json(guarantee);
  return trace;
}

void validate_spec(const std::string& s) {
  if (is_ratio_spec(s)) parse_ratio_spec(s);
  else if (is_rank_spec(s)) parse_rank_spec(s);
  else search::parse_spec(s);
}

// The methods to run, validated (an unknown spec is an error before any work), brute first if missing.
std::vector<std::string> method_specs(const TransitionRunOptions& o) {
  std::vector<std::string> specs = o.methods.empty() ? default_transition_methods() : o.methods;
  if (specs.empty()) throw std::runtime_error("transitions: no methods (give --methods SPEC[,SPEC...])");
  for (const auto& s : specs) validate_spec(s);
  if (std::find(specs.begin(), specs.end(), "brute") == specs.end()) {
    specs.insert(specs.begin(), "brute");
    if (!o.quiet) std::fprintf(stderr, "[transitions] added brute: every method's deltas are against it\n");
  }
  return specs;
}

void check_numbers(const TransitionRunOptions& o) {
  const auto finite_non_negative = [](double v, const char* option) {
    if (!std::isfinite(v) || v < 0)
      throw std::runtime_error(std::string("transitions: ") + option + " must be a finite number >= 0 (got " +
                               std::to_string(v) + ")");
  };
  finite_non_negative(o.push_scale, "--push-scale");
  finite_non_negative(o.external_budget, "--external-budget");
  if (o.handoff_dist) finite_non_negative(*o.handoff_dist, "--handoff-dist");
  finite_non_negative(o.handoff_hz, "--handoff-hz");
  finite_non_negative(o.velocity_weight, "--velocity-weight");
  finite_non_negative(o.keyframe_tau, "--keyframe-tau");
  finite_non_negative(o.rerank_velocity, "--rerank-velocity");
  if (o.handoff != "in-loop" && o.handoff != "shared")
    throw std::runtime_error("transitions: --handoff must be in-loop or shared (got \"" + o.handoff + "\")");
  if (o.characters < 1 || o.characters > 1000000)
    throw std::runtime_error("transitions: --characters must be in [1, 1000000] (got " + std::to_string(o.characters) + ")");
  if (o.shard_count < 1 || o.shard_index < 0 || o.shard_index >= o.shard_count)
    throw std::runtime_error("transitions: shard " + std::to_string(o.shard_index) + "/" + std::to_string(o.shard_count) +
                             " is not I/N with 0 <= I < N");
  if (!std::isfinite(o.frame_budget_us) || o.frame_budget_us <= 0)
    throw std::runtime_error("transitions: --frame-budget-us must be a finite number > 0 (got " +
                             std::to_string(o.frame_budget_us) + ")");
  for (const auto& [spec, l] : o.latency_us)
    if (!std::isfinite(l) || l < 0)
      throw std::runtime_error("transitions: --latency-us " + spec + " must be finite and >= 0 (got " + std::to_string(l) + ")");
}

// The run's settings as summary.json records them.
nlohmann::json config_json(const TransitionRunOptions& a, const TransitionConfig& cfg, double body_mass,
                           std::size_t scenarios, const std::vector<std::string>& kind_names,
                           const std::vector<std::string>& specs) {
  return {{"seed", a.seed}, {"scenarios", scenarios}, {"time_step", cfg.ragdoll.time_step},
          {"docking", cfg.docking}, {"dock_playing", cfg.dock_playing}, {"offset_blend", cfg.offset_blend},
          {"blend_velocity", cfg.blend_velocity}, {"stepping", cfg.stepping.enabled}, {"window", cfg.window},
          {"rerank_velocity", cfg.rerank_velocity}, {"velocity_weight", a.velocity_weight}, {"keyframe_tau", a.keyframe_tau},
          {"settle_time", cfg.settle_time}, {"settle_at_best", cfg.settle_at_best}, {"kinds", kind_names}, {"push_scale", cfg.push_scale},
          {"assist", cfg.assist}, {"external_budget", cfg.external_budget},
          {"assist_max_n", cfg.external_budget * 9.81 * body_mass},
          {"blend_time", cfg.blend_time}, {"fps", cfg.fps},
          {"handoff_search_hz", cfg.handoff_search_hz}, {"handoff_min_time", cfg.handoff_min_time},
          {"handoff_dist", cfg.handoff_dist_used()}, {"reaction_time", cfg.reaction_time},
          {"capture_point_persist_s", cfg.capture_point_persist_s}, {"assist_release_cp_m", cfg.assist_release_cp_m}, {"settle_patience", cfg.settle_patience},
          {"tunables", tunables_json(cfg)}, {"methods", specs}, {"handoff", a.handoff},
          {"characters", a.characters}, {"frame_budget_us", a.frame_budget_us},
          {"success", {{"residual_cm", cfg.success_residual_cm}, {"skate_cm", cfg.max_skate_cm},
                       {"jerk_ratio", cfg.max_jerk_ratio}, {"penetration_cm", cfg.max_penetration_cm},
                       {"jerk_floor", cfg.jerk_floor}}}};
}

// A record is reused by --resume only when everything that shapes it is the same (the scenario count
// is left out: a longer run extends a shorter one, the scenario list being a prefix).
std::string record_fingerprint(nlohmann::json shaping, const TransitionRunOptions& a, const data::PoseDatabase& db) {
  shaping.erase("scenarios");
  shaping["dataset"] = {{"name", a.dataset}, {"features_sha256", db.manifest.value("features_sha256", "")},
                        {"rate", a.rate}};
  return data::sha256_hex(shaping.dump());
}

// Each method's latency, charged in-loop: fixed by --latency-us, else --latency-file's, else the one an
// interrupted run in the same folder recorded (--resume), else measured now; and the frames its
// searches take to answer.
void charge_latencies(Run& run) {
  const TransitionRunOptions& o = run.o;
  for (const auto& [spec, l] : o.latency_us)
    if (std::find(run.specs.begin(), run.specs.end(), spec) == run.specs.end())
      throw std::runtime_error("transitions: --latency-us names " + spec + ", which is not among the methods run");
  const nlohmann::json recorded = o.resume ? TransitionStore::recorded_latencies(o.out) : nlohmann::json(nullptr);
  for (std::size_t m = 0; m < run.specs.size(); ++m) {
    const std::string& spec = run.specs[m];
    double l = NAN;
    if (const auto it = o.latency_us.find(spec); it != o.latency_us.end()) l = it->second;
    else if (const auto f = o.latency_file_us.find(spec); f != o.latency_file_us.end()) l = f->second;
    else if (recorded.is_object() && recorded.contains(spec) && recorded[spec].is_number()) l = recorded[spec].get<double>();
    else if (o.handoff == "in-loop") l = measure_latency_us(run.methods[m], run.runner->rows());
    else l = 0;
    run.latency_us.push_back(l);
    run.delay_frames.push_back(o.handoff == "in-loop" ? delay_frames(l, o.frame_budget_us, o.characters) : 0);
    if (!o.quiet && o.handoff == "in-loop")
      std::fprintf(stderr, "[transitions] %s: %.1f us per search, %d frame(s) late for %d character(s) in %.0f us\n",
                   spec.c_str(), l, run.delay_frames.back(), o.characters, o.frame_budget_us);
  }
}

// Options checked, database built or found, methods built, scenarios drawn, fingerprint taken.
void prepare(Run& run) {
  const TransitionRunOptions& o = run.o;
  run.specs = method_specs(o);
  run.kind_names = o.kinds;
  if (run.kind_names.empty())
    for (const auto& k : scenario_kinds()) run.kind_names.push_back(k.name);
  run.kinds = scenario_kinds(run.kind_names);  // unknown: error now
  check_numbers(o);
  const TransitionConfig cfg = transition_config(o);  // an unknown or out-of-range tunable: error now
  data::Progress progress = nullptr;
  if (!o.quiet) progress = [](const std::string& line) { std::fprintf(stderr, "[transitions] %s\n", line.c_str()); };
  run.db_path = data::ensure_database(transition_database_spec(o), o.data_dir, search::exact_knn, progress);
  run.db = data::load_database(run.db_path, false);
  run.runner = std::make_unique<TransitionRunner>(run.db, o.data_dir, cfg);
  if (!o.quiet)
    std::fprintf(stderr, "[transitions] database %s: %lld rows the ragdoll plays of %lld, d = %lld\n", run.db_path.c_str(),
                 static_cast<long long>(run.runner->row_count()), static_cast<long long>(run.db.size()),
                 static_cast<long long>(run.db.dim()));
  for (const auto& s : run.specs) {
    run.methods.push_back(run.runner->make_method(s));
    if (!o.quiet) std::fprintf(stderr, "[transitions] built %s in %.3f s\n", s.c_str(), run.methods.back().build_s);
  }
  charge_latencies(run);
  run.scenarios = make_scenarios(run.kinds, o.scenarios, o.seed);
  run.traced = traced_scenarios(run.scenarios, o.traces);
  run.config = config_json(o, cfg, run.runner->body_mass(), run.scenarios.size(), run.kind_names, run.specs);
  nlohmann::json lat = nlohmann::json::object(), delay = nlohmann::json::object();
  for (std::size_t m = 0; m < run.specs.size(); ++m) {
    lat[run.specs[m]] = run.latency_us[m];
    delay[run.specs[m]] = run.delay_frames[m];
  }
  run.config["latency_us"] = lat;  // in the fingerprint: --resume charges the recorded ones
  run.config["delay_frames"] = delay;
  run.fingerprint = record_fingerprint(run.config, o, run.db);
}

// The impact to the hand-off, its searches answered by `search`; an error becomes the hand-off's failure.
Handoff simulate_handoff(Run& run, const Scenario& sc, const HandoffSearch& search) {
  Handoff h;
  const auto ts = Clock::now();
  try {
    h = run.runner->simulate_to_handoff(sc, search);
  } catch (const std::exception& e) {
    h.failure = std::string("scenario error: ") + e.what();
  }
  run.t.sim_wall += seconds_since(ts);
  run.t.sim_seconds += h.sim_seconds;
  run.t.sim_cpu += h.cpu_s;
  return h;
}

// Simulates one scenario to its hand-off (once, brute deciding, in shared mode; once per method, each
// deciding its own, in-loop), then every method from its hand-off; stores the trajectory (brute's) and,
// after it, the record that vouches for it. Returns the record; `stream` gets the trajectory.
nlohmann::json simulate_scenario(Run& run, const Scenario& sc, bool traced, const TransitionStore& store,
                                 std::vector<float>& stream) {
  std::vector<ScenarioResult> results;
  Totals& t = run.t;
  const bool in_loop = run.o.handoff == "in-loop";
  const std::size_t brute = static_cast<std::size_t>(std::find(run.specs.begin(), run.specs.end(), "brute") - run.specs.begin());
  std::vector<Handoff> handoffs;
  if (in_loop)
    for (std::size_t m = 0; m < run.methods.size(); ++m)
      handoffs.push_back(simulate_handoff(run, sc, run.runner->in_loop_search(run.methods[m], run.delay_frames[m])));
  else
    handoffs.push_back(simulate_handoff(run, sc, {}));
  const Handoff& kept = handoffs[in_loop ? brute : 0];  // the trajectory and query the files keep: brute's
  nlohmann::json rec = {{"schema_version", 2}, {"kind", "transition-record"}, {"fingerprint", run.fingerprint},
                        {"scenario_id", sc.id}, {"records", nlohmann::json::array()},
                        {"handoff_query", kept.failure.empty() ? nlohmann::json(kept.query) : nlohmann::json(nullptr)}};
  for (std::size_t m = 0; m < run.methods.size(); ++m) {
    const MethodUnderTest& method = run.methods[m];
    const Handoff& h = handoffs[in_loop ? m : 0];
    ScenarioResult r;
    const auto tm = Clock::now();
    try {
      r = run.runner->finish(sc, h, method);
    } catch (const std::exception& e) {
      r.method = method.spec;
      r.scenario = sc;
      r.failure_reason = std::string("error: ") + e.what();
      r.failures = {r.failure_reason};
    }
    t.sim_wall += seconds_since(tm) - r.search_s;
    t.sim_seconds += r.sim_seconds;
    t.sim_cpu += r.cpu_s;
    rec["records"].push_back(r.to_json());
    results.push_back(std::move(r));
  }
  // A failure of a kind no written trace shows yet is pictured too (every method of the scenario, so the
  // report can set it beside exact search).
  std::set<std::string> kinds;
  for (const auto& r : results)
    if (!r.failure_reason.empty()) kinds.insert(failure_kind(r.failure_reason));
  bool new_kind = false;
  for (const auto& k : kinds) new_kind |= run.traced_reasons.count(k) == 0;
  if (traced || (run.o.traces > 0 && new_kind)) {
    run.traced_reasons.insert(kinds.begin(), kinds.end());
    for (std::size_t m = 0; m < results.size(); ++m)
      store.write_trace(run.methods[m].spec, sc.id,
                        with_traits(trace_json(results[m], run.runner->config().fps), run.methods[m].spec));
  }
  stream = kept.stream;
  store.write_scenario(sc.id, rec, stream, run.db.dim());
  return rec;
}

// Adds a scenario's records, hand-off query and trajectory to the totals.
void collect(const nlohmann::json& rec, const std::vector<float>& stream, std::int64_t query_dim, std::int64_t dim,
             Totals& t) {
  for (const auto& r : rec["records"]) t.records.push_back(r);
  if (rec["handoff_query"].is_array() && static_cast<std::int64_t>(rec["handoff_query"].size()) == query_dim)
    for (const auto& v : rec["handoff_query"]) t.simulated_queries.push_back(v.get<float>());
  if (!stream.empty() && static_cast<std::int64_t>(stream.size()) % dim == 0) {
    t.starts.push_back(static_cast<std::int64_t>(t.stream_rows.size()) / dim);
    t.stream_rows.insert(t.stream_rows.end(), stream.begin(), stream.end());
  }
}

void report_progress(const nlohmann::json& rec, std::size_t i, std::size_t n, const std::string& id,
                     std::size_t n_methods, double elapsed, bool resumed) {
  int ok = 0;
  for (const auto& r : rec["records"]) ok += r.value("success", false);
  const auto& first = rec["records"][0];
  std::fprintf(stderr, "[transitions] %zu/%zu %s: %s, hand-off %s, %d/%zu methods ok, %.1f s elapsed%s\n", i + 1, n,
               id.c_str(), first.value("fell", false) ? "fell" : "stood", first.value("handoff_reason", "").c_str(), ok,
               n_methods, elapsed, resumed ? " (resumed)" : "");
}

// Every scenario, resumed from its record or simulated, into the totals.
void run_scenarios(Run& run, const TransitionStore& store, Clock::time_point t0) {
  const TransitionRunOptions& o = run.o;
  for (std::size_t i = 0; i < run.scenarios.size(); ++i) {
    if (static_cast<int>(i % static_cast<std::size_t>(o.shard_count)) != o.shard_index) continue;  // another shard's
    const auto& sc = run.scenarios[i];
    nlohmann::json rec = o.resume ? store.recorded(sc.id, run.fingerprint, run.methods.size()) : nlohmann::json(nullptr);
    std::vector<float> stream;
    if (!rec.is_null()) {
      try {
        stream = store.recorded_stream(sc.id);
      } catch (const std::exception& e) {  // a truncated or foreign trajectory: redo the scenario
        if (!o.quiet) std::fprintf(stderr, "[transitions] %s: trajectory unreadable (%s); redoing it\n", sc.id.c_str(), e.what());
        rec = nullptr;
      }
    }
    const bool resumed = !rec.is_null();
    if (resumed) {
      ++run.t.resumed;
    } else {
      stream.clear();
      rec = simulate_scenario(run, sc, run.traced[i], store, stream);
    }
    collect(rec, stream, run.runner->dim(), run.db.dim(), run.t);
    if (!o.quiet)
      report_progress(rec, i, run.scenarios.size(), sc.id, run.methods.size(), seconds_since(t0), resumed);
  }
}

}  // namespace

std::vector<bool> traced_scenarios(const std::vector<Scenario>& scenarios, int n) {
  std::vector<bool> out(scenarios.size(), false);
  std::vector<std::string> order;  // kinds in order of first appearance
  std::map<std::string, std::vector<std::size_t>> of_kind;
  for (std::size_t i = 0; i < scenarios.size(); ++i) {
    if (!of_kind.count(scenarios[i].kind)) order.push_back(scenarios[i].kind);
    of_kind[scenarios[i].kind].push_back(i);
  }
  std::map<std::string, std::size_t> next;
  for (int chosen = 0; chosen < n;) {
    bool any = false;
    for (const auto& k : order) {
      auto& at = next[k];
      if (chosen >= n || at >= of_kind[k].size()) continue;
      out[of_kind[k][at++]] = true;
      ++chosen;
      any = true;
    }
    if (!any) break;
  }
  return out;
}

std::string failure_kind(const std::string& reason) {
  // reports/fig_transitions.py's reason_kind, so a "reason" here is a row of the report's failure table.
  static const std::regex number(R"([-+]?\d+(\.\d+)?(e[-+]?\d+)?)"), space(R"(\s+)");
  std::string k = std::regex_replace(reason.substr(0, reason.find(':')), number, "#");
  k = std::regex_replace(k, space, " ");
  const auto b = k.find_first_not_of(' '), e = k.find_last_not_of(' ');
  return b == std::string::npos ? "" : k.substr(b, e - b + 1);
}

namespace {

// The summary document: environment, dataset, settings, timing, per-method summaries, the score
// table and every record.
nlohmann::json summary_doc(const Run& run, const nlohmann::json& summaries, double wall) {
  const Totals& t = run.t;
  return {{"schema_version", 2},
          {"kind", "transitions"},
          {"environment", run.o.environment},
          {"dataset", {{"name", run.o.dataset}, {"path", run.db_path}, {"n_base", run.db.size()},
                       {"rows_searched", run.runner->row_count()}, {"dim", run.db.dim()},
                       {"features_sha256", run.db.manifest.value("features_sha256", "")}}},
          {"config", run.config},
          {"scores", scores_json(run.runner->config())},
          {"timing", {{"wall_s", wall}, {"resumed_scenarios", t.resumed}, {"simulated_s", t.sim_seconds},
                      {"simulation_wall_s", t.sim_wall}, {"simulation_cpu_s", t.sim_cpu},
                      {"realtime_factor", t.sim_wall > 0 ? t.sim_seconds / t.sim_wall : 0.0},
                      {"realtime_factor_cpu", t.sim_cpu > 0 ? t.sim_seconds / t.sim_cpu : 0.0}}},
          {"shard", {{"index", run.o.shard_index}, {"count", run.o.shard_count}, {"traces", run.o.traces}}},
          {"methods", summaries},
          {"scenarios", t.records}};
}

// One line per method on stdout: success, latency, every score's mean, and the two deltas the
// transitions issue singled out (jump into mocap, time back on mocap).
void print_summary(const std::vector<std::string>& specs, const nlohmann::json& summaries) {
  auto g = [](const nlohmann::json& j, const std::string& k) { return j.contains(k) && j[k].is_number() ? j[k].get<double>() : NAN; };
  for (const auto& s : specs) {
    const auto& all = summaries[s]["kinds"]["all"];
    const auto& d = all["delta_vs_brute"];
    std::printf("%-22s n=%d success %5.1f%%  latency %7.1f us", s.c_str(), all["n"].get<int>(),
                100 * g(all, "success_rate"), g(all, "search_latency_us_mean"));
    for (const auto& sc : transition_scores()) std::printf("  %s %.3g", sc.name.c_str(), g(all, sc.name + "_mean"));
    for (const char* k : {"blend_jump_cm", "time_to_mocap_s"})
      if (d.is_object())
        std::printf("  Δ%s %+.3g [%+.3g, %+.3g]", k, g(d[k], "mean"), g(d[k], "ci95_lo"), g(d[k], "ci95_hi"));
    std::printf("\n");
  }
}

}  // namespace

std::vector<std::string> default_transition_methods() {
  std::vector<std::string> out;
  // lsh's default bucket width (0.3 m) suits database-to-database queries; a simulated pose lies ~0.9 m
  // (feature units) from its nearest frame, where w = 0.3 finds no candidate at all, so w = 4.
  for (const char* m : {"brute", "kdtree", "bbd(eps=0.2)", "decoupled", "lsh(w=4)"}) {
    const std::string spec = m;
    const std::string name = spec.substr(0, spec.find('('));
    bool known = false;
    for (const auto& info : search::registered_methods()) known = known || info.name == name;
    if (known) out.push_back(spec);
  }
  return out;
}

TransitionConfig transition_config(const TransitionRunOptions& a) {
  TransitionConfig cfg;
  cfg.docking = a.docking;
  cfg.push_scale = a.push_scale;
  cfg.assist = a.assist;
  cfg.external_budget = a.external_budget;
  cfg.dock_playing = a.dock_playing;
  cfg.offset_blend = a.offset_blend;
  cfg.blend_velocity = a.blend_velocity;
  cfg.stepping.enabled = a.stepping;
  cfg.window = a.window;
  cfg.rerank_velocity = a.rerank_velocity;
  for (const auto& [assignment, source] : a.set) set_tunable(cfg, assignment, source);
  if (a.handoff_dist) cfg.handoff_dist = cfg.docking_handoff_dist = *a.handoff_dist;  // a given distance serves both
  cfg.handoff_search_hz = a.handoff_hz;
  return cfg;
}

data::DatabaseSpec transition_database_spec(const TransitionRunOptions& a) {
  data::DatabaseSpec spec;
  spec.name = a.dataset;
  spec.rate_hz = a.rate;
  spec.holdout_every = 0;  // every clip in the base: the getup clips must be findable
  spec.velocity_weight = a.velocity_weight;
  spec.keyframe_tau = a.keyframe_tau;
  return spec;
}

nlohmann::json run_transitions(const TransitionRunOptions& o) {
  Run run(o);
  prepare(run);
  const TransitionStore store(o.out, o.resume || o.latency_only, o.quiet);  // latency only: keep any records
  store.write_latencies(run.config["latency_us"]);
  if (o.latency_only) {
    if (!o.quiet) std::fprintf(stderr, "[transitions] wrote %s\n", (store.dir() / "latency.json").c_str());
    return {{"latency_us", run.config["latency_us"]}};
  }
  const auto t0 = Clock::now();
  run_scenarios(run, store, t0);
  std::vector<bool> exact;
  for (const auto& m : run.methods) exact.push_back(m.exact);
  nlohmann::json summaries = summarise_methods(run.t.records, run.specs, exact, run.kind_names, "brute");
  for (std::size_t m = 0; m < run.methods.size(); ++m) summaries[run.specs[m]]["build_s"] = run.methods[m].build_s;
  nlohmann::json doc = summary_doc(run, summaries, seconds_since(t0));
  // The streams, then summary.json last: it marks a finished run and names the files it goes with.
  store.write_query_files(run.t.stream_rows, run.t.starts, run.db.dim(), run.t.simulated_queries, run.runner->dim(),
                          run.runner->config().handoff_search_hz, doc);
  store.write_summary(doc);
  print_summary(run.specs, summaries);
  const Totals& t = run.t;
  std::printf("simulated %.1f s: %.1f s wall (%.1fx real time), %.1f s CPU; %d scenarios resumed; total %.1f s; wrote %s\n",
              t.sim_seconds, t.sim_wall, t.sim_wall > 0 ? t.sim_seconds / t.sim_wall : 0.0, t.sim_cpu, t.resumed,
              doc["timing"]["wall_s"].get<double>(), (store.dir() / "summary.json").c_str());
  return doc;
}

}  // namespace posebench::pipeline
