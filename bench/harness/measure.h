// The timed search of one sweep point (measure.cpp), shared by `posebench run` (each sweep point) and
// `posebench search` (its one point), so both time the same way: one batch on one thread for the raw
// results and the work statistics, then one single-query call per query for the latencies, then the
// best of repeated batches at each requested thread count.
// Units: seconds; microseconds for latencies.
// Threads: runs on the calling thread (OpenMP limited to one thread), except the batches at more than
// one thread, which split the queries over that many std::threads.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <vector>

#include "search/index.h"

namespace posebench::bench {

/// One sweep point's measurements (raw results and timings).
struct PointMeasurement {
  std::vector<std::int64_t> ids;  ///< m × k, from one batch on one thread
  std::vector<float> dists;
  search::SearchStats stats;       ///< of that batch
  std::vector<double> latency_us;  ///< per single-query call
  std::int64_t mismatches = 0;     ///< single-query answers that differ from the batch's
  double single_cpu_s = 0, single_wall_s = 0;
  double qps1 = 0, qps_cpu = 0, qps_all = 0;  ///< qps_all: at the last (largest) of `threads`
  nlohmann::json qps_by_threads = nlohmann::json::object();
  /// With `brute` given to measure_point: median over rounds of (brute CPU time / this method's CPU
  /// time), both summed over the same alternating query slices; 0 when not measured.
  double interleaved_speedup = 0, interleaved_min = 0, interleaved_max = 0;
  int interleaved_rounds = 0;
};
/// `threads`: ascending thread counts whose batch throughput is measured (none: no throughput pass).
/// `brute` (optional): an exact brute index over the same base, timed slice by slice beside `index`.
/// Throws ConfigError (config.h) when m × k result buffers would exceed kMaxResultBytes.
PointMeasurement measure_point(const search::Index& index, const search::MatrixView& queries, int k,
                               const search::QueryParams* qp, const std::vector<int>& threads,
                               const search::Index* brute = nullptr);

}  // namespace posebench::bench
