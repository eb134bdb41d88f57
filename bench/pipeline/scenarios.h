// The scenarios a transitions run is made of: the built-in kinds (families of clips, impact times,
// magnitudes and bodies, docs/transitions.md) and the seeded, continuous draw of n scenarios from them.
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
/// `n` scenarios (n >= 1) drawn from `seed`, round-robin across kinds so each gets an equal share. Every
/// parameter is drawn continuously (std::mt19937_64 per kind, portable arithmetic): a clip, an impact
/// time uniform in [min, max] of the kind's finite times (or the clip's end, as often as the kind
/// lists it; a held kind always its first time), a direction uniform in [0, 360), a magnitude uniform
/// in [min, max] of the kind's magnitudes, and a body among the kind's (five links for the built-in
/// kinds). So no two seeds share a scenario; ids carry the seed and the index ("s7-012_walk_...").
/// Throws on n < 1 or a kind with nothing to draw from.
std::vector<Scenario> make_scenarios(const std::vector<ScenarioKind>& kinds, int n, std::uint64_t seed);
/// Every kind's full grid (clips × times × `directions` evenly spaced × magnitudes × bodies), in order:
/// for hand-made sweeps over a controller (tests), not for benchmark figures.
std::vector<Scenario> grid_scenarios(const std::vector<ScenarioKind>& kinds);

}  // namespace posebench::pipeline
