// The seed method's pose feature: 16 canonical joint positions in a body-aligned frame (d = 48),
// optionally followed by their velocities (another 48). Computed from WORLD positions only, so the
// same function serves mocap (positions from forward kinematics) and the ragdoll (positions read off
// the simulated bodies): a database pose and a ragdoll pose are compared in exactly one way.
//
// Alignment ("root alignment"): subtract the root's ground-plane translation (x, z; the height y is
// kept), then rotate about the vertical y axis so the body faces +Z. Facing is derived from the hip and
// shoulder lines: across = (l_hip - r_hip) + (l_shoulder - r_shoulder) projected on the ground plane,
// forward = across × up (y-up, right-handed: a body facing +Z has its left side towards +X). Using
// both lines keeps the facing stable when the pelvis or the chest alone twists.
// Units: positions metres, velocities metres/second, both multiplied by their block weight.
// Layout (FeatureLayout below): block "positions" = 16 joints × (x, y, z) in canonical order, then,
//   when velocity_weight > 0, block "velocities" = 16 × (vx, vy, vz) in the same order. Velocities are
//   finite differences (p_t - p_{t-1}) / dt of WORLD positions, expressed in the CURRENT pose's aligned
//   frame (rotated by the current facing; translation-free by construction).
// Threads: pure functions; safe from any thread.
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <string>
#include <string_view>
#include <vector>

namespace posebench::data {

constexpr int kCanonicalJoints = 16;
constexpr int kPositionDims = 3 * kCanonicalJoints;  ///< 48, the seed method's d

/// Canonical joint indices (the agreed order; do not reorder: databases on disk depend on it).
enum CanonicalJoint : int {
  kRoot = 0, kChest, kNeck, kHead,
  kLShoulder, kLElbow, kLWrist,
  kRShoulder, kRElbow, kRWrist,
  kLHip, kLKnee, kLAnkle,
  kRHip, kRKnee, kRAnkle,
};

/// "root", "chest", "neck", "head", "l_shoulder", ..., "r_ankle" (16 names, CanonicalJoint order).
const std::array<std::string_view, kCanonicalJoints>& canonical_joint_names();
/// Index of a canonical name, or -1.
int canonical_joint_index(std::string_view name);

struct FeatureOptions {
  double position_weight = 1.0;  ///< multiplies the positions block (metres)
  double velocity_weight = 0.0;  ///< > 0 adds the velocities block (m/s) multiplied by this; 0: no block
  bool velocities() const { return velocity_weight > 0.0; }
};

struct FeatureBlock {
  std::string name;   ///< "positions" or "velocities"
  int offset = 0;     ///< first column
  int size = 0;       ///< columns
  double weight = 1;  ///< the factor already applied to this block
  std::string units;  ///< "m" or "m/s"
};

struct FeatureLayout {
  std::vector<FeatureBlock> blocks;
  int dim = 0;  ///< sum of block sizes; checked against the offsets when built
};

/// 48 (positions only) or 96 (with velocities).
int feature_dim(const FeatureOptions& options);
FeatureLayout feature_layout(const FeatureOptions& options);

/// The body-aligned frame of a pose: aligned = rotation * (world - origin), origin = (root.x, 0, root.z).
struct AlignFrame {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  double yaw = 0.0;  ///< radians: the world facing direction is (sin yaw, 0, cos yaw)
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();  ///< rotation about y by -yaw

  Eigen::Vector3d to_local(const Eigen::Vector3d& world) const { return rotation * (world - origin); }
  Eigen::Vector3d to_world(const Eigen::Vector3d& local) const {
    return rotation.transpose() * local + origin;
  }
};

/// Alignment frame of 16 canonical world positions (metres). If the hip and shoulder lines are both
/// degenerate (vertical or zero), yaw is 0.
AlignFrame align_frame(const Eigen::Vector3d* positions16);

/// Writes feature_dim(options) floats to out.
///   positions16: 16 canonical WORLD positions, metres, at time t.
///   previous16:  the same joints at time t - dt; required when options.velocities(), else ignored
///                (nullptr is allowed only without velocities; a clip's first frame passes its second
///                frame's difference, see database.cpp).
///   dt:          seconds between previous16 and positions16 (> 0 when velocities are on).
void pose_features(const Eigen::Vector3d* positions16, const Eigen::Vector3d* previous16, double dt,
                   const FeatureOptions& options, float* out);

inline std::vector<float> pose_features(const std::array<Eigen::Vector3d, kCanonicalJoints>& positions,
                                        const FeatureOptions& options = {}) {
  std::vector<float> out(static_cast<std::size_t>(feature_dim(options)));
  pose_features(positions.data(), nullptr, 0.0, options, out.data());
  return out;
}

}  // namespace posebench::data
