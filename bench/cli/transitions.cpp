// `posebench transitions`: the hybrid ragdoll <-> mocap pipeline (bench/pipeline/transitions.h), scored
// per search method against brute force on the same hand-off. Writes, as it goes, one durable record
// file per scenario (OUT/records/<scenario>.json, every method's record, plus <scenario>.stream.npy,
// the simulated trajectory's features), so `--resume` after a kill redoes only what was not recorded;
// then OUT/streams/{queries,starts}.npy, OUT/simulated_queries.npy and, last, OUT/summary.json
// (schema_version 2, docs/transitions.md). Traces: OUT/traces/<method>__<scenario>.json for the first
// --traces scenarios.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>

#include "bench/cli/command.h"
#include "bench/harness/environment.h"
#include "bench/pipeline/rank_method.h"
#include "bench/pipeline/transition_summary.h"
#include "bench/pipeline/transitions.h"
#include "datasets_tools/data_dir.h"
#include "datasets_tools/database.h"
#include "datasets_tools/durable.h"
#include "datasets_tools/npy.h"
#include "datasets_tools/sha256.h"
#include "search/brute.h"
#include "search/registry.h"

namespace posebench::cli {
namespace {

namespace fs = std::filesystem;

struct TransitionArgs {
  std::string config;
  std::string dataset = "deepmimic";
  std::string methods;
  int scenarios = 200;
  std::uint64_t seed = 1;
  std::string out = "RESULTS/transitions";
  int traces = 3;
  bool docking = false;
  double rate = 30.0;
  std::string kinds;        // comma-separated ScenarioKind names; empty: all
  double push_scale = 1.0;
  bool no_assist = false;
  bool resume = false;
  bool dock_playing = false;
  bool frozen_blend = false;
  int window = 1;
  double velocity_weight = 0.0;  // > 0: the database (and so the query) gets velocity features
  double keyframe_tau = 0.0;     // > 0: a keyframe-reduced database (the seed's data reduction)
  std::optional<double> handoff_dist;  // unset: the config's default for the run (TransitionConfig::handoff_dist_used)
  double handoff_hz = pipeline::TransitionConfig{}.handoff_search_hz;
};

// The method's traits from the registry travel with its trace, so the report needs no list of methods.
nlohmann::json with_traits(nlohmann::json trace, const std::string& spec) {
  if (pipeline::is_rank_spec(spec)) {
    trace["exact"] = pipeline::parse_rank_spec(spec) == 1;
    trace["guarantee"] = nullptr;
    return trace;
  }
  const search::ParsedSpec parsed = search::parse_spec(spec);
  const std::string& guarantee = search::method_info(parsed.method).traits.guarantee;
  trace["exact"] = search::is_exact(parsed);
  trace["guarantee"] = guarantee.empty() ? nlohmann::json(nullptr) : nlohmann::json(guarantee);
  return trace;
}

// A comma-separated list of specs (or names); commas inside parentheses belong to a spec; spaces dropped.
std::vector<std::string> split_specs(const std::string& s) {
  std::string compact;
  for (char c : s)
    if (c != ' ') compact += c;
  std::vector<std::string> out;
  for (auto& item : search::split_top_level(compact))
    if (!item.empty()) out.push_back(std::move(item));
  return out;
}

std::string default_methods() {
  std::string out;
  // lsh's default bucket width (0.3 m) suits database-to-database queries; a simulated pose lies ~0.9 m
  // (feature units) from its nearest frame, where w = 0.3 finds no candidate at all, so w = 4.
  for (const char* m : {"brute", "kdtree", "bbd(eps=0.2)", "decoupled", "lsh(w=4)"}) {
    const std::string spec = m;
    const std::string name = spec.substr(0, spec.find('('));
    bool known = false;
    for (const auto& info : search::registered_methods()) known = known || info.name == name;
    if (known) out += (out.empty() ? "" : ",") + spec;
  }
  return out;
}

std::string file_safe(const std::string& s) {
  std::string o;
  for (char c : s) o += (std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-' || c == '_') ? c : '_';
  return o;
}

// Through the durable writer (temporary, fsync, rename): a kill or a full disk never leaves half a
// trace or summary under its real name.
void write_json(const fs::path& p, const nlohmann::json& j) { data::write_file_atomic(p.string(), j.dump(1) + "\n"); }

// bench/configs/transitions.json style: {"dataset", "methods": [...], "scenarios", "seed", "traces",
// "docking", "rate"}; options given on the command line win.
void apply_config(TransitionArgs& a, const CLI::App& app) {
  if (a.config.empty()) return;
  std::ifstream f(a.config);
  if (!f) throw std::runtime_error("transitions: cannot open config " + a.config);
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(f);
  } catch (const std::exception& e) {
    throw std::runtime_error("transitions: " + a.config + ": malformed JSON: " + e.what());
  }
  const std::vector<std::string> known = {"dataset", "methods", "scenarios", "seed", "traces", "docking", "rate",
                                          "kinds", "push_scale", "assist", "description", "dock_playing",
                                          "handoff_dist", "handoff_search_hz", "offset_blend", "window",
                                          "velocity_weight", "keyframe_tau"};
  for (const auto& [k, v] : j.items())
    if (std::find(known.begin(), known.end(), k) == known.end())
      throw std::runtime_error("transitions: " + a.config + ": unknown key \"" + k + "\"");
  auto given = [&](const char* opt) { return app.count(opt) > 0; };
  try {
    if (j.contains("dataset") && !given("--dataset")) a.dataset = j["dataset"].get<std::string>();
    if (j.contains("methods") && !given("--methods")) {
      a.methods.clear();
      for (const auto& m : j["methods"]) a.methods += (a.methods.empty() ? "" : ",") + m.get<std::string>();
    }
    if (j.contains("scenarios") && !given("--scenarios")) a.scenarios = j["scenarios"].get<int>();
    if (j.contains("seed") && !given("--seed")) a.seed = j["seed"].get<std::uint64_t>();
    if (j.contains("traces") && !given("--traces")) a.traces = j["traces"].get<int>();
    if (j.contains("docking") && !given("--docking")) a.docking = j["docking"].get<bool>();
    if (j.contains("rate") && !given("--rate")) a.rate = j["rate"].get<double>();
    if (j.contains("kinds") && !given("--kinds")) {
      a.kinds.clear();
      for (const auto& k : j["kinds"]) a.kinds += (a.kinds.empty() ? "" : ",") + k.get<std::string>();
    }
    if (j.contains("push_scale") && !given("--push-scale")) a.push_scale = j["push_scale"].get<double>();
    if (j.contains("assist") && !given("--no-assist")) a.no_assist = !j["assist"].get<bool>();
    if (j.contains("window") && !given("--window")) a.window = j["window"].get<int>();
    if (j.contains("velocity_weight") && !given("--velocity-weight")) a.velocity_weight = j["velocity_weight"].get<double>();
    if (j.contains("keyframe_tau") && !given("--keyframe-tau")) a.keyframe_tau = j["keyframe_tau"].get<double>();
    if (j.contains("offset_blend") && !given("--frozen-blend")) a.frozen_blend = !j["offset_blend"].get<bool>();
    if (j.contains("dock_playing") && !given("--dock-playing")) a.dock_playing = j["dock_playing"].get<bool>();
    if (j.contains("handoff_dist") && !given("--handoff-dist")) a.handoff_dist = j["handoff_dist"].get<double>();
    if (j.contains("handoff_search_hz") && !given("--handoff-hz")) a.handoff_hz = j["handoff_search_hz"].get<double>();
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error("transitions: " + a.config + ": " + e.what());
  }
}

void validate_spec(const std::string& s) {
  if (pipeline::is_rank_spec(s)) pipeline::parse_rank_spec(s);
  else search::parse_spec(s);
}

// The methods to run, validated (an unknown spec is an error before any work). Every method is scored
// against brute force on the same hand-off, so brute always runs, first.
std::vector<std::string> method_specs(const TransitionArgs& a, bool quiet) {
  std::vector<std::string> specs = split_specs(a.methods.empty() ? default_methods() : a.methods);
  if (specs.empty()) throw std::runtime_error("transitions: no methods (give --methods SPEC[,SPEC...])");
  for (const auto& s : specs) validate_spec(s);
  if (std::find(specs.begin(), specs.end(), "brute") == specs.end()) {
    specs.insert(specs.begin(), "brute");
    if (!quiet) std::fprintf(stderr, "[transitions] added brute: every method's deltas are against it\n");
  }
  return specs;
}

void check_numbers(const TransitionArgs& a) {
  const auto finite_non_negative = [](double v, const char* option) {
    if (!std::isfinite(v) || v < 0)
      throw std::runtime_error(std::string("transitions: ") + option + " must be a finite number >= 0 (got " +
                               std::to_string(v) + ")");
  };
  finite_non_negative(a.push_scale, "--push-scale");
  if (a.handoff_dist) finite_non_negative(*a.handoff_dist, "--handoff-dist");
  finite_non_negative(a.handoff_hz, "--handoff-hz");
  finite_non_negative(a.velocity_weight, "--velocity-weight");
  finite_non_negative(a.keyframe_tau, "--keyframe-tau");
}

data::DatabaseSpec database_spec(const TransitionArgs& a) {
  data::DatabaseSpec spec;
  spec.name = a.dataset;
  spec.rate_hz = a.rate;
  spec.holdout_every = 0;  // every clip in the base: the getup clips must be findable
  spec.velocity_weight = a.velocity_weight;
  spec.keyframe_tau = a.keyframe_tau;
  return spec;
}

pipeline::TransitionConfig transition_config(const TransitionArgs& a) {
  pipeline::TransitionConfig cfg;
  cfg.docking = a.docking;
  cfg.push_scale = a.push_scale;
  cfg.assist = !a.no_assist;
  cfg.dock_playing = a.dock_playing;
  cfg.offset_blend = !a.frozen_blend;
  cfg.window = a.window;
  if (a.handoff_dist) cfg.handoff_dist = cfg.docking_handoff_dist = *a.handoff_dist;  // a given distance serves both
  cfg.handoff_search_hz = a.handoff_hz;
  return cfg;
}

// The run's settings as summary.json records them.
nlohmann::json config_json(const TransitionArgs& a, const pipeline::TransitionConfig& cfg, double body_mass,
                           std::size_t scenarios, const std::vector<std::string>& kind_names,
                           const std::vector<std::string>& specs) {
  return {{"seed", a.seed}, {"scenarios", scenarios}, {"time_step", cfg.ragdoll.time_step},
          {"docking", cfg.docking}, {"dock_playing", cfg.dock_playing}, {"offset_blend", cfg.offset_blend}, {"window", cfg.window},
          {"velocity_weight", a.velocity_weight}, {"keyframe_tau", a.keyframe_tau},
          {"settle_time", cfg.settle_time}, {"settle_at_best", cfg.settle_at_best}, {"kinds", kind_names}, {"push_scale", cfg.push_scale},
          {"assist", cfg.assist}, {"assist_max_n", cfg.assist_max_fraction * 9.81 * body_mass},
          {"blend_time", cfg.blend_time}, {"fps", cfg.fps},
          {"handoff_search_hz", cfg.handoff_search_hz}, {"handoff_min_time", cfg.handoff_min_time},
          {"handoff_dist", cfg.handoff_dist_used()}, {"reaction_time", cfg.reaction_time},
          {"capture_point_persist_s", cfg.capture_point_persist_s}, {"assist_release_cp_m", cfg.assist_release_cp_m}, {"settle_patience", cfg.settle_patience},
          {"methods", specs},
          {"success", {{"residual_cm", cfg.success_residual_cm}, {"skate_cm", cfg.max_skate_cm},
                       {"jerk_ratio", cfg.max_jerk_ratio}, {"penetration_cm", cfg.max_penetration_cm},
                       {"jerk_floor", cfg.jerk_floor}}}};
}

// A record is reused by --resume only when everything that shapes it is the same (the scenario count
// is left out: a longer run extends a shorter one, the scenario list being a prefix).
std::string record_fingerprint(nlohmann::json shaping, const TransitionArgs& a, const data::PoseDatabase& db) {
  shaping.erase("scenarios");
  shaping["dataset"] = {{"name", a.dataset}, {"features_sha256", db.manifest.value("features_sha256", "")},
                        {"rate", a.rate}};
  return data::sha256_hex(shaping.dump());
}

void prepare_output(const fs::path& out, bool resume, bool quiet) {
  const fs::path rec_dir = out / "records";
  if (!resume && fs::exists(rec_dir)) fs::remove_all(rec_dir);  // a fresh run never mixes in old records
  for (const fs::path& d : {out / "traces", rec_dir, out / "streams"}) fs::create_directories(d);
  for (const fs::path& d : {out, out / "traces", rec_dir, out / "streams"})
    for (const auto& p : data::remove_stale_temporaries(d))
      if (!quiet) std::fprintf(stderr, "[transitions] removed %s (left by a run that was killed)\n", p.c_str());
}

// What the scenarios add up to: simulated time and its cost, and the rows that go to the output files.
struct Totals {
  double sim_seconds = 0, sim_wall = 0, sim_cpu = 0;
  int resumed = 0;
  nlohmann::json records = nlohmann::json::array();
  std::vector<float> simulated_queries;  // hand-off poses, row-major, d = the runner's dim
  std::vector<float> stream_rows;        // every trajectory's features, row-major, d = the database's dim
  std::vector<std::int64_t> starts;
};

// A scenario's record from an earlier run, or null when there is none or it was made with other settings.
nlohmann::json recorded_scenario(const fs::path& rec_path, const std::string& fingerprint, std::size_t n_methods,
                                 bool quiet) {
  if (!fs::exists(rec_path)) return nullptr;
  try {
    std::ifstream f(rec_path);
    nlohmann::json rec = nlohmann::json::parse(f);
    if (rec.value("fingerprint", "") != fingerprint || !rec.contains("records") || rec["records"].size() != n_methods)
      return nullptr;
    return rec;
  } catch (const std::exception& e) {
    if (!quiet) std::fprintf(stderr, "[transitions] %s unreadable (%s); redoing it\n", rec_path.c_str(), e.what());
    return nullptr;
  }
}

// Simulates one scenario to its hand-off, then every method from that state; writes the trajectory and,
// after it, the record that vouches for it. Returns the record; `stream` gets the trajectory.
nlohmann::json simulate_scenario(pipeline::TransitionRunner& runner, const pipeline::Scenario& sc,
                                 const std::vector<pipeline::MethodUnderTest>& methods, bool traced,
                                 const fs::path& out, const std::string& fingerprint, std::int64_t dim,
                                 Totals& t, std::vector<float>& stream) {
  pipeline::TransitionRunner::Handoff h;
  const auto ts = std::chrono::steady_clock::now();
  try {
    h = runner.simulate_to_handoff(sc);
  } catch (const std::exception& e) {
    h.failure = std::string("scenario error: ") + e.what();
  }
  t.sim_wall += std::chrono::duration<double>(std::chrono::steady_clock::now() - ts).count();
  t.sim_seconds += h.sim_seconds;
  t.sim_cpu += h.cpu_s;
  nlohmann::json rec = {{"schema_version", 2}, {"kind", "transition-record"}, {"fingerprint", fingerprint},
                        {"scenario_id", sc.id}, {"records", nlohmann::json::array()},
                        {"handoff_query", h.failure.empty() ? nlohmann::json(h.query) : nlohmann::json(nullptr)}};
  for (const auto& method : methods) {
    pipeline::ScenarioResult r;
    const auto tm = std::chrono::steady_clock::now();
    try {
      r = runner.finish(sc, h, method);
    } catch (const std::exception& e) {
      r.method = method.spec;
      r.scenario = sc;
      r.failure_reason = std::string("error: ") + e.what();
      r.failures = {r.failure_reason};
    }
    t.sim_wall += std::chrono::duration<double>(std::chrono::steady_clock::now() - tm).count() - r.search_s;
    t.sim_seconds += r.sim_seconds;
    t.sim_cpu += r.cpu_s;
    if (traced)
      write_json(out / "traces" / (file_safe(method.spec) + "__" + sc.id + ".json"),
                 with_traits(pipeline::trace_json(r, runner.config().fps), method.spec));
    rec["records"].push_back(r.to_json());
  }
  stream = h.stream;
  const fs::path rec_dir = out / "records";
  if (!stream.empty() && static_cast<std::int64_t>(stream.size()) % dim == 0)
    data::write_npy((rec_dir / (sc.id + ".stream.npy")).string(), stream.data(),
                    static_cast<std::int64_t>(stream.size()) / dim, dim);
  write_json(rec_dir / (sc.id + ".json"), rec);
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

// The streams and the hand-off queries beside summary.json, which `doc` names with their checksums.
void write_query_files(const fs::path& out, const Totals& t, std::int64_t dim, std::int64_t query_dim,
                       double rate_hz, nlohmann::json& doc) {
  if (!t.stream_rows.empty()) {
    const fs::path stream_dir = out / "streams";
    const std::int64_t rows = static_cast<std::int64_t>(t.stream_rows.size()) / dim;
    data::write_npy((stream_dir / "queries.npy").string(), t.stream_rows.data(), rows, dim);
    data::write_npy_1d((stream_dir / "starts.npy").string(), t.starts);
    doc["streams"] = {{"queries", "streams/queries.npy"}, {"starts", "streams/starts.npy"}, {"rows", rows},
                      {"trajectories", t.starts.size()}, {"rate_hz", rate_hz},
                      {"sha256", data::sha256_file((stream_dir / "queries.npy").string())}};
  }
  if (!t.simulated_queries.empty()) {
    const std::string sq = (out / "simulated_queries.npy").string();
    const std::int64_t rows = static_cast<std::int64_t>(t.simulated_queries.size()) / query_dim;
    data::write_npy(sq, t.simulated_queries.data(), rows, query_dim);
    doc["simulated_queries"] = {{"file", "simulated_queries.npy"}, {"rows", rows}, {"sha256", data::sha256_file(sq)}};
  }
}

// One line per method on stdout: success, the means and the two deltas the issue singles out.
void print_summary(const std::vector<std::string>& specs, const nlohmann::json& summaries) {
  auto g = [](const nlohmann::json& j, const char* k) { return j.contains(k) && j[k].is_number() ? j[k].get<double>() : NAN; };
  for (const auto& s : specs) {
    const auto& all = summaries[s]["kinds"]["all"];
    const auto& d = all["delta_vs_brute"];
    std::printf("%-22s n=%d success %5.1f%%  latency %7.1f us  residual %5.2f cm  jump %5.2f cm  skate %5.2f cm  "
                "jerk %5.2f  t_back %.2f s",
                s.c_str(), all["n"].get<int>(), 100 * g(all, "success_rate"), g(all, "search_latency_us_mean"),
                g(all, "settle_residual_cm_mean"), g(all, "blend_jump_cm_mean"), g(all, "foot_skate_cm_mean"),
                g(all, "jerk_ratio_mean"), g(all, "time_to_mocap_s_mean"));
    if (d.is_object())
      std::printf("  Δjump %+.2f [%+.2f, %+.2f]  Δt %+.3f [%+.3f, %+.3f]", g(d["blend_jump_cm"], "mean"),
                  g(d["blend_jump_cm"], "ci95_lo"), g(d["blend_jump_cm"], "ci95_hi"), g(d["time_to_mocap_s"], "mean"),
                  g(d["time_to_mocap_s"], "ci95_lo"), g(d["time_to_mocap_s"], "ci95_hi"));
    std::printf("\n");
  }
}

void run(const TransitionArgs& a) {
  const bool quiet = global_options().quiet;
  const std::vector<std::string> specs = method_specs(a, quiet);
  std::vector<std::string> kind_names = split_specs(a.kinds);
  if (kind_names.empty())
    for (const auto& k : pipeline::scenario_kinds()) kind_names.push_back(k.name);
  const std::vector<pipeline::ScenarioKind> kinds = pipeline::scenario_kinds(kind_names);  // unknown: error now
  check_numbers(a);

  const std::string data_dir = data::resolve_data_dir(global_options().data_dir);
  data::Progress progress = nullptr;
  if (!quiet) progress = [](const std::string& line) { std::fprintf(stderr, "[transitions] %s\n", line.c_str()); };
  const std::string db_path = data::ensure_database(database_spec(a), data_dir, search::exact_knn, progress);
  const data::PoseDatabase db = data::load_database(db_path, false);
  const pipeline::TransitionConfig cfg = transition_config(a);
  pipeline::TransitionRunner runner(db, data_dir, cfg);
  if (!quiet)
    std::fprintf(stderr, "[transitions] database %s: %lld DeepMimic rows of %lld, d = %lld\n", db_path.c_str(),
                 static_cast<long long>(runner.row_count()), static_cast<long long>(db.size()),
                 static_cast<long long>(db.dim()));
  std::vector<pipeline::MethodUnderTest> methods;
  for (const auto& s : specs) {
    methods.push_back(runner.make_method(s));
    if (!quiet) std::fprintf(stderr, "[transitions] built %s in %.3f s\n", s.c_str(), methods.back().build_s);
  }
  const std::vector<pipeline::Scenario> scenarios = pipeline::make_scenarios(kinds, a.scenarios, a.seed);
  const nlohmann::json config = config_json(a, cfg, runner.body_mass(), scenarios.size(), kind_names, specs);
  const std::string fingerprint = record_fingerprint(config, a, db);
  const fs::path out(a.out);
  prepare_output(out, a.resume, quiet);

  Totals t;
  const auto t0 = std::chrono::steady_clock::now();
  for (std::size_t i = 0; i < scenarios.size(); ++i) {
    const auto& sc = scenarios[i];
    nlohmann::json rec = a.resume ? recorded_scenario(out / "records" / (sc.id + ".json"), fingerprint, methods.size(), quiet)
                                  : nlohmann::json(nullptr);
    std::vector<float> stream;
    const bool resumed = !rec.is_null();
    if (resumed) {
      ++t.resumed;
      const fs::path part = out / "records" / (sc.id + ".stream.npy");
      if (fs::exists(part)) stream = data::read_npy<float>(part.string()).data;
    } else {
      rec = simulate_scenario(runner, sc, methods, static_cast<int>(i) < a.traces, out, fingerprint, db.dim(), t, stream);
    }
    collect(rec, stream, runner.dim(), db.dim(), t);
    if (!quiet)
      report_progress(rec, i, scenarios.size(), sc.id, methods.size(),
                      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), resumed);
  }

  std::vector<bool> exact;
  for (const auto& m : methods) exact.push_back(m.exact);
  nlohmann::json summaries = pipeline::summarise_methods(t.records, specs, exact, kind_names, "brute");
  for (std::size_t m = 0; m < methods.size(); ++m) summaries[specs[m]]["build_s"] = methods[m].build_s;
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  nlohmann::json doc = {{"schema_version", 2},
                        {"kind", "transitions"},
                        {"environment", posebench::bench::environment_json()},
                        {"dataset", {{"name", a.dataset}, {"path", db_path}, {"n_base", db.size()},
                                     {"rows_searched", runner.row_count()}, {"dim", db.dim()},
                                     {"features_sha256", db.manifest.value("features_sha256", "")}}},
                        {"config", config},
                        {"timing", {{"wall_s", wall}, {"resumed_scenarios", t.resumed}, {"simulated_s", t.sim_seconds},
                                    {"simulation_wall_s", t.sim_wall}, {"simulation_cpu_s", t.sim_cpu},
                                    {"realtime_factor", t.sim_wall > 0 ? t.sim_seconds / t.sim_wall : 0.0},
                                    {"realtime_factor_cpu", t.sim_cpu > 0 ? t.sim_seconds / t.sim_cpu : 0.0}}},
                        {"methods", summaries},
                        {"scenarios", t.records}};
  // The streams, then summary.json last: it marks a finished run and names the files it goes with.
  write_query_files(out, t, db.dim(), runner.dim(), cfg.handoff_search_hz, doc);
  write_json(out / "summary.json", doc);
  print_summary(specs, summaries);
  std::printf("simulated %.1f s: %.1f s wall (%.1fx real time), %.1f s CPU; %d scenarios resumed; total %.1f s; wrote %s\n",
              t.sim_seconds, t.sim_wall, t.sim_wall > 0 ? t.sim_seconds / t.sim_wall : 0.0, t.sim_cpu, t.resumed, wall,
              (out / "summary.json").c_str());
}

}  // namespace

POSEBENCH_REGISTER_COMMAND(50, [](CLI::App& app) {
  auto args = std::make_shared<TransitionArgs>();
  auto* c = app.add_subcommand(
      "transitions",
      "Score search methods by the ragdoll -> mocap transitions they produce: impacts knock the DeepMimic\n"
      "ragdoll out of mocap, the simulated pose is searched in the pose database, the settle controller\n"
      "drives toward the match and the motion blends back into mocap. Writes OUT/summary.json and traces.");
  c->add_option("--dataset", args->dataset, "pose database to search (its DeepMimic rows are used)")->capture_default_str();
  c->add_option("--methods", args->methods,
                "comma-separated search specs, e.g. brute,kdtree,bbd(eps=0.2) (default: brute,kdtree,bbd(eps=0.2),decoupled,lsh "
                "as far as registered)");
  c->add_option("--scenarios", args->scenarios, "number of scenarios drawn from the grid (<= 0: the whole grid)")->capture_default_str();
  c->add_option("--seed", args->seed, "scenario seed")->capture_default_str();
  c->add_option("--out", args->out, "output folder")->capture_default_str();
  c->add_option("--traces", args->traces, "write per-frame traces of the first N scenarios")->capture_default_str();
  c->add_option("--rate", args->rate, "database frame rate (Hz)")->capture_default_str();
  c->add_flag("--docking", args->docking, "add Zordan et al. 2004 docking forces while settling");
  c->add_option("--kinds", args->kinds,
                "comma-separated scenario kinds: stand-push, walk-hit, action-hit, fall (default: all, equal shares)");
  c->add_option("--push-scale", args->push_scale, "multiplies every impulse; 0 = no push at all")->capture_default_str();
  c->add_flag("--no-assist", args->no_assist, "no capped root assistance while tracking (pure PD tracking + balance)");
  c->add_flag("--resume", args->resume,
              "reuse OUT/records/ of an interrupted run with the same settings; only unrecorded scenarios run");
  c->add_flag("--frozen-blend", args->frozen_blend,
              "blend from the frozen last simulated pose (the original blend) instead of decaying its offset");
  c->add_option("--velocity-weight", args->velocity_weight,
                "velocity features in the database and the query (weight; 0: positions only)")->capture_default_str();
  c->add_option("--keyframe-tau", args->keyframe_tau,
                "search a keyframe-reduced database (feature-space m; 0: every frame)")->capture_default_str();
  c->add_option("--window", args->window,
                "windowed search: match the last W simulated poses (at the database rate) against W consecutive frames")
      ->capture_default_str();
  c->add_flag("--dock-playing", args->dock_playing, "settle (and dock) toward the matched clip playing on, not a frozen frame");
  char handoff_help[160];
  std::snprintf(handoff_help, sizeof handoff_help,
                "hand off as soon as brute's match distance (feature units) is at most this (default: %g, with "
                "--docking %g)",
                pipeline::TransitionConfig{}.handoff_dist, pipeline::TransitionConfig{}.docking_handoff_dist);
  c->add_option("--handoff-dist", args->handoff_dist, handoff_help);
  c->add_option("--handoff-hz", args->handoff_hz, "rate of the exact searches while simulating (0: no early hand-off)")
      ->capture_default_str();
  c->add_option("--config", args->config, "JSON config (e.g. bench/configs/transitions.json); command-line options win");
  c->callback([args, c] {
    apply_config(*args, *c);
    run(*args);
  });
});

}  // namespace posebench::cli
