// The transition pipeline's tunable defaults, by name: what `posebench transitions --set NAME=VALUE`
// changes, what summary.json's config records under "tunables", and what a tuning sweep varies. The
// success thresholds are not here: they are the benchmark's targets, fixed by the issues that set them,
// and a run that moved them would no longer be judged by the same rules.
// Threads: the table is immutable; set_tunable writes only the config it is given.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "bench/pipeline/transition_types.h"

namespace posebench::pipeline {

struct Tunable {
  const char* name;
  const char* unit;
  const char* help;
  double min, max;  ///< accepted range, inclusive
  double& (*ref)(TransitionConfig&);
};

/// Every tunable, in the order `--help` and the summary list them.
const std::vector<Tunable>& tunables();
/// Sets `name` in `cfg`; std::runtime_error naming the tunable (and listing the known names when it is
/// unknown) for an unknown name or a value that is not finite or out of range.
void set_tunable(TransitionConfig& cfg, const std::string& name, double value);
/// Parses "NAME=VALUE" and sets it (errors name `what`, the option or file it came from).
void set_tunable(TransitionConfig& cfg, const std::string& assignment, const std::string& what);
/// {name: value} of every tunable in `cfg`.
nlohmann::json tunables_json(const TransitionConfig& cfg);

}  // namespace posebench::pipeline
