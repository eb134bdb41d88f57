// The benchmark configuration read by `posebench run` (JSON; see bench/configs/*.json and the README's
// "Running benchmarks" section for every field). Parsing validates everything before any work starts:
// unknown keys, unknown datasets, unknown methods or parameters (through search::parse_spec, whose
// errors list the valid names), query parameters that are really build parameters, bad numbers.
// Every error names the config file and the JSON path of the offending entry.
// Threads: plain values; parse once, read from anywhere.
#pragma once

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "bench/harness/config_error.h"
#include "datasets_tools/motion_matching.h"
#include "search/registry.h"

namespace posebench::bench {

/// The largest id + distance buffers (m × k × 12 bytes) a search may ask for: k > n is legal and pads,
/// but k = 10^9 must be a clear error, not std::bad_alloc.
inline constexpr std::uint64_t kMaxResultBytes = std::uint64_t{4} << 30;  // 4 GiB

/// Bytes of the ids and distances of m queries × k neighbours; throws ConfigError naming k, m, the
/// bytes needed and the largest k that fits when that exceeds kMaxResultBytes (or overflows).
std::size_t result_buffer_bytes(std::int64_t m, std::int64_t k);

/// A cross query set (docs/benchmarks.md, "Hard query sets"): queries from motions the base does not hold.
///   hold out: {"set": "xstyle", "hold_out": {"style": "elderly"}} removes every clip of that style (or
///             "content") from the base; the queries are evenly spaced rows of those clips.
///   from:     {"set": "cmu2bandai", "from": "cmu", "from_build": {...}} takes evenly spaced base rows of
///             another database, every bone rescaled to this database's median bone length; the base
///             is the whole database.
/// Ground truth over the base is computed with brute and cached under RESULTS/gt/.
struct CrossConfig {
  bool enabled = false;
  std::string set;                 ///< the query set's name in records
  std::string hold_out_field;      ///< "style" | "content" (hold-out kind)
  std::string hold_out_value;
  std::string from;                ///< catalogue name of the query database (from kind)
  nlohmann::json from_build = nlohmann::json::object();
  std::int64_t queries = 1000;     ///< rows in the set (before the dataset's max_queries cap)
  nlohmann::json to_json() const;
};

struct DatasetConfig {
  std::string name;                     ///< catalogue name (cmu, bandai, deepmimic, all, tiny) or a label
  std::string source;                   ///< catalogue database behind a label (default: name)
  CrossConfig cross;                    ///< optional cross query set; its base replaces the database's
  nlohmann::json build = nlohmann::json::object();  ///< database build options (rate_hz, velocities, ...)
  std::string path;                     ///< optional: use this prebuilt database folder instead of the cache
  std::vector<std::string> query_sets;  ///< e.g. {"heldout", "perturbed"}
  /// Extra query sets from .npy files (m × d float32), e.g. poses recorded from ragdoll simulations:
  /// {"simulated": "/path/queries.npy"}. Their exact ground truth is computed with `brute` over the
  /// base and cached under RESULTS/gt/. Their names are added to query_sets.
  std::map<std::string, std::string> query_files;
  std::int64_t max_queries = 0;         ///< first N queries of each set (0 = all)
};

struct MethodConfig {
  std::string spec;                            ///< as written in the config, e.g. "kdtree(leaf=8)"
  std::string method;                          ///< registry name
  std::string library;                         ///< "posebench" or the peer library
  search::ParamMap build;                      ///< every build parameter, defaults filled in
  std::vector<search::ParamMap> query_sweep;   ///< explicit query parameters per sweep point (>= 1 point)
  std::vector<std::string> only_datasets;      ///< empty: every dataset of its section
  std::int64_t max_queries = 0;                ///< > 0: caps every query set for this method (slow peers)
  std::map<std::string, std::int64_t> max_queries_by_dataset;  ///< {"bandai": 200}: caps on one dataset

  /// The cap for `dataset` (0 = none).
  std::int64_t query_cap(const std::string& dataset) const {
    auto it = max_queries_by_dataset.find(dataset);
    return it != max_queries_by_dataset.end() ? it->second : max_queries;
  }

