// The push benchmark (`posebench pushes`, docs/transitions.md "Stepping"): how hard a push the balance
// layer survives, with and without capture-point stepping, in one run on the same perturbed starts.
//
// Standing: the stand-push idle pose (jump's last frame, held), pushed at the chest toward each of
// `directions` (relative to the facing) at every magnitude, from `starts` starts each perturbed by up to
// 2 µm per link coordinate (a physics run is chaotic: what is reported is how many of the starts held).
// Walking: the walk and stealthy_walk clips pushed at the chest forward and sideways at `walk_times`
// impact times spread over one gait cycle, each labelled with its gait phase at the impact (double
// support, early or late single support, read off the ragdoll placed on the clip); and the same impact
// times unpushed, with the root assistance and without it (the walking baseline: what the walker holds
// on its own, which bounds what a pushed walk can hold, since a push releases the assistance).
// Every run simulates `seconds` after the impact with no hand-off (the early hand-off off, the reaction
// time past the end), so balance alone decides; "held" = balance never lost (apply_balance's and the
// stepping rule's tests) and nothing blew up. The external-force budget is the transitions' own
// (TransitionConfig::external_budget).
// Threads: the runs go one after another (ODE's solver keeps process-wide state: its dRand, which every
// Ragdoll reseeds each step).
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "bench/pipeline/transition_types.h"
#include "datasets_tools/database.h"

namespace posebench::pipeline {

struct PushOptions {
  std::vector<std::string> directions = {"forward", "left", "right", "backward"};  ///< standing; or degrees
  std::vector<double> magnitudes = {5, 10, 15, 20, 25, 30, 35, 40, 45, 50, 55, 60};  ///< N·s, standing
  int starts = 10;                 ///< perturbed starts per (direction, magnitude)
  int min_held = 9;                ///< a magnitude "holds" when at least this many starts hold
  bool walking = true;
  std::vector<std::string> walk_clips = {"deepmimic/humanoid3d_walk.txt", "deepmimic/humanoid3d_stealthy_walk.txt"};
  std::vector<std::string> walk_directions = {"forward", "left", "right"};
  std::vector<double> walk_magnitudes = {20, 30, 40, 50, 60, 70};
  int walk_times = 12;             ///< impact times over one gait cycle per clip
  double seconds = 2.0;            ///< simulated after the impact
  std::uint64_t seed = 2026;       ///< perturbation seed
  bool quiet = false;
};

/// A direction name (forward 0, left 90, backward 180, right 270) or a number of degrees; throws on
/// anything else, naming it.
double push_direction_deg(const std::string& name);

/// The stand-push idle pose (jump's last frame, held) pushed at the chest toward `direction_deg` (relative
/// to the facing) with `magnitude_ns`: the standing push of the benchmark, before its perturbation.
Scenario idle_push_scenario(double direction_deg, double magnitude_ns);

/// Runs the standing and walking grids, stepping on and off, and the walking baseline (`config` otherwise as
/// given; throws on a bad option, naming it, before any run), and returns
/// the document `posebench pushes` writes (schema in docs/transitions.md, "Stepping").
nlohmann::json run_pushes(const data::PoseDatabase& db, const std::string& data_dir, const TransitionConfig& config,
                          const PushOptions& options);

}  // namespace posebench::pipeline
