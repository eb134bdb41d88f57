// `posebench transitions`: option parsing only. The run itself (the hybrid ragdoll <-> mocap pipeline
// scored per search method against brute force on the same hand-off, its records, traces, streams and
// summary.json) is pipeline::run_transitions (bench/pipeline/transition_run.h).
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <optional>

#include "bench/cli/command.h"
#include "bench/harness/environment.h"
#include "bench/harness/shard.h"
#include "bench/pipeline/loop_latency.h"
#include "bench/pipeline/transition_run.h"
#include "bench/pipeline/tunables.h"
#include "datasets_tools/data_dir.h"
#include "search/registry.h"

namespace posebench::cli {
namespace {

struct TransitionArgs {
  std::string config;
  std::string methods, kinds;  // comma-separated; commas inside parentheses belong to a spec
  bool no_assist = false, frozen_blend = false, no_blend_velocity = false, no_stepping = false;
  std::vector<std::string> set;         // --set NAME=VALUE
  std::vector<std::string> latencies;   // --latency-us SPEC=L
  std::string latency_file;             // --latency-file FILE
  std::string shard = "0/1";            // --shard I/N or auto
  int shard_count = 0;                  // --shard-count N (Kubernetes)
  pipeline::TransitionRunOptions run;
};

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

std::string joined(const nlohmann::json& list) {
  std::string out;
  for (const auto& m : list) out += (out.empty() ? "" : ",") + m.get<std::string>();
  return out;
}

// bench/configs/transitions.json style; each key and the command-line option that wins over it.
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
  pipeline::TransitionRunOptions& o = a.run;
  using Set = std::function<void(const nlohmann::json&)>;
  const std::map<std::string, std::pair<const char*, Set>> keys = {
      {"description", {nullptr, [](const nlohmann::json&) {}}},
      {"dataset", {"--dataset", [&](const nlohmann::json& v) { o.dataset = v.get<std::string>(); }}},
      {"methods", {"--methods", [&](const nlohmann::json& v) { a.methods = joined(v); }}},
      {"scenarios", {"--scenarios", [&](const nlohmann::json& v) { o.scenarios = v.get<int>(); }}},
      {"seed", {"--seed", [&](const nlohmann::json& v) { o.seed = v.get<std::uint64_t>(); }}},
      {"traces", {"--traces", [&](const nlohmann::json& v) { o.traces = v.get<int>(); }}},
      {"docking", {"--docking", [&](const nlohmann::json& v) { o.docking = v.get<bool>(); }}},
      {"rate", {"--rate", [&](const nlohmann::json& v) { o.rate = v.get<double>(); }}},
      {"kinds", {"--kinds", [&](const nlohmann::json& v) { a.kinds = joined(v); }}},
      {"push_scale", {"--push-scale", [&](const nlohmann::json& v) { o.push_scale = v.get<double>(); }}},
      {"external_budget", {"--external-budget", [&](const nlohmann::json& v) { o.external_budget = v.get<double>(); }}},
      {"assist", {"--no-assist", [&](const nlohmann::json& v) { a.no_assist = !v.get<bool>(); }}},
      {"window", {"--window", [&](const nlohmann::json& v) { o.window = v.get<int>(); }}},
      {"rerank_velocity", {"--rerank-velocity", [&](const nlohmann::json& v) { o.rerank_velocity = v.get<double>(); }}},
      {"velocity_weight", {"--velocity-weight", [&](const nlohmann::json& v) { o.velocity_weight = v.get<double>(); }}},
      {"keyframe_tau", {"--keyframe-tau", [&](const nlohmann::json& v) { o.keyframe_tau = v.get<double>(); }}},
      {"offset_blend", {"--frozen-blend", [&](const nlohmann::json& v) { a.frozen_blend = !v.get<bool>(); }}},
      {"blend_velocity", {"--no-blend-velocity", [&](const nlohmann::json& v) { a.no_blend_velocity = !v.get<bool>(); }}},
      {"stepping", {"--no-stepping", [&](const nlohmann::json& v) { a.no_stepping = !v.get<bool>(); }}},
      {"dock_playing", {"--dock-playing", [&](const nlohmann::json& v) { o.dock_playing = v.get<bool>(); }}},
      {"handoff_dist", {"--handoff-dist", [&](const nlohmann::json& v) { o.handoff_dist = v.get<double>(); }}},
      {"set", {"--set", [&](const nlohmann::json& v) {
                 for (const auto& [name, value] : v.items())
                   o.set.emplace_back(name + "=" + value.dump(), a.config + ": \"set\"");
               }}},
      {"handoff", {"--handoff", [&](const nlohmann::json& v) { o.handoff = v.get<std::string>(); }}},
      {"characters", {"--characters", [&](const nlohmann::json& v) { o.characters = v.get<int>(); }}},
      {"latency_us", {"--latency-us", [&](const nlohmann::json& v) {
                        for (const auto& [spec, l] : v.items())
                          pipeline::parse_latency_assignment(spec + "=" + l.dump(), a.config + ": \"latency_us\"", o.latency_us);
                      }}},
      {"frame_budget_us", {"--frame-budget-us", [&](const nlohmann::json& v) { o.frame_budget_us = v.get<double>(); }}},
      {"handoff_search_hz", {"--handoff-hz", [&](const nlohmann::json& v) { o.handoff_hz = v.get<double>(); }}}};
  for (const auto& [k, v] : j.items()) {
    const auto it = keys.find(k);
    if (it == keys.end()) throw std::runtime_error("transitions: " + a.config + ": unknown key \"" + k + "\"");
    try {
      if (!it->second.first || app.count(it->second.first) == 0) it->second.second(v);
    } catch (const nlohmann::json::exception& e) {
      throw std::runtime_error("transitions: " + a.config + ": " + e.what());
    }
  }
}

// The numbers given on the command line, checked before the config is read: a bad one is a usage error
// (exit 2). The pipeline checks the merged values again, so a bad number from the config file is still
// refused, as an error in that input (exit 1).
void check_command_line_numbers(const TransitionArgs& a, const CLI::App& app) {
  const pipeline::TransitionRunOptions& o = a.run;
  const std::pair<const char*, double> given[] = {
      {"--push-scale", o.push_scale},     {"--external-budget", o.external_budget},
      {"--handoff-dist", o.handoff_dist.value_or(0)}, {"--handoff-hz", o.handoff_hz},
      {"--velocity-weight", o.velocity_weight},       {"--keyframe-tau", o.keyframe_tau},
      {"--rerank-velocity", o.rerank_velocity}};
  for (const auto& [option, v] : given)
    if (app.count(option) > 0 && (!std::isfinite(v) || v < 0))
      throw UsageError(std::string("transitions: ") + option + " must be a finite number >= 0 (got " +
                       std::to_string(v) + ")");
  // --set and --latency-us assignments and the shard: checked on scratch copies, so a typo is a usage error too.
  try {
    bench::resolve_shard(a.shard, a.shard_count);
    pipeline::TransitionConfig scratch;
    for (const auto& s : a.set) pipeline::set_tunable(scratch, s, "--set");
    std::map<std::string, double> latencies;
    for (const auto& l : a.latencies) pipeline::parse_latency_assignment(l, "--latency-us", latencies);
  } catch (const std::exception& e) {
    throw UsageError(e.what());
  }
}

void run(TransitionArgs& a) {
  pipeline::TransitionRunOptions& o = a.run;
  o.methods = split_specs(a.methods);
  for (const auto& s : a.set) o.set.emplace_back(s, "--set");
  if (!a.latency_file.empty()) {  // first, so that --latency-us wins
    std::ifstream f(a.latency_file);
    if (!f) throw std::runtime_error("transitions: --latency-file: cannot open " + a.latency_file);
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(f);
    } catch (const std::exception& e) {
      throw std::runtime_error("transitions: --latency-file " + a.latency_file + ": malformed JSON: " + e.what());
    }
    if (!j.is_object()) throw std::runtime_error("transitions: --latency-file " + a.latency_file + ": expected {\"SPEC\": microseconds, ...}");
    for (const auto& [spec, l] : j.items())
      pipeline::parse_latency_assignment(spec + "=" + l.dump(), "--latency-file " + a.latency_file, o.latency_file_us);
  }
  for (const auto& l : a.latencies) pipeline::parse_latency_assignment(l, "--latency-us", o.latency_us);
  o.kinds = split_specs(a.kinds);
  o.assist = !a.no_assist;
  o.offset_blend = !a.frozen_blend;
  o.blend_velocity = !a.no_blend_velocity;
  o.stepping = !a.no_stepping;
  o.quiet = global_options().quiet;
  const bench::ShardChoice shard = bench::resolve_shard(a.shard, a.shard_count);  // checked as usage before
  o.shard_index = shard.index;
  o.shard_count = shard.count;
  if (shard.source != "explicit" && !o.quiet) std::fprintf(stderr, "[transitions] %s\n", shard.describe().c_str());
  o.data_dir = data::resolve_data_dir(global_options().data_dir);
  o.environment = posebench::bench::environment_json();
  pipeline::run_transitions(o);
}

