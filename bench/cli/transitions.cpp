// `posebench transitions`: the hybrid ragdoll <-> mocap pipeline (bench/pipeline/transitions.h), scored
// per search method. Writes OUT/summary.json (per-method summaries + per-scenario records) and
// OUT/traces/<method>__<scenario>.json for the first --traces scenarios.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "bench/cli/command.h"
#include "bench/harness/environment.h"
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
};

// The method's traits from the registry travel with its trace, so the report needs no list of methods.
nlohmann::json with_traits(nlohmann::json trace, const std::string& spec) {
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
                                          "kinds", "push_scale", "assist", "description"};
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
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error("transitions: " + a.config + ": " + e.what());
  }
}

void run(const TransitionArgs& a) {
  const bool quiet = global_options().quiet;
  // Methods first: an unknown spec is an error before any work.
  const std::vector<std::string> specs = split_specs(a.methods.empty() ? default_methods() : a.methods);
  if (specs.empty()) throw std::runtime_error("transitions: no methods (give --methods SPEC[,SPEC...])");
  for (const auto& s : specs) search::parse_spec(s);
  std::vector<std::string> kind_names = split_specs(a.kinds);
  if (kind_names.empty())
    for (const auto& k : pipeline::scenario_kinds()) kind_names.push_back(k.name);
  const std::vector<pipeline::ScenarioKind> kinds = pipeline::scenario_kinds(kind_names);  // unknown: error now
  if (!(a.push_scale >= 0) || !std::isfinite(a.push_scale))
    throw std::runtime_error("transitions: --push-scale must be a finite number >= 0 (got " + std::to_string(a.push_scale) + ")");

  const std::string data_dir = data::resolve_data_dir(global_options().data_dir);
  data::DatabaseSpec spec;
  spec.name = a.dataset;
  spec.rate_hz = a.rate;
  spec.holdout_every = 0;  // every clip in the base: the getup clips must be findable
  data::Progress progress = nullptr;
  if (!quiet) progress = [](const std::string& line) { std::fprintf(stderr, "[transitions] %s\n", line.c_str()); };
  const std::string db_path = data::ensure_database(spec, data_dir, search::exact_knn, progress);
  const data::PoseDatabase db = data::load_database(db_path, false);

  pipeline::TransitionConfig cfg;
  cfg.docking = a.docking;
  cfg.push_scale = a.push_scale;
  cfg.assist = !a.no_assist;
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
  const std::vector<pipeline::Scenario> scenarios =
      pipeline::make_scenarios(kinds, a.scenarios, a.seed);

  fs::create_directories(fs::path(a.out) / "traces");
  for (const fs::path& d : {fs::path(a.out), fs::path(a.out) / "traces"})
    for (const auto& p : data::remove_stale_temporaries(d))
      if (!quiet) std::fprintf(stderr, "[transitions] removed %s (left by a run that was killed)\n", p.c_str());
  std::vector<std::vector<pipeline::ScenarioResult>> results(methods.size());
  nlohmann::json records = nlohmann::json::array();
  const auto t0 = std::chrono::steady_clock::now();
  double sim_seconds = 0, sim_wall = 0, sim_cpu = 0;
  std::vector<float> simulated_queries;  // handoff poses, row-major, d = db.dim()
  for (std::size_t i = 0; i < scenarios.size(); ++i) {
    const auto& sc = scenarios[i];
    pipeline::TransitionRunner::Handoff h;
    const auto ts = std::chrono::steady_clock::now();
    try {
      h = runner.simulate_to_handoff(sc);
    } catch (const std::exception& e) {
      h.failure = std::string("scenario error: ") + e.what();
    }
    sim_wall += std::chrono::duration<double>(std::chrono::steady_clock::now() - ts).count();
    // The pose each method is asked to match: what the seed method really queries with. Saved so the
    // benchmark harness can run every method on these poses too (config "query_files").
    if (h.failure.empty() && static_cast<std::int64_t>(h.query.size()) == db.dim())
      simulated_queries.insert(simulated_queries.end(), h.query.begin(), h.query.end());
    sim_seconds += h.sim_seconds;
    sim_cpu += h.cpu_s;
    for (std::size_t m = 0; m < methods.size(); ++m) {
      pipeline::ScenarioResult r;
      const auto tm = std::chrono::steady_clock::now();
      try {
        r = runner.finish(sc, h, methods[m]);
      } catch (const std::exception& e) {
        r.method = methods[m].spec;
        r.scenario = sc;
        r.failure_reason = std::string("error: ") + e.what();
      }
      sim_wall += std::chrono::duration<double>(std::chrono::steady_clock::now() - tm).count() - r.search_s;
      sim_seconds += r.sim_seconds;
      sim_cpu += r.cpu_s;
      if (static_cast<int>(i) < a.traces)
        write_json(fs::path(a.out) / "traces" / (file_safe(methods[m].spec) + "__" + sc.id + ".json"),
                   with_traits(pipeline::trace_json(r, cfg.fps), methods[m].spec));
      records.push_back(r.to_json());
      r.trace = {};
      results[m].push_back(std::move(r));
    }
    if (!quiet) {
      const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      int ok = 0;
      for (auto& v : results) ok += v.back().success;
      std::fprintf(stderr, "[transitions] %zu/%zu %s: %s%s, %d/%zu methods ok, %.1f s elapsed\n", i + 1, scenarios.size(),
                   sc.id.c_str(), h.fell ? "fell" : "stood", h.failure.empty() ? "" : (" FAILED: " + h.failure).c_str(), ok,
                   methods.size(), el);
    }
  }
  nlohmann::json summaries = nlohmann::json::array();
  for (std::size_t m = 0; m < methods.size(); ++m) {
    nlohmann::json s = pipeline::summarise(methods[m].spec, results[m]);
    s["build_s"] = methods[m].build_s;
    nlohmann::json by_kind = nlohmann::json::object();
    for (const auto& k : kinds) {
      std::vector<pipeline::ScenarioResult> of_kind;
      for (const auto& r : results[m])
        if (r.scenario.kind == k.name) of_kind.push_back(r);
      if (!of_kind.empty()) by_kind[k.name] = pipeline::summarise(methods[m].spec, of_kind);
    }
    s["by_kind"] = by_kind;
    summaries.push_back(s);
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  nlohmann::json doc = {{"schema_version", 1},
                        {"kind", "transitions"},
                        {"environment", posebench::bench::environment_json()},
                        {"dataset", {{"name", a.dataset}, {"path", db_path}, {"n_base", db.size()},
                                     {"rows_searched", runner.row_count()}, {"dim", db.dim()},
                                     {"features_sha256", db.manifest.value("features_sha256", "")}}},
                        {"config", {{"seed", a.seed}, {"scenarios", scenarios.size()}, {"time_step", cfg.ragdoll.time_step},
                                    {"docking", cfg.docking}, {"settle_time", cfg.settle_time},
                                    {"kinds", kind_names}, {"push_scale", cfg.push_scale}, {"assist", cfg.assist},
                                    {"assist_max_n", cfg.assist_max_fraction * 9.81 * runner.body_mass()},
                                    {"blend_time", cfg.blend_time}, {"fps", cfg.fps}}},
                        {"timing", {{"wall_s", wall}, {"simulated_s", sim_seconds}, {"simulation_wall_s", sim_wall},
                                    {"simulation_cpu_s", sim_cpu},
                                    {"realtime_factor", sim_wall > 0 ? sim_seconds / sim_wall : 0.0},
                                    {"realtime_factor_cpu", sim_cpu > 0 ? sim_seconds / sim_cpu : 0.0}}},
                        {"methods", summaries},
                        {"scenarios", records}};
  // summary.json last: it marks a finished run, and names the simulated queries it goes with (a
  // killed later run may have replaced them).
  if (!simulated_queries.empty()) {
    const std::string sq = (fs::path(a.out) / "simulated_queries.npy").string();
    data::write_npy(sq, simulated_queries.data(), static_cast<std::int64_t>(simulated_queries.size()) / db.dim(),
                    db.dim());
    doc["simulated_queries"] = {{"file", "simulated_queries.npy"},
                                {"rows", static_cast<std::int64_t>(simulated_queries.size()) / db.dim()},
                                {"sha256", data::sha256_file(sq)}};
  }
  write_json(fs::path(a.out) / "summary.json", doc);
  for (const auto& s : summaries)
    std::printf("%-28s n=%d success %.1f%%  latency %.1f us  match %.4f (ratio %.3f)  settle %.2f cm  t_back %.2f s\n",
                s["method"].get<std::string>().c_str(), s["n"].get<int>(), 100 * s["success_rate"].get<double>(),
                s["latency_us_mean"].is_null() ? NAN : s["latency_us_mean"].get<double>(),
                s["match_dist_mean"].is_null() ? NAN : s["match_dist_mean"].get<double>(),
                s["match_ratio_mean"].is_null() ? NAN : s["match_ratio_mean"].get<double>(),
                s["settle_residual_cm_mean"].is_null() ? NAN : s["settle_residual_cm_mean"].get<double>(),
                s["time_to_mocap_s_mean"].is_null() ? NAN : s["time_to_mocap_s_mean"].get<double>());
  std::printf("simulated %.1f s: %.1f s wall (%.1fx real time), %.1f s CPU (%.1fx real time on one core); total %.1f s; "
              "wrote %s\n",
              sim_seconds, sim_wall, sim_wall > 0 ? sim_seconds / sim_wall : 0.0, sim_cpu,
              sim_cpu > 0 ? sim_seconds / sim_cpu : 0.0, wall, (fs::path(a.out) / "summary.json").c_str());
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
  c->add_option("--config", args->config, "JSON config (e.g. bench/configs/transitions.json); command-line options win");
  c->callback([args, c] {
    apply_config(*args, *c);
    run(*args);
  });
});

}  // namespace posebench::cli
