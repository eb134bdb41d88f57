// The environment recorded with every result: CPU, cores, compiler and flags, git commit, library
// versions. Read once per process; cheap to copy.
#pragma once

#include <nlohmann/json.hpp>

namespace posebench::bench {

/// {"cpu_model", "cores", "compiler", "build_type", "native_tuned", "sanitized", "git_commit",
///  "git_dirty", "libraries": {name: version}, "hostname", "started_utc"}
nlohmann::json environment_json();

}  // namespace posebench::bench
