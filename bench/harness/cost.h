// The cost pass of one sweep point (cost.cpp), run by `posebench run` after a point's timed passes and
// by `posebench search`: for evenly spaced queries, one at a time on one thread, an untimed call read
// through the CPU's counters (perf events: cycles, instructions, cache misses; else the time-stamp
// counter), then a traced call (search/cost.h) that counts nodes, bounds, distances and the distinct
// cache lines of index and base read, then the oracle's minimum for the same query. Nothing here runs
// inside a timed pass, and the timed calls carry no trace (docs/benchmarks.md, "Cost counters").
// Units: cycles, instructions and misses per query; bytes = distinct 64-byte lines × 64; distances true.
// Threads: runs on the calling thread (OpenMP limited to one thread).
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "search/cost.h"
#include "search/index.h"

namespace posebench::bench {

/// Queries a cost pass counts at most (evenly spaced over the set): enough for a stable mean, few
/// enough that a brute pass over a million rows stays within seconds.
inline constexpr std::int64_t kCostQueries = 200;

/// Sums over the counted queries (cost_json divides by `queries`).
struct CostMeasurement {
  std::int64_t queries = 0;
  search::SearchStats counted;             ///< the traced calls' counters
  std::uint64_t index_lines = 0, base_lines = 0;  ///< distinct lines per query, summed
  bool traced = false;                     ///< the method recorded its reads (our methods; peers do not)
  std::string cycles_source;               ///< "perf" (core cycles), "rdtsc" (reference cycles), "" (none)
  double cycles = 0, instructions = -1, cache_misses = -1;  ///< -1: not available
  bool has_oracle = false;                 ///< true k-th distances and an oracle were given
  search::SearchStats oracle;
  std::uint64_t oracle_index_lines = 0, oracle_base_lines = 0;
};

/// The cost pass over at most kCostQueries of `queries`. `kth_dist` (optional, one per query row):
/// the true k-th nearest distance of each query, with `oracle` (optional) over the same base, gives
/// the minimum beside the measured cost. `base` classifies the lines read (search::CostTrace).
CostMeasurement measure_cost(const search::Index& index, const search::MatrixView& queries, int k,
                             const search::QueryParams* qp, const search::MatrixView& base,
                             const float* kth_dist = nullptr, const search::CostOracle* oracle = nullptr);

/// The record fields of a cost pass (docs/benchmarks.md lists them): means per query, null where the
/// method or the CPU does not report a figure.
nlohmann::json cost_json(const CostMeasurement& c);

/// The cost pass of a stream (docs/streams.md): the stream opened anew and run once more over
/// `queries` (reset at each of `starts`), every query traced, after the timed passes. Record fields:
/// cost_queries, cost_nodes_mean, cost_bounds_mean, cost_dists_mean, cost_index_bytes_mean and
/// cost_base_bytes_mean (null when nothing was recorded), as cost_json names them. The stream's own
/// state (keys, marks) counts among the index's lines.
nlohmann::json stream_cost_json(const search::Index& index, const search::MatrixView& queries,
                                const std::vector<std::int64_t>& starts, int k, const search::QueryParams* qp,
                                const search::StreamOptions& options, const search::MatrixView& base);

}  // namespace posebench::bench
