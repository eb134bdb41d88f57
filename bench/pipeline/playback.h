// Kinematic playback of a DeepMimic clip on the ragdoll's skeleton, and placing a clip somewhere else on
// the ground (at the ragdoll's root position and heading) for the sim -> mocap transition.
//
// Time: playback time t in seconds from the clip's frame 0; between frames root position is lerped and
// every joint rotation slerped. Past the end a "wrap" clip repeats its cycle, each repeat moved by the
// root displacement and heading change of one cycle (DeepMimic's loop convention: the last frame equals
// the first frame of the next cycle); a "none" clip holds its last frame. Many DeepMimic cycles do not
// close: run's last frame has the pelvis 0.1 rad less pitched than its first, walk's and zombie_walk's
// joints differ by up to 0.5 rad, so played as stored every seam is a jump in the pose and a spike in
// its velocity, and a ragdoll started or tracking there is thrown. So every repeat after the first
// starts from the last frame as recorded and reaches its own frames at its end: joint rotations and
// the root height carry the fraction 1 − u / last of the seam at frame position u. The first pass
// (t <= duration) plays the frames exactly as stored, the frames the pose database holds.
// Placement: Placement maps clip world coordinates to scene coordinates by a rotation about y and a
// ground-plane translation (heights are never changed).
// Threads: const methods are safe to call concurrently; the player keeps its own copy of the clip.
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <optional>
#include <vector>

#include "datasets_tools/deepmimic.h"
#include "datasets_tools/features.h"
#include "datasets_tools/joint_map.h"
#include "datasets_tools/skeleton.h"

namespace posebench::pipeline {

/// scene = R_y(yaw) * clip + translation (translation.y() is 0).
struct Placement {
  double yaw = 0.0;
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Eigen::Quaterniond rotation() const { return Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY())); }
  Eigen::Vector3d apply(const Eigen::Vector3d& p) const { return rotation() * p + translation; }
  Eigen::Quaterniond apply(const Eigen::Quaterniond& q) const { return rotation() * q; }
  /// The placement that moves a pose with alignment frame `from` onto alignment frame `to`
  /// (data::align_frame: root ground position and facing), i.e. the same root x,z and heading.
  static Placement matching(const data::AlignFrame& from, const data::AlignFrame& to);
};

/// A local pose in the clip's layout: per skeleton joint a local rotation, plus the root translation.
struct LocalPose {
  Eigen::Vector3d root_position = Eigen::Vector3d::Zero();
  std::vector<Eigen::Quaterniond> rotation;  ///< per Clip skeleton joint (head: identity)
};

/// FK of a LocalPose on `skeleton` (offsets from the skeleton, root from the pose).
data::WorldPose forward_kinematics(const data::Skeleton& skeleton, const LocalPose& pose);
/// The inverse: the local pose (parent-relative rotations, root translation) of a world pose on `skeleton`.
LocalPose local_pose_of(const data::Skeleton& skeleton, const data::WorldPose& pose);

/// Two-bone IK on a kinematic pose: moves joint `end` (an ankle) as close to `target` (world, m) as
/// the chain allows by re-bending `mid` (the knee) and then swinging `top` (the hip) toward the target.
/// `end` keeps its world orientation (the foot does not turn); nothing above `top` moves. `top` must be
/// `mid`'s parent and `mid` `end`'s. Returns the distance left between `end` and `target` (m; > 0 when
/// the target is out of reach).
/// Without `hinge_flex_axis` the knee re-bends in the plane it bends in now. With it, `mid` is a hinge
/// about that axis (unit, in the frame `mid`'s local rotation acts in) whose positive rotation flexes
/// it from its straightest angle (its rotation is replaced by one about that axis, so its rest
/// rotation must be the identity, as DeepMimic's knees' is): the knee is set to the flexion that
/// reaches the target on that side, whichever side it was on (a near-straight knee a hair past straight, re-bent in its own plane,
/// would fold backwards).
double two_bone_ik(const data::Skeleton& skeleton, LocalPose& pose, int top, int mid, int end, const Eigen::Vector3d& target,
                   const std::optional<Eigen::Vector3d>& hinge_flex_axis = std::nullopt);

/// Where two-bone IK should aim a planted foot held at `target` (world, m; y up) by a leg whose hip is
/// at `hip`, whose unmodified ankle is at `free_ankle`, and whose length straight is `reach`. Knee
/// angle is a steep function of hip-to-ankle distance near full extension (the last 0.03 % of the
/// leg's length straightens the last 3° of bend), so a lock that asks a nearly straight leg for a
/// few mm more snaps the knee straight and back, a jerk at the knee. Here the distance beyond the
/// free ankle's saturates smoothly (tanh) below `reach`, within `soft` × reach and at most 90 % of
/// the room the free leg has left, and the rest is taken up by raising the ankle with its ground
/// position kept: a heel rising, not a planted foot sliding. Only for an upright leg (hip at least
/// 0.5 × reach above the target, fully from 0.8 × reach): in a lying pose "up" is no direction that
/// shortens the leg. Returns `target` unchanged when it is no farther than the free ankle.
Eigen::Vector3d reachable_foot_target(const Eigen::Vector3d& hip, const Eigen::Vector3d& target,
                                      const Eigen::Vector3d& free_ankle, double reach, double soft = 0.03);

class ClipPlayer {
 public:
  ClipPlayer(data::Clip clip, bool loop_wrap);

  const data::Clip& clip() const { return clip_; }
  double duration() const { return (clip_.frames - 1) * clip_.frame_time; }
  bool loops() const { return wrap_; }

  /// Local pose at time t (>= 0; see the file comment for t past the end), before placement.
  LocalPose local_pose(double t) const;
  /// World pose at time t after `placement`.
  data::WorldPose world_pose(double t, const Placement& placement = {}) const;

 private:
  LocalPose interpolate(double u) const;  // stored frames at frame position u in [0, last]
  data::Clip clip_;
  bool wrap_ = false;
  Placement cycle_;  // one cycle's root motion (wrap clips)
  // Wrap clips: per skeleton joint, the rotation that takes frame 0's onto the last frame's in the next
  // cycle's coordinates (left-multiplied: the root's in the clip's world frame, the others' in their
  // parent frames), and the root-height step; a repeat carries the fraction 1 − u / last of both.
  std::vector<Eigen::Quaterniond> seam_;
  double seam_height_ = 0.0;
};

/// 16 canonical world positions of a WorldPose through the DeepMimic joint map (the same map the
/// database builder uses).
std::array<Eigen::Vector3d, data::kCanonicalJoints> canonical(const data::WorldPose& pose,
                                                               const data::JointMap& map);

}  // namespace posebench::pipeline
