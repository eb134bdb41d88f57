// The environment recorded with every result: CPU, cores, compiler and flags, git commit, library
// versions. Read once per process; cheap to copy.
#pragma once

#include <functional>
#include <nlohmann/json.hpp>
#include <string>

namespace posebench::bench {

/// {"cpu_model", "cores", "compiler", "build_type", "native_tuned", "sanitized", "simd" (the distance
///  kernels' active path: avx512, avx2 or scalar, see search/simd.h), "simd_supported" (every path this
///  CPU runs), "git_commit", "git_dirty", "libraries": {name: version}, "hostname", "started_utc"}.
///  Throws search::SearchError if POSEBENCH_SIMD names a path this CPU cannot run.
nlohmann::json environment_json();

/// "" when two recorded environments (environment_json()) could be one build on one kind of machine,
/// else the first field that differs, as "KEY: A vs B". hostname and started_utc never count; cpu_model
/// and cores count unless allow_mixed_hardware (timings of different machines are not comparable).
/// Used by `posebench results merge` for run and transitions shards alike.
std::string environment_conflict(const nlohmann::json& a, const nlohmann::json& b, bool allow_mixed_hardware);

/// The first key (in key order, over both objects) whose values differ, as "KEY: A vs B"; "" when none.
/// Keys for which `ignored` returns true do not count. environment_conflict is this with its ignored keys.
std::string first_difference(const nlohmann::json& a, const nlohmann::json& b,
                             const std::function<bool(const std::string&)>& ignored = {});

}  // namespace posebench::bench
