// Search latency charged in simulation time (issue "the method under test in the loop"): each method's
// single-query latency L, measured once per run, and the frames its hand-off searches take to answer
// when N characters share a per-frame search budget U: ceil(L ÷ (U/N)) frames at the trace rate.
// L is measured on queries about as far from the database as hand-off poses are (database rows moved
// by a seeded Gaussian of `kLatencyQueryNoise` feature units per coordinate), one query at a time,
// each timed as the best of a few repeats, and the median taken: the figure a frame budget meets.
// Threads: measure_latency_us runs the index's search from the calling thread only.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "bench/pipeline/transition_types.h"
#include "search/index.h"

namespace posebench::pipeline {

inline constexpr double kLatencyQueryNoise = 0.05;  ///< feature units per coordinate (σ)
inline constexpr int kLatencyQueries = 200;

/// Median single-query latency (µs) of `m` over kLatencyQueries queries drawn (fixed seed) from `rows`.
double measure_latency_us(const MethodUnderTest& m, search::MatrixView rows);
/// Frames a search of latency `latency_us` takes to answer when `characters` share `frame_budget_us`
/// per frame: ceil(L ÷ (U/N)); 0 for L = 0.
int delay_frames(double latency_us, double frame_budget_us, int characters);
/// Parses "SPEC=L" (L in µs, finite, >= 0) into `out`; std::runtime_error naming `what` otherwise. The
/// spec is everything before the last '=' (specs hold '=' themselves: "bbd(eps=0.2)=40").
void parse_latency_assignment(const std::string& assignment, const std::string& what, std::map<std::string, double>& out);

}  // namespace posebench::pipeline
