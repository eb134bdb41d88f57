// The scenarios a transitions run is made of: the built-in kinds (families of clips × impact times ×
// directions × magnitudes × bodies, docs/transitions.md) and the seeded draw of n scenarios from them.
// Threads: pure functions (the built-in table is built once, thread-safely).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "bench/pipeline/transition_types.h"

namespace posebench::pipeline {

/// The built-in kinds: stand-push, walk-hit, action-hit, fall (docs/transitions.md).
const std::vector<ScenarioKind>& scenario_kinds();
/// Built-in kinds by name; an unknown name is an error listing the valid ones.
std::vector<ScenarioKind> scenario_kinds(const std::vector<std::string>& names);
/// Every kind's grid shuffled by `seed` (std::mt19937_64, own Fisher-Yates: portable), then taken
/// round-robin across kinds until `n` scenarios (n <= 0: all), so each kind gets an equal share.
std::vector<Scenario> make_scenarios(const std::vector<ScenarioKind>& kinds, int n, std::uint64_t seed);

}  // namespace posebench::pipeline
