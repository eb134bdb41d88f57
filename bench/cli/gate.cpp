// `posebench gate`: the CI performance gate (bench/harness/gate.h).
#include <filesystem>
#include <iostream>

#include "bench/cli/command.h"
#include "bench/harness/gate.h"
#include "bench/harness/results.h"

namespace {

struct GateArgs {
  std::string baseline = "bench/baselines/gate.json";
  std::string results = "results/gate";
  std::string write_baseline;
  bool merge = false;
};

// The machine the results were measured on: the first run file's environment (a results folder
// comes from one `posebench run`). null when no file records one.
nlohmann::json results_machine(const std::string& dir) {
  for (const auto& run : posebench::bench::load_run_files(dir))
    if (run.contains("environment") && run["environment"].is_object()) return run["environment"];
  return nullptr;
}

}  // namespace

POSEBENCH_REGISTER_COMMAND(40, [](CLI::App& app) {
  auto args = std::make_shared<GateArgs>();
  auto* c = app.add_subcommand(
      "gate",
      "Compare a results folder with a committed baseline on figures that are stable on a noisy machine:\n"
      "speed-up over brute in the same run (may drop by at most 35%; 50% on a CPU the baseline was not\n"
      "recorded on, where peers' speed-ups are shown, not gated), recall@k (at most 0.01 lower), mean\n"
      "distance ratio (at most 0.01 higher), the bbd (1+eps) guarantee (must hold), run status (must be ok).\n"
      "Prints a table; exits 3 on any regression (1 when it cannot compare, 2 on a usage error; docs/cli.md).\n"
      "Tolerances are stored in the baseline file.");
  c->add_option("--baseline", args->baseline, "baseline JSON")->capture_default_str();
  c->add_option("--results", args->results, "results folder of `posebench run` (or its runs/ folder)")
      ->capture_default_str();
  c->add_option("--write-baseline", args->write_baseline,
                "write a new baseline from --results to this file instead of comparing");
  c->add_flag("--merge", args->merge,
              "with --write-baseline: keep, per figure, the weaker of the new value and the file's current one, "
              "and add this machine to its environments (record a baseline on each CPU model CI uses)");
  c->callback([args] {
    using namespace posebench::bench;
    const auto records = load_records(args->results);
    if (records.empty()) throw std::runtime_error("no result records in '" + args->results + "'");
    const nlohmann::json machine = results_machine(args->results);
    if (!args->write_baseline.empty()) {
      nlohmann::json fresh = make_baseline(records, GateTolerances{}, machine);
      const bool merged = args->merge && std::filesystem::exists(args->write_baseline);
      if (merged) fresh = merge_baselines(read_json(args->write_baseline), fresh);
      write_json_atomic(args->write_baseline, fresh);
      std::cout << "baseline with " << records.size() << " entries " << (merged ? "merged into " : "written to ")
                << args->write_baseline << " (" << fresh["environments"].size() << " environment(s))\n";
      return;
    }
    if (args->merge) throw posebench::cli::UsageError("gate: --merge works only with --write-baseline");
    const GateResult r = compare_with_baseline(read_json(args->baseline), records, machine);
    std::cout << format_gate_table(r);
    if (!r.passed()) throw CLI::RuntimeError(posebench::cli::kExitRegression);
  });
});
