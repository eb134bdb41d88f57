// The plan of `posebench run` (plan.cpp): a Config expanded into runs, one per (dataset, method, build
// params), the runs of one shard, and whether a run's result file is already done (the rules for shards
// and resume are in runner.h's header comment).
// Threads: plain functions over values.
#pragma once

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "bench/harness/config.h"
#include "bench/harness/shard.h"  // parse_shard, resolve_shard

namespace posebench::bench {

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
  int stream_section = -1;     ///< which of Config::streams (stream runs only)
  std::string signature;       ///< what resume compares
};

/// Every run of the config in a fixed order: datasets in config order × methods in config order, then
/// the scaling runs (sizes ascending × methods), then the stream runs (one per stream method, stem
/// "stream-<dataset>__<spec>"). Throws ConfigError if two runs share a stem.
std::vector<PlannedRun> plan_runs(const Config& config);

/// Runs with index % count == shard. Throws std::invalid_argument unless 0 <= shard < count.
std::vector<PlannedRun> select_shard(const std::vector<PlannedRun>& runs, int shard, int count);

/// True when `file` is a finished result (see Resume in runner.h). `allow_failed` false: failed ones count
/// as not done.
bool run_file_complete(const std::string& file, const std::string& signature, bool allow_failed);

/// "" when run_file_complete, else why not: missing, unreadable, other signature, failed, a record
/// count that disagrees with "n_records", a planned (query set, query params) point without its
/// record, or an ok record whose raw files are missing or differ from their stored sha256.
std::string run_file_incomplete(const std::string& file, const std::string& signature, bool allow_failed);

}  // namespace posebench::bench
