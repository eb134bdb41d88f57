// Result files of `posebench run` (schema_version 1; the README's "Result files" section documents
// every field). Layout of a results folder RESULTS:
//   RESULTS/posebench-results.json          {"schema_version": 1, "kind": "results-folder"}
//   RESULTS/runs/<stem>.json                one per (dataset, method, build params): environment,
//                                           dataset fingerprint, one record per (query set, query params)
//   RESULTS/raw/<stem>/<query set>/<query params>/{ids.npy, dists.npy, latency_us.npy}
//   RESULTS/gt/<dataset@n>/<query set>/...  ground truth of scaling databases (computed once)
// <stem> = "<dataset>__<sanitised build spec>", e.g. "cmu__kdtree_leaf-8".
// Writes are atomic (temporary file + rename), so a reader never sees half a file and a killed run
// leaves no complete-looking file behind.
// Threads: free functions; distinct paths may be written concurrently.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "search/index.h"

namespace posebench::bench {

constexpr int kResultSchemaVersion = 1;

/// File-name-safe form: letters, digits, '.', '-', '@' kept; '=' -> '-'; everything else -> '_';
/// runs of '_' collapsed, trailing '_' dropped. "kdtree(leaf=8)" -> "kdtree_leaf-8".
std::string sanitize(const std::string& text);

/// "<dataset>__<sanitize(build spec)>".
std::string run_stem(const std::string& dataset, const std::string& build_spec);

/// "eps=0.2,probes=4" (sorted), or "default" for an empty map.
std::string query_label(const search::ParamMap& params);

/// JSON object of a parameter map, values kept as text.
nlohmann::json params_json(const search::ParamMap& params);

/// Writes `j` (indented) to `path` through datasets_tools/durable.h (temporary, fsync, rename).
/// Creates parent folders. Throws naming the path and the errno text.
void write_json_atomic(const std::string& path, const nlohmann::json& j);

/// Reads a JSON file; throws std::runtime_error naming the file when missing or malformed.
nlohmann::json read_json(const std::string& path);

/// Before any work: creates RESULTS and its marker, or checks that an existing folder (its marker and
/// every readable runs/*.json) has schema_version 1. Throws std::runtime_error naming the offending
/// file. A run file that does not parse is named on stderr and left for its run to redo; temporaries
/// of dead writers ("*.tmp-<pid>") are removed.
void prepare_results_folder(const std::string& out_dir);

/// Every run file under `dir` (dir/runs/*.json if that exists, else dir/*.json), sorted by name, each
/// checked for schema_version 1 and kind "search-run". Throws naming the first bad file.
std::vector<nlohmann::json> load_run_files(const std::string& dir);

/// The records of every run file under `dir`, each with "_file" (source file name) added.
std::vector<nlohmann::json> load_records(const std::string& dir);

}  // namespace posebench::bench
