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

/// One unit of work: one built index and its query sweep.
struct PlannedRun {
  int index = 0;               ///< position in the full plan (0-based)
  std::string stem;            ///< result-file stem, "<dataset>__<sanitised build spec>"
  std::string dataset;         ///< the record's dataset name: "cmu", or "all@100000" for scaling runs
  std::string source_dataset;  ///< database the data comes from (== dataset unless scaling or a "source" label)
  std::string scale_of;        ///< scaling runs: source dataset; else ""
  std::int64_t scale_size = 0; ///< scaling runs: database rows
  std::uint64_t scale_seed = 1;
  nlohmann::json build = nlohmann::json::object();  ///< database build options
  std::string path;            ///< prebuilt database folder, if the config gave one
  std::vector<std::string> query_sets;
  std::map<std::string, std::string> query_files;  ///< sets read from .npy files (DatasetConfig)
  std::int64_t max_queries = 0;
  CrossConfig cross;           ///< cross query set (its set name is in query_sets)
  std::string cross_from_folder;  ///< located by the parent: the "from" database of a cross set
  MethodConfig method;
  bool stream = false;         ///< a stream run (config "streams"): query_sets name its stream sources
  std::string signature;       ///< what resume compares
};

/// Every run of the config in a fixed order: datasets in config order × methods in config order, then
/// the scaling runs (sizes ascending × methods), then the stream runs (one per stream method, stem
/// "stream-<dataset>__<spec>"). Throws ConfigError if two runs share a stem.
std::vector<PlannedRun> plan_runs(const Config& config);

/// Runs with index % count == shard. Throws std::invalid_argument unless 0 <= shard < count.
std::vector<PlannedRun> select_shard(const std::vector<PlannedRun>& runs, int shard, int count);

/// Parses "I/N" (0 <= I < N). Throws std::invalid_argument with the accepted form.
std::pair<int, int> parse_shard(const std::string& text);

/// True when `file` is a finished result (see Resume above). `allow_failed` false: failed ones count
/// as not done.
bool run_file_complete(const std::string& file, const std::string& signature, bool allow_failed);

/// "" when run_file_complete, else why not: missing, unreadable, other signature, failed, a record
/// count that disagrees with "n_records", a planned (query set, query params) point without its
/// record, or an ok record whose raw files are missing or differ from their stored sha256.
std::string run_file_incomplete(const std::string& file, const std::string& signature, bool allow_failed);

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