void add_options(CLI::App* c, TransitionArgs& a) {
  pipeline::TransitionRunOptions& o = a.run;
  c->add_option("--dataset", o.dataset, "pose database to search: its rows the ragdoll can play (DeepMimic clips; in ragdoll-cmu, ragdoll-bandai, "
                "ragdoll-all also the BVH clips retargeted onto the character)")->capture_default_str();
  c->add_option("--methods", a.methods,
                "comma-separated search specs, e.g. brute,kdtree,bbd(eps=0.2) (default: brute,kdtree,bbd(eps=0.2),decoupled,lsh "
                "as far as registered)");
  c->add_option("--scenarios", o.scenarios, "number of scenarios drawn from the kinds (>= 1; every parameter drawn from --seed)")->capture_default_str();
  c->add_option("--seed", o.seed, "scenario seed")->capture_default_str();
  c->add_option("--out", o.out, "output folder")->capture_default_str();
  c->add_option("--traces", o.traces, "write per-frame traces of N scenarios spread over the kinds, plus one scenario per failure reason no trace shows yet")->capture_default_str();
  c->add_option("--rate", o.rate, "database frame rate (Hz)")->capture_default_str();
  c->add_flag("--docking", o.docking, "add Zordan et al. 2004 docking forces while settling");
  c->add_option("--kinds", a.kinds,
                "comma-separated scenario kinds: stand-push, walk-hit, action-hit, fall (default: all, equal shares)");
  c->add_option("--push-scale", o.push_scale, "multiplies every impulse; 0 = no push at all")->capture_default_str();
  c->add_flag("--no-assist", a.no_assist, "no capped root assistance while tracking (pure PD tracking + balance)");
  c->add_option("--external-budget", o.external_budget,
                "cap on every external force (root assistance, docking): sum of |F| over links per step, as a "
                "multiple of body weight (0: none)")
      ->capture_default_str();
  c->add_option("--shard", a.shard,
                "run only the scenarios whose index % N == I (0-based) of the seed's draw; 'auto': I and N from a Slurm\n"
                "array or a Kubernetes Indexed Job (docs/cluster.md); merge the folders with posebench results merge")
      ->capture_default_str();
  c->add_option("--shard-count", a.shard_count,
                "with --shard auto in a Kubernetes Indexed Job: the number of shards (else POSEBENCH_SHARD_COUNT)");
  c->add_flag("--latency-only", o.latency_only,
              "build the methods, measure their search latencies into OUT/latency.json and stop: shards of one\n"
              "in-loop run charge that file (--latency-file) so their records agree");
  c->add_flag("--resume", o.resume,
              "reuse OUT/records/ of an interrupted run with the same settings; only unrecorded scenarios run");
  c->add_flag("--frozen-blend", a.frozen_blend,
              "blend from the frozen last simulated pose (the original blend) instead of decaying its offset");
  c->add_flag("--no-blend-velocity", a.no_blend_velocity,
              "decay the blend's offset from the clip's velocity, not the ragdoll's (no inertialization)");
  c->add_flag("--no-stepping", a.no_stepping,
              "no capture-point stepping: balance by the ankles and hips alone (docs/transitions.md, \"Stepping\")");
  c->add_option("--velocity-weight", o.velocity_weight,
                "velocity features in the database and the query (weight; 0: positions only)")->capture_default_str();
  c->add_option("--keyframe-tau", o.keyframe_tau,
                "search a keyframe-reduced database (feature-space m; 0: every frame)")->capture_default_str();
  c->add_option("--window", o.window,
                "windowed search: match the last W simulated poses (at the database rate) against W consecutive frames")
      ->capture_default_str();
  c->add_option("--rerank-velocity", o.rerank_velocity,
                "re-rank the method's 16 nearest frames by pose distance + W x root-velocity mismatch (W in s; "
                "0: the nearest frame)")
      ->type_name("W")
      ->capture_default_str();
  c->add_flag("--dock-playing", o.dock_playing, "settle (and dock) toward the matched clip playing on, not a frozen frame");
  char handoff_help[160];
  std::snprintf(handoff_help, sizeof handoff_help,
                "hand off as soon as brute's match distance (feature units) is at most this (default: %g, with "
                "--docking %g)",
                pipeline::TransitionConfig{}.handoff_dist, pipeline::TransitionConfig{}.docking_handoff_dist);
  c->add_option("--handoff-dist", o.handoff_dist, handoff_help);
  c->add_option("--handoff-hz", o.handoff_hz, "rate of the exact searches while simulating (0: no early hand-off)")
      ->capture_default_str();
  c->add_option("--handoff", o.handoff,
                "who answers the hand-off searches: in-loop (the method under test, its latency charged in frames) "
                "or shared (brute decides one hand-off for every method, on time)")
      ->capture_default_str()
      ->check(CLI::IsMember({"in-loop", "shared"}));
  c->add_option("--characters", o.characters, "characters sharing the per-frame search budget (in-loop)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000000));
  c->add_option("--frame-budget-us", o.frame_budget_us,
                "search budget per 60 Hz frame, shared by the characters (µs); a search of latency L answers "
                "ceil(L / (budget / characters)) frames after it is asked")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  c->add_option("--latency-us", a.latencies,
                "fix a method's charged latency instead of measuring it (repeatable; µs), e.g. kdtree=12 or "
                "\"bbd(eps=0.2)=40\": reproduces a run of another machine")
      ->type_name("SPEC=L");
  c->add_option("--latency-file", a.latency_file,
                "charge the latencies an earlier run measured (its OUT/latency.json) for the methods it names; "
                "--latency-us wins");
  std::string tunable_help = "change a tunable default (repeatable); NAME is one of:";
  for (const auto& t : pipeline::tunables())
    tunable_help += std::string("\n  ") + t.name + " (" + (*t.unit ? t.unit : "factor") + "): " + t.help;
  c->add_option("--set", a.set, tunable_help)->type_name("NAME=VALUE");
  c->add_option("--config", a.config, "JSON config (e.g. bench/configs/transitions.json); command-line options win");
}

}  // namespace

POSEBENCH_REGISTER_COMMAND(50, [](CLI::App& app) {
  auto args = std::make_shared<TransitionArgs>();
  auto* c = app.add_subcommand(
      "transitions",
      "Score search methods by the ragdoll -> mocap transitions they produce: impacts knock the DeepMimic\n"
      "ragdoll out of mocap, the simulated pose is searched in the pose database, the settle controller\n"
      "drives toward the match and the motion blends back into mocap. Writes OUT/summary.json and traces.");
  add_options(c, *args);
  c->callback([args, c] {
    check_command_line_numbers(*args, *c);
    apply_config(*args, *c);
    run(*args);
  });
});

}  // namespace posebench::cli
