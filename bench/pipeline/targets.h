// PD targets from clips: a clip's joint angles at a time (with their rates), a held idle frame made
// standable, and the ragdoll's own current angles (a landed fall holds whatever pose it landed in).
// Threads: pure functions of their arguments (the context's clip cache aside).
#pragma once

#include "bench/pipeline/controllers.h"
#include "bench/pipeline/playback.h"
#include "bench/pipeline/transition_context.h"

namespace posebench::pipeline {

/// The clip's joint angles at time t as PD targets, with their rates (central differences over one
/// clip frame) when TransitionConfig::target_velocity.
PoseTarget clip_target(const TransitionContext& ctx, const ClipPlayer& player, double t);
/// A local pose (clip layout) as PD targets.
PoseTarget pose_target(const TransitionContext& ctx, const ClipPlayer& player, const LocalPose& pose);
/// The ragdoll's own current angles as targets.
PoseTarget current_target(const TransitionContext& ctx, const Ragdoll& r, const ClipPlayer& player);

/// An idle scenario's held frame made standable: the feet levelled (each foot keeps its heading, loses
/// its pitch and roll) and the pose lifted so its lowest box corner rests 1 mm above the ground.
/// DeepMimic's mocap feet are tilted and sink into the ground; held as is, the feet flattening on the
/// ground tip the whole body, and it falls with no push at all.
struct HeldPose {
  data::WorldPose world;
  PoseTarget target;
};
HeldPose held_pose(const TransitionContext& ctx, const ClipPlayer& player, double t);

}  // namespace posebench::pipeline
