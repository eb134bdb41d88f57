// `posebench run`: the benchmark sweep (bench/harness/runner.h).
#include <iostream>

#include "bench/cli/command.h"
#include "bench/harness/config.h"
#include "bench/harness/runner.h"
#include "bench/harness/shard.h"

namespace {

struct RunArgs {
  std::string config = "bench/configs/default.json";
  std::string out = "results/default";
  std::string shard = "0/1";
  int shard_count = 0;
  std::string only;
  std::string index_cache;
  bool resume = false;
  bool retry_failed = false;
  bool list = false;
  bool strict = false;
};

}  // namespace

POSEBENCH_REGISTER_COMMAND(30, [](CLI::App& app) {
  auto args = std::make_shared<RunArgs>();
  auto* c = app.add_subcommand(
      "run",
      "Run a benchmark config: every (dataset, method, build params) builds once in its own process, then\n"
      "sweeps its query parameters over each query set; one result file per run in OUT/runs/, raw results\n"
      "(ids, distances, per-query latencies) in OUT/raw/.\n"
      "Split a sweep across processes or machines with --shard, then merge the folders:\n"
      "  parallel posebench run --config C --out R{} --shard {}/4 ::: 0 1 2 3     (GNU parallel)\n"
      "  posebench run --config C --out R$SLURM_ARRAY_TASK_ID --shard auto     (a Slurm array or Kubernetes Indexed Job)\n"
      "  posebench results merge R0 R1 R2 R3 --out R     (refuses shards that do not belong together)\n"
      "  python -m posebench_cluster ... runs the shards on a Dask cluster, retrying and merging (docs/cluster.md)\n"
      "Runs on one machine share its cores: shard across machines for timing figures you will compare.");
  c->add_option("--config", args->config, "benchmark config (JSON)")->capture_default_str();
  c->add_option("--out", args->out, "results folder")->capture_default_str();
  c->add_option("--shard", args->shard,
                "run only shard I of N (0-based): runs whose index % N == I; 'auto': I and N from a Slurm array\n"
                "(SLURM_ARRAY_TASK_ID/COUNT/MIN) or a Kubernetes Indexed Job (JOB_COMPLETION_INDEX, with --shard-count)")
      ->capture_default_str();
  c->add_option("--shard-count", args->shard_count,
                "with --shard auto in a Kubernetes Indexed Job: the number of shards (else POSEBENCH_SHARD_COUNT)");
  c->add_flag("--resume", args->resume, "skip runs whose result file is complete (ok or failed) for the same work");
  c->add_flag("--retry-failed", args->retry_failed, "with --resume: run failed runs again");
  c->add_option("--only", args->only, "run only runs whose id '<dataset>__<spec>' matches this regex");
  c->add_option("--index-cache", args->index_cache,
                "reuse saved indexes: load each run's index from DIR when it holds one for the same build spec\n"
                "and base, else build it and save it there (methods that can be saved; '{cache}/indexes' is\n"
                "under the posebench cache; 'off' disables a config's \"index_cache\"). Default: the config's, else off")
      ->type_name("DIR");
  c->add_flag("--list", args->list, "print the selected runs (index, id) and exit");
  c->add_flag("--strict", args->strict, "exit with status 1 when any run failed (default: report and exit 0)");
  c->callback([args] {
    using namespace posebench::bench;
    ShardChoice shard;  // a bad --shard is a usage error, found before the config is read
    try {
      shard = resolve_shard(args->shard, args->shard_count);
    } catch (const std::exception& e) {
      throw posebench::cli::UsageError(e.what());
    }
    if (shard.source != "explicit" && !posebench::cli::global_options().quiet)
      std::cerr << "posebench run: " << shard.describe() << "\n";
    Config config = load_config(args->config);
    if (args->index_cache == "off")
      config.index_cache.clear();
    else if (!args->index_cache.empty())
      config.index_cache = args->index_cache;
    RunOptions o;
    o.out_dir = args->out;
    o.shard_index = shard.index;
    o.shard_count = shard.count;
    o.resume = args->resume;
    o.retry_failed = args->retry_failed;
    o.only = args->only;
    o.list_only = args->list;
    o.data_dir = posebench::cli::global_options().data_dir;
    o.quiet = posebench::cli::global_options().quiet;
    const RunSummary s = run_benchmarks(config, o);
    if (!o.list_only && s.failed > 0) {
      std::cerr << "posebench run: " << s.failed << " run(s) failed:";
      for (const auto& f : s.failed_stems) std::cerr << " " << f;
      std::cerr << "\n";
      // Failed runs are results too (recorded with their error, shown by the report and failing the
      // gate), so by default the sweep's caller (make bench) goes on; --strict makes them fatal.
      if (args->strict) throw CLI::RuntimeError(posebench::cli::kExitRuntimeError);
    }
  });
});
