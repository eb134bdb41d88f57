// `posebench gate`: the CI performance gate (bench/harness/gate.h).
#include <iostream>

#include "bench/cli/command.h"
#include "bench/harness/gate.h"
#include "bench/harness/results.h"

namespace {

struct GateArgs {
  std::string baseline = "bench/baselines/gate.json";
  std::string results = "results/gate";
  std::string write_baseline;
};

}  // namespace

POSEBENCH_REGISTER_COMMAND(40, [](CLI::App& app) {
  auto args = std::make_shared<GateArgs>();
  auto* c = app.add_subcommand(
      "gate",
      "Compare a results folder with a committed baseline on figures that are stable on a noisy machine:\n"
      "speed-up over brute in the same run (may drop by at most 35%), recall@k (at most 0.01 lower), mean\n"
      "distance ratio (at most 0.01 higher), the bbd (1+eps) guarantee (must hold), run status (must be ok).\n"
      "Prints a table; exits 1 on any regression. Tolerances are stored in the baseline file.");
  c->add_option("--baseline", args->baseline, "baseline JSON")->capture_default_str();
  c->add_option("--results", args->results, "results folder of `posebench run` (or its runs/ folder)")
      ->capture_default_str();
  c->add_option("--write-baseline", args->write_baseline,
                "write a new baseline from --results to this file instead of comparing");
  c->callback([args] {
    using namespace posebench::bench;
    const auto records = load_records(args->results);
    if (records.empty()) throw std::runtime_error("no result records in '" + args->results + "'");
    if (!args->write_baseline.empty()) {
      write_json_atomic(args->write_baseline, make_baseline(records, GateTolerances{}));
      std::cout << "baseline with " << records.size() << " entries written to " << args->write_baseline << "\n";
      return;
    }
    const GateResult r = compare_with_baseline(read_json(args->baseline), records);
    std::cout << format_gate_table(r);
    if (!r.passed()) throw CLI::RuntimeError(1);
  });
});
