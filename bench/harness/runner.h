// `posebench run`: expands a Config into runs, one per (dataset, method, build params), and executes
// each in its own forked child process, ann-benchmarks style: build the index once, then sweep its
// query parameters over every query set, storing raw results and the metrics computed from them.
//
// Isolation: the parent never touches OpenMP or an index. Each run is a fork()ed child that loads
//   the database, builds, sweeps, and writes RESULTS/runs/<stem>.json itself; after every sweep point
//   it also writes <stem>.json.partial (records so far + current phase). The parent waits with the
//   run's time budget; if the child crashes, exits non-zero or overruns (then SIGKILL), the parent
//   writes the result file with status "failed", the error text, the child's finished records kept and
//   the remaining sweep points marked failed. The sweep then goes on with the next run.
//   (Databases are built or located in a forked child too, because GNU OpenMP's thread pool does not
//   survive fork(): a parent that had used OpenMP could hang its children.)
// Shards: run index i (0-based, in plan order) belongs to shard i % N, so `--shard I/N` for I = 0..N-1
//   covers every run exactly once and spreads big datasets across shards.
// Resume: a run is skipped when RESULTS/runs/<stem>.json exists, parses, has schema_version 1,
//   "complete": true and the same "signature" (the run's dataset, build spec, query sets, sweep, k,
//   threads), one record per planned sweep point ("n_records" of them) and, for each ok record, raw
//   files matching their stored "raw_sha256"; failed runs are skipped too unless retry_failed.
//   Anything else is redone, and named on stderr.
// Crashes of the command: children die with the parent (PR_SET_PDEATHSIG), every file goes through
//   datasets_tools/durable.h, so a killed `posebench run` leaves only whole files (docs/faults.md).
// Threads: run_benchmarks is single-threaded in the parent; measurement threads live in the child.
#pragma once

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "bench/harness/config.h"
#include "bench/harness/plan.h"

namespace posebench::bench {

struct RunOptions {
  std::string out_dir = "results/default";
  int shard_index = 0;        ///< I of --shard I/N (0-based)
  int shard_count = 1;        ///< N
  bool resume = false;
  bool retry_failed = false;  ///< with resume: run failed runs again
  std::string only;           ///< ECMAScript regex; keep runs whose stem matches (search, not full match)
  std::string data_dir;       ///< --data ("" = default resolution)
  bool quiet = false;
  bool list_only = false;     ///< print the selected runs and stop
};

struct RunSummary {
  int planned = 0, selected = 0, skipped = 0, ok = 0, failed = 0;
  double wall_s = 0;
  std::vector<std::string> failed_stems;
};

/// Plans, filters (only, shard, resume), prepares the databases, then executes every selected run in
/// a child process. Throws before any work on a bad results folder or a missing database/query set.
RunSummary run_benchmarks(const Config& config, const RunOptions& options);

/// What one child does, in the calling process: load, build, sweep, write `out_dir/runs/<stem>.json`.
/// `db_folder` is the located database. Errors inside the sweep become failed records; errors before
/// the build (load, build) make every record failed. Exposed for tests.
void execute_run(const PlannedRun& run, const Config& config, const std::string& db_folder,
                 const std::string& out_dir, const std::string& progress_prefix, bool quiet);

}  // namespace posebench::bench