  /// "name(k=v,...)" with every build parameter, sorted: identifies the built index.
  std::string canonical_build_spec() const;
};

struct ScalingConfig {
  bool enabled = false;
  std::string dataset;                 ///< the base dataset the subsets are drawn from (e.g. "all")
  nlohmann::json build = nlohmann::json::object();
  std::string path;
  std::vector<std::int64_t> sizes;     ///< database sizes; above the dataset's size, mirrored copies are added
  std::string query_set = "heldout";
  std::int64_t max_queries = 200;
  std::uint64_t seed = 1;              ///< the subset of each size is a seeded random sample (sorted)
  std::vector<MethodConfig> methods;   ///< default: the top-level methods
  /// Optional cross query set (hold_out kind only): its clips leave the database before every size is
  /// drawn, and the set is queried beside query_set over the same bases (docs/benchmarks.md, "Scaling").
  CrossConfig cross;
};

/// Stream runs (docs/streams.md): each method answers time-ordered query streams through
/// Index::open_stream, timed beside cold `baseline` search() on the same queries in the same run.
/// A config holds one section ("streams": {...}) or several ("streams": [{...}, ...]), each over its
/// own database.
struct StreamsConfig {
  bool enabled = false;
  std::string name;                    ///< the runs' dataset label ("bandai-mm"); default: `dataset`
  std::string dataset;                 ///< the base database (e.g. "bandai")
  nlohmann::json build = nlohmann::json::object();
  std::string path;
  std::vector<double> rates_hz;        ///< held-out clips streamed at these rates ("heldout@30hz", ...)
  /// A search every n-th frame at each rate ("heldout@60hz-every5"; 1 = every frame, named as before).
  std::vector<int> intervals = {1};
  /// The player's noise on the desired trajectory (streams.h StreamShape); motion-matching databases
  /// only, where it is on by default (0.1 m, 10 degrees, smooth over 0.5 s); "trajectory_noise": false turns it off.
  std::optional<data::TrajectoryNoise> trajectory_noise;
  std::map<std::string, std::string> folders;  ///< name -> DIR with streams/{queries,starts}.npy
  /// Cross splits streamed at every rate: (by, value) = ("style", "exhausted") or ("content", "walk"):
  /// Bandai clips with that style/content streamed over a base without them (streams.h cross_split).
  std::vector<std::pair<std::string, std::string>> cross;
  int max_clips = 60;                  ///< held-out clips per rate (spread evenly; 0 = all)
  std::string baseline = "kdtree";     ///< cold method timed beside each stream
  bool kinetic = true;                 ///< StreamOptions::kinetic
  int repeats = 3;                     ///< cold and stream passes alternate this many times; best mean kept
  std::vector<MethodConfig> methods;   ///< default: kdtree and bbd(eps=0)
  /// Query-set names of the sources, in order: "heldout@<rate>hz[-every<n>]",
  /// "cross-<by>-<value>@<rate>hz[-every<n>]", then "folder:<name>".
  std::vector<std::string> source_names() const;
  const std::string& label() const { return name.empty() ? dataset : name; }
};

struct Config {
  std::string file;                    ///< where it was read from (for messages)
  std::string name = "unnamed";
  int k = 10;
  double time_budget_s = 600;          ///< per run (one build + its whole query sweep)
  std::vector<int> threads;            ///< batch-throughput thread counts; default {1, hardware cores}
  /// Also time every sweep point against `brute` over the same base, in alternating slices of the
  /// query set on one thread (record field speedup_vs_brute_interleaved; the gate's speed figure).
  /// Runs at different moments see a shared machine's load differently; slices a few milliseconds
  /// apart see nearly the same load, so their ratio is what stays put from run to run.
  bool interleave_brute = false;
  std::int64_t max_queries = 1000;
  std::vector<DatasetConfig> datasets;
  std::vector<MethodConfig> methods;
  ScalingConfig scaling;
  std::vector<StreamsConfig> streams;  ///< stream sections, in config order (empty: none)
  /// Saved-index cache folder (docs/harness.md, "Index cache"); "" = off (the default). A leading
  /// "{cache}" stands for the posebench cache ($POSEBENCH_CACHE or ~/.cache/posebench). Not part of
  /// any run's signature: a loaded index answers exactly like the built one it was saved from.
  std::string index_cache;
  nlohmann::json raw;                  ///< the file as read, stored in every result file
};

/// Reads and validates a config file. Throws ConfigError.
Config load_config(const std::string& path);

/// Validates a config given as JSON; `file` is used in messages only. Throws ConfigError.
/// `known_datasets` lists the catalogue; a dataset with a "path" need not be in it.
Config parse_config(const nlohmann::json& j, const std::string& file,
                    const std::vector<std::string>& known_datasets);

/// Parses one method entry ({"spec": ..., "query": [...], "datasets": [...]}); exposed for tests.
MethodConfig parse_method(const nlohmann::json& j, const std::string& where);

}  // namespace posebench::bench
