// The environment recorded with every result: CPU, cores, compiler and flags, git commit, library
// versions. Read once per process; cheap to copy.
#pragma once

#include <nlohmann/json.hpp>

namespace posebench::bench {

/// {"cpu_model", "cores", "compiler", "build_type", "native_tuned", "sanitized", "simd" (the distance
///  kernels' active path: avx512, avx2 or scalar, see search/simd.h), "simd_supported" (every path this
///  CPU runs), "git_commit", "git_dirty", "libraries": {name: version}, "hostname", "started_utc"}.
///  Throws search::SearchError if POSEBENCH_SIMD names a path this CPU cannot run.
nlohmann::json environment_json();

}  // namespace posebench::bench
