// `posebench pushes`: the push benchmark (bench/pipeline/pushes.h): the pushes the balance layer
// survives standing and walking, capture-point stepping on and off in one run. Writes OUT/pushes.json
// and prints the limits per direction and the walking pushes by gait phase.
#include <cstdio>
#include <filesystem>
#include <memory>

#include "bench/cli/command.h"
#include "bench/harness/environment.h"
#include "bench/harness/results.h"
#include "bench/pipeline/pushes.h"
#include "bench/pipeline/transition_run.h"
#include "bench/pipeline/tunables.h"
#include "datasets_tools/data_dir.h"
#include "search/brute.h"

namespace {

struct PushArgs {
  posebench::pipeline::PushOptions push;
  std::string out = "results/pushes";
  std::string dataset = "deepmimic";
  double external_budget = posebench::pipeline::TransitionConfig{}.external_budget;
  std::vector<std::string> set;
  bool no_walking = false;
};

void print_pushes(const nlohmann::json& doc) {
  std::printf("standing chest pushes: the largest magnitude (N·s) up to which every magnitude held in >= %d of %d starts\n",
              doc["settings"]["min_held"].get<int>(), doc["settings"]["starts"].get<int>());
  std::printf("  %-10s %10s %12s\n", "direction", "stepping", "no stepping");
  for (const auto& [dir, l] : doc["standing_limits"].items())
    std::printf("  %-10s %10.0f %12.0f\n", dir.c_str(), l["stepping"].get<double>(), l["no_stepping"].get<double>());
  if (doc["walking"].empty()) return;
  std::printf("walking chest pushes held (stepping / no stepping), by gait phase at the impact\n");
  for (const auto& row : doc["walking"])
    std::printf("  %-8s %4.0f N·s  %-21s %2d/%-2d  %2d/%-2d\n", row["direction"].get<std::string>().c_str(),
                row["magnitude_ns"].get<double>(), row["phase"].get<std::string>().c_str(), row["stepping"]["held"].get<int>(),
                row["stepping"]["runs"].get<int>(), row["no_stepping"]["held"].get<int>(), row["no_stepping"]["runs"].get<int>());
  if (!doc.contains("walking_baseline") || doc["walking_baseline"].empty()) return;
  std::printf("unpushed walks held (with the root assistance / without it), stepping on\n");
  for (const auto& row : doc["walking_baseline"])
    std::printf("  %-40s %2d/%-2d  %2d/%-2d\n", row["clip"].get<std::string>().c_str(), row["assisted"]["held"].get<int>(),
                row["assisted"]["runs"].get<int>(), row["unassisted"]["held"].get<int>(), row["unassisted"]["runs"].get<int>());
}

}  // namespace

POSEBENCH_REGISTER_COMMAND(55, [](CLI::App& app) {
  auto a = std::make_shared<PushArgs>();
  auto* c = app.add_subcommand(
      "pushes",
      "The push benchmark: chest pushes on the idle stance (forward, left, right, backward; every magnitude from\n"
      "perturbed starts) and on the walk and stealthy_walk clips (impact times over one gait cycle, by gait phase),\n"
      "with capture-point stepping on and off in the same run; balance alone decides (no hand-off); and the same\n"
      "walks unpushed, with the root assistance and without it (what a pushed walk is measured against). Writes\n"
      "OUT/pushes.json (docs/transitions.md, \"Stepping\").");
  auto& p = a->push;
  c->add_option("--out", a->out, "output folder")->capture_default_str();
  c->add_option("--starts", p.starts, "perturbed starts per standing direction and magnitude")->capture_default_str();
  c->add_option("--min-held", p.min_held, "a magnitude holds when at least this many starts hold")->capture_default_str();
  c->add_option("--directions", p.directions, "standing push directions: forward, left, right, backward or degrees")
      ->delimiter(',');
  c->add_option("--magnitudes", p.magnitudes, "standing push magnitudes, N·s, ascending")->delimiter(',');
  c->add_flag("--no-walking", a->no_walking, "standing pushes only");
  c->add_option("--walk-magnitudes", p.walk_magnitudes, "walking push magnitudes, N·s")->delimiter(',');
  c->add_option("--walk-times", p.walk_times, "impact times over one gait cycle per walking clip")->capture_default_str();
  c->add_option("--seconds", p.seconds, "seconds simulated after each push")->capture_default_str();
  c->add_option("--seed", p.seed, "seed of the starts' perturbations")->capture_default_str();
  c->add_option("--external-budget", a->external_budget, "cap on every external force, × body weight")->capture_default_str();
  c->add_option("--set", a->set, "NAME=VALUE: a transitions tunable (posebench transitions --help lists them)");
  c->add_option("--dataset", a->dataset, "pose database the context is built on (its rows the ragdoll can play)")->capture_default_str();
  c->callback([a] {
    using namespace posebench;
    pipeline::TransitionRunOptions o;
    o.dataset = a->dataset;
    o.external_budget = a->external_budget;
    o.data_dir = data::resolve_data_dir(cli::global_options().data_dir);
    for (const auto& s : a->set) o.set.emplace_back(s, "--set");
    const pipeline::TransitionConfig cfg = pipeline::transition_config(o);  // a bad tunable: error before any work
    pipeline::PushOptions push = a->push;
    push.walking = !a->no_walking;
    push.quiet = cli::global_options().quiet;
    for (const auto& d : push.directions) pipeline::push_direction_deg(d);  // an unknown direction: error now
    data::Progress progress = nullptr;
    if (!push.quiet) progress = [](const std::string& line) { std::fprintf(stderr, "[pushes] %s\n", line.c_str()); };
    const std::string db_path =
        data::ensure_database(pipeline::transition_database_spec(o), o.data_dir, search::exact_knn, progress);
    const data::PoseDatabase db = data::load_database(db_path, false);
    nlohmann::json doc = pipeline::run_pushes(db, o.data_dir, cfg, push);
    doc["tunables"] = pipeline::tunables_json(cfg);
    doc["database"] = db_path;
    // What the runs stood on, as the transitions summary records it: the database and its features' checksum.
    doc["dataset"] = {{"name", o.dataset}, {"path", db_path}, {"n_base", db.size()}, {"dim", db.dim()},
                      {"features_sha256", db.manifest.value("features_sha256", "")}};
    doc["environment"] = bench::environment_json();
    std::filesystem::create_directories(a->out);
    bench::write_json_atomic((std::filesystem::path(a->out) / "pushes.json").string(), doc);
    print_pushes(doc);
    std::printf("wrote %s\n", (std::filesystem::path(a->out) / "pushes.json").c_str());
  });
});
