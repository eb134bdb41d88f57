// From the hand-off back to mocap, per method: the settle controller drives the ragdoll toward the
// matched frame (PD pose mode, balance while the target is upright, Zordan et al.'s docking springs when
// TransitionConfig::docking) until the pose is within settle_tolerance_cm, stops improving, or
// settle_time passes; then the pose blends over blend_time into mocap playback from the matched frame,
// placed at the ragdoll's root position and heading (feet planted where the ragdoll's are), with foot
// locks, and playback continues for playback_after. Each phase appends its frames to the result's trace
// and writes its scores into the result (scores.h names them).
// Threads: not thread-safe (the context's clip cache).
#pragma once

#include "bench/pipeline/playback.h"
#include "bench/pipeline/transition_context.h"

namespace posebench::pipeline {

/// The matched frame a method's answer leads to: its clip, time, joint targets and canonical pose.
struct Match {
  const ClipPlayer* player = nullptr;
  int frame = 0;
  double time = 0;
  PoseTarget target;
  CanonPose canon;
};
/// The match of res.matched_clip / res.matched_frame (the frame clamped into the clip).
Match load_match(const TransitionContext& ctx, const ScenarioResult& res);

/// Deepest points (m, <= 0) a transition reached so far.
struct Penetration {
  double lowest = 0;      ///< kinematic phases included
  double lowest_sim = 0;  ///< simulated phases only
};

/// Settles `r` toward `match` (with dock_playing the match advances with the settle time). Writes
/// sim_seconds, settle_path_m, settle_residual_cm, settled, and adds the docking (within the external
/// budget, up to the pose handed back at) to res.external.
/// False: the state blew up (res.failure_reason says where).
bool settle(const TransitionContext& ctx, Ragdoll& r, Match& match, ScenarioResult& res, Penetration& pen);

/// Blends from `r`'s pose into the placed matched clip. Writes blend_jump_cm, foot_skate_cm and
/// jerk_ratio; returns the seconds from the end of settling until the motion shown is the clip as it is.
double blend_into_mocap(const TransitionContext& ctx, const Ragdoll& r, const Match& match, ScenarioResult& res,
                        Penetration& pen);

/// The offset blend with velocity (inertialization, Bollo 2016): the sim-to-clip offset at the
/// hand-back, root position (m) and per-joint local rotation (rotation vectors, rad), and its rate of
/// change (m/s, rad/s) from the ragdoll's last frame of motion against the clip's first, decay to none
/// over `frames` frames of `frame_s` s along a quintic that starts at the offset with that rate and ends
/// at zero with zero rate and acceleration. The shown motion so leaves the hand-back at the ragdoll's
/// velocity; decaying the offset alone (a smoothstep) starts it at the clip's, a velocity pop of their
/// difference. `sim` is the ragdoll's last pose, `sim_before` its pose frame_s earlier, `clip0` / `clip1`
/// the placed matched frame and the one after it (local poses on the clip's skeleton).
class OffsetDecay {
 public:
  OffsetDecay(const LocalPose& sim, const LocalPose& sim_before, const LocalPose& clip0, const LocalPose& clip1,
              double frame_s, int frames);
  /// Frame k of the blend (0 = the hand-back, `frames` = the clip as it is) over the playing clip's `mp`.
  LocalPose shown(const LocalPose& mp, int k) const;

 private:
  int frames_;
  double seconds_;
  Eigen::Vector3d root_, root_rate_;
  std::vector<Eigen::Vector3d> rot_, rot_rate_;
};

/// Link states a frame_s s earlier, from their velocities (positions linear, orientations at constant
/// angular velocity): where the ragdoll was a frame before, for its velocity at the hand-back.
std::vector<LinkState> states_one_frame_before(std::vector<LinkState> states, double frame_s);

/// The viewer scores (ScenarioResult::root_velocity_jump_mps, float_s, hold_s) over trace frames
/// [from, to) at `fps`, from the trace's root, lowest and clip tracks.
void viewer_scores(const Trace& trace, int from, int to, double fps, ScenarioResult& res);

/// Where a matched clip goes for the blend. `roots` puts the clip's root on the ragdoll's (ground
/// position and heading); `clip` is the clip frame placed by `roots`, `ragdoll` the ragdoll's last
/// simulated pose (canonical joints, world, m). The result keeps the heading and moves the clip on the
/// ground so that its planted feet (ankle below kFootDownM in both poses) land where the ragdoll's
/// are: both planted, their midpoint; none, `roots` unchanged. Matching the roots instead leaves
/// every difference in root-to-foot offsets to be crossed by sliding feet while the blend's offset
/// decays; matching the feet leaves it to the root, which may move.
Placement planted_feet_placement(const CanonPose& ragdoll, const CanonPose& clip, Placement roots);

}  // namespace posebench::pipeline
