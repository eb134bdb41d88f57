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
  double handoff_dist = pipeline::TransitionConfig{}.handoff_dist;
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

// A 1-d int64 .npy (numpy's own layout), through the durable writer.
void write_npy_1d(const fs::path& path, const std::vector<std::int64_t>& v) {
  std::string dict = "{'descr': '<i8', 'fortran_order': False, 'shape': (" + std::to_string(v.size()) + ",), }";
  const std::size_t unpadded = 10 + dict.size() + 1;
  dict.append((64 - unpadded % 64) % 64, ' ');
  dict.push_back('\n');
  const char head[10] = {'\x93', 'N', 'U', 'M', 'P', 'Y', 1, 0, static_cast<char>(dict.size() & 0xff),
                         static_cast<char>(dict.size() >> 8)};
  data::write_file_atomic(path.string(), {std::string_view(head, 10), dict,
                                          std::string_view(reinterpret_cast<const char*>(v.data()),
                                                           v.size() * sizeof(std::int64_t))});
}

void validate_spec(const std::string& s) {
  if (pipeline::is_rank_spec(s)) pipeline::parse_rank_spec(s);
  else search::parse_spec(s);
}

void run(const TransitionArgs& a) {
  const bool quiet = global_options().quiet;
  // Methods first: an unknown spec is an error before any work.
  std::vector<std::string> specs = split_specs(a.methods.empty() ? default_methods() : a.methods);
  if (specs.empty()) throw std::runtime_error("transitions: no methods (give --methods SPEC[,SPEC...])");
  for (const auto& s : specs) validate_spec(s);
  // Every method is scored against brute force on the same hand-off, so brute always runs (first).
  if (std::find(specs.begin(), specs.end(), "brute") == specs.end()) {
    specs.insert(specs.begin(), "brute");
    if (!quiet) std::fprintf(stderr, "[transitions] added brute: every method's deltas are against it\n");
  }
  std::vector<std::string> kind_names = split_specs(a.kinds);
  if (kind_names.empty())
    for (const auto& k : pipeline::scenario_kinds()) kind_names.push_back(k.name);
  const std::vector<pipeline::ScenarioKind> kinds = pipeline::scenario_kinds(kind_names);  // unknown: error now
  if (!(a.push_scale >= 0) || !std::isfinite(a.push_scale))
    throw std::runtime_error("transitions: --push-scale must be a finite number >= 0 (got " + std::to_string(a.push_scale) + ")");
  if (!std::isfinite(a.handoff_dist) || a.handoff_dist < 0)
    throw std::runtime_error("transitions: --handoff-dist must be a finite number >= 0 (got " + std::to_string(a.handoff_dist) + ")");
  if (!std::isfinite(a.handoff_hz) || a.handoff_hz < 0)
    throw std::runtime_error("transitions: --handoff-hz must be a finite number >= 0 (got " + std::to_string(a.handoff_hz) + ")");

  const std::string data_dir = data::resolve_data_dir(global_options().data_dir);
  data::DatabaseSpec spec;
  spec.name = a.dataset;
  spec.rate_hz = a.rate;
  spec.holdout_every = 0;  // every clip in the base: the getup clips must be findable
  if (!std::isfinite(a.velocity_weight) || a.velocity_weight < 0)
    throw std::runtime_error("transitions: --velocity-weight must be a finite number >= 0");
  if (!std::isfinite(a.keyframe_tau) || a.keyframe_tau < 0)
    throw std::runtime_error("transitions: --keyframe-tau must be a finite number >= 0");
  spec.velocity_weight = a.velocity_weight;
  spec.keyframe_tau = a.keyframe_tau;
  data::Progress progress = nullptr;
  if (!quiet) progress = [](const std::string& line) { std::fprintf(stderr, "[transitions] %s\n", line.c_str()); };
  const std::string db_path = data::ensure_database(spec, data_dir, search::exact_knn, progress);
  const data::PoseDatabase db = data::load_database(db_path, false);

  pipeline::TransitionConfig cfg;
  cfg.docking = a.docking;
  cfg.push_scale = a.push_scale;
  cfg.assist = !a.no_assist;
  cfg.dock_playing = a.dock_playing;
  cfg.offset_blend = !a.frozen_blend;
  cfg.window = a.window;
  cfg.handoff_dist = a.handoff_dist;
  cfg.handoff_search_hz = a.handoff_hz;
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

  nlohmann::json config = {{"seed", a.seed}, {"scenarios", scenarios.size()}, {"time_step", cfg.ragdoll.time_step},
                           {"docking", cfg.docking}, {"dock_playing", cfg.dock_playing}, {"offset_blend", cfg.offset_blend}, {"window", cfg.window},
                           {"velocity_weight", a.velocity_weight}, {"keyframe_tau", a.keyframe_tau},
                           {"settle_time", cfg.settle_time}, {"kinds", kind_names}, {"push_scale", cfg.push_scale},
                           {"assist", cfg.assist}, {"assist_max_n", cfg.assist_max_fraction * 9.81 * runner.body_mass()},
                           {"blend_time", cfg.blend_time}, {"fps", cfg.fps},
                           {"handoff_search_hz", cfg.handoff_search_hz}, {"handoff_min_time", cfg.handoff_min_time},
                           {"handoff_dist", cfg.handoff_dist}, {"reaction_time", cfg.reaction_time},
                           {"methods", specs},
                           {"success", {{"residual_cm", cfg.success_residual_cm}, {"skate_cm", cfg.max_skate_cm},
                                        {"jerk_ratio", cfg.max_jerk_ratio}, {"penetration_cm", cfg.max_penetration_cm},
                                        {"jerk_floor", cfg.jerk_floor}}}};
  // A record is reused by --resume only when everything that shapes it is the same (the scenario count
  // is left out: a longer run extends a shorter one, the scenario list being a prefix).
  nlohmann::json shaping = config;
  shaping.erase("scenarios");
  shaping["dataset"] = {{"name", a.dataset}, {"features_sha256", db.manifest.value("features_sha256", "")},
                        {"rate", a.rate}};
  const std::string fingerprint = data::sha256_hex(shaping.dump());

  const fs::path out(a.out), rec_dir = out / "records", stream_dir = out / "streams";
  if (!a.resume && fs::exists(rec_dir)) fs::remove_all(rec_dir);  // a fresh run never mixes in old records
  fs::create_directories(out / "traces");
  fs::create_directories(rec_dir);
  fs::create_directories(stream_dir);
  for (const fs::path& d : {out, out / "traces", rec_dir, stream_dir})
    for (const auto& p : data::remove_stale_temporaries(d))
      if (!quiet) std::fprintf(stderr, "[transitions] removed %s (left by a run that was killed)\n", p.c_str());

  nlohmann::json records = nlohmann::json::array();
  std::vector<float> simulated_queries;  // handoff poses, row-major, d = db.dim()
  std::vector<float> stream_rows;        // every trajectory's features, row-major
  std::vector<std::int64_t> starts;
  const auto t0 = std::chrono::steady_clock::now();
  double sim_seconds = 0, sim_wall = 0, sim_cpu = 0;
  int resumed = 0;
  std::vector<double> build_s;
  for (const auto& m : methods) build_s.push_back(m.build_s);
  for (std::size_t i = 0; i < scenarios.size(); ++i) {
    const auto& sc = scenarios[i];
    const fs::path rec_path = rec_dir / (sc.id + ".json"), part_path = rec_dir / (sc.id + ".stream.npy");
    nlohmann::json rec;
    if (a.resume && fs::exists(rec_path)) {
      try {
        std::ifstream f(rec_path);
        rec = nlohmann::json::parse(f);
        if (rec.value("fingerprint", "") != fingerprint || !rec.contains("records") ||
            rec["records"].size() != methods.size())
          rec = nullptr;
      } catch (const std::exception& e) {
        if (!quiet) std::fprintf(stderr, "[transitions] %s unreadable (%s); redoing it\n", rec_path.c_str(), e.what());
        rec = nullptr;
      }
    }
    std::vector<float> stream;
    const bool was_resumed = !rec.is_null();
    if (was_resumed) {
      ++resumed;
      if (fs::exists(part_path)) {
        const auto arr = data::read_npy<float>(part_path.string());
        stream = arr.data;
      }
    } else {
      pipeline::TransitionRunner::Handoff h;
      const auto ts = std::chrono::steady_clock::now();
      try {
        h = runner.simulate_to_handoff(sc);
      } catch (const std::exception& e) {
        h.failure = std::string("scenario error: ") + e.what();
      }
      sim_wall += std::chrono::duration<double>(std::chrono::steady_clock::now() - ts).count();
      sim_seconds += h.sim_seconds;
      sim_cpu += h.cpu_s;
      rec = {{"schema_version", 2}, {"kind", "transition-record"}, {"fingerprint", fingerprint},
             {"scenario_id", sc.id}, {"records", nlohmann::json::array()},
             {"handoff_query", h.failure.empty() ? nlohmann::json(h.query) : nlohmann::json(nullptr)}};
      for (std::size_t m = 0; m < methods.size(); ++m) {
        pipeline::ScenarioResult r;
        const auto tm = std::chrono::steady_clock::now();
        try {
          r = runner.finish(sc, h, methods[m]);
        } catch (const std::exception& e) {
          r.method = methods[m].spec;
          r.scenario = sc;
          r.failure_reason = std::string("error: ") + e.what();
          r.failures = {r.failure_reason};
        }
        sim_wall += std::chrono::duration<double>(std::chrono::steady_clock::now() - tm).count() - r.search_s;
        sim_seconds += r.sim_seconds;
        sim_cpu += r.cpu_s;
        if (static_cast<int>(i) < a.traces)
          write_json(out / "traces" / (file_safe(methods[m].spec) + "__" + sc.id + ".json"),
                     with_traits(pipeline::trace_json(r, cfg.fps), methods[m].spec));
        rec["records"].push_back(r.to_json());
      }
      stream = h.stream;
      // The stream part first, then the record that vouches for it.
      if (!stream.empty() && static_cast<std::int64_t>(stream.size()) % db.dim() == 0)
        data::write_npy(part_path.string(), stream.data(), static_cast<std::int64_t>(stream.size()) / db.dim(), db.dim());
      write_json(rec_path, rec);
    }
    for (const auto& r : rec["records"]) records.push_back(r);
    if (rec["handoff_query"].is_array() && static_cast<int>(rec["handoff_query"].size()) == runner.dim())
      for (const auto& v : rec["handoff_query"]) simulated_queries.push_back(v.get<float>());
    if (!stream.empty() && static_cast<std::int64_t>(stream.size()) % db.dim() == 0) {
      starts.push_back(static_cast<std::int64_t>(stream_rows.size()) / db.dim());
      stream_rows.insert(stream_rows.end(), stream.begin(), stream.end());
    }
    if (!quiet) {
      const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      int ok = 0;
      for (const auto& r : rec["records"]) ok += r.value("success", false);
      const auto& first = rec["records"][0];
      std::fprintf(stderr, "[transitions] %zu/%zu %s: %s, hand-off %s, %d/%zu methods ok, %.1f s elapsed%s\n", i + 1,
                   scenarios.size(), sc.id.c_str(), first.value("fell", false) ? "fell" : "stood",
                   first.value("handoff_reason", "").c_str(), ok, methods.size(), el, was_resumed ? " (resumed)" : "");
    }
  }
  std::vector<bool> exact;
  for (const auto& m : methods) exact.push_back(m.exact);
  nlohmann::json summaries = pipeline::summarise_methods(records, specs, exact, kind_names, "brute");
  for (std::size_t m = 0; m < methods.size(); ++m) summaries[specs[m]]["build_s"] = build_s[m];
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  nlohmann::json doc = {{"schema_version", 2},
                        {"kind", "transitions"},
                        {"environment", posebench::bench::environment_json()},
                        {"dataset", {{"name", a.dataset}, {"path", db_path}, {"n_base", db.size()},
                                     {"rows_searched", runner.row_count()}, {"dim", db.dim()},
                                     {"features_sha256", db.manifest.value("features_sha256", "")}}},
                        {"config", config},
                        {"timing", {{"wall_s", wall}, {"resumed_scenarios", resumed}, {"simulated_s", sim_seconds},
                                    {"simulation_wall_s", sim_wall}, {"simulation_cpu_s", sim_cpu},
                                    {"realtime_factor", sim_wall > 0 ? sim_seconds / sim_wall : 0.0},
                                    {"realtime_factor_cpu", sim_cpu > 0 ? sim_seconds / sim_cpu : 0.0}}},
                        {"methods", summaries},
                        {"scenarios", records}};
  // The streams, then summary.json last: it marks a finished run and names the files it goes with.
  if (!stream_rows.empty()) {
    const std::int64_t rows = static_cast<std::int64_t>(stream_rows.size()) / db.dim();
    data::write_npy((stream_dir / "queries.npy").string(), stream_rows.data(), rows, db.dim());
    write_npy_1d(stream_dir / "starts.npy", starts);
    doc["streams"] = {{"queries", "streams/queries.npy"}, {"starts", "streams/starts.npy"}, {"rows", rows},
                      {"trajectories", starts.size()}, {"rate_hz", cfg.handoff_search_hz},
                      {"sha256", data::sha256_file((stream_dir / "queries.npy").string())}};
  }
  if (!simulated_queries.empty()) {
    const std::string sq = (out / "simulated_queries.npy").string();
    data::write_npy(sq, simulated_queries.data(), static_cast<std::int64_t>(simulated_queries.size()) / runner.dim(),
                    runner.dim());
    doc["simulated_queries"] = {{"file", "simulated_queries.npy"},
                                {"rows", static_cast<std::int64_t>(simulated_queries.size()) / runner.dim()},
                                {"sha256", data::sha256_file(sq)}};
  }
  write_json(out / "summary.json", doc);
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
  std::printf("simulated %.1f s: %.1f s wall (%.1fx real time), %.1f s CPU; %d scenarios resumed; total %.1f s; wrote %s\n",
              sim_seconds, sim_wall, sim_wall > 0 ? sim_seconds / sim_wall : 0.0, sim_cpu, resumed, wall,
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
  c->add_option("--handoff-dist", args->handoff_dist,
                "hand off as soon as brute's match distance (feature units) is at most this")->capture_default_str();
  c->add_option("--handoff-hz", args->handoff_hz, "rate of the exact searches while simulating (0: no early hand-off)")
      ->capture_default_str();
  c->add_option("--config", args->config, "JSON config (e.g. bench/configs/transitions.json); command-line options win");
  c->callback([args, c] {
    apply_config(*args, *c);
    run(*args);
  });
});

}  // namespace posebench::cli
