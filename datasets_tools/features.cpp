#include "datasets_tools/features.h"

#include <cmath>

#include "datasets_tools/errors.h"

namespace posebench::data {

const std::array<std::string_view, kCanonicalJoints>& canonical_joint_names() {
  static const std::array<std::string_view, kCanonicalJoints> names = {
      "root",       "chest",   "neck",    "head",  "l_shoulder", "l_elbow", "l_wrist", "r_shoulder",
      "r_elbow",    "r_wrist", "l_hip",   "l_knee", "l_ankle",   "r_hip",   "r_knee",  "r_ankle"};
  return names;
}

int canonical_joint_index(std::string_view name) {
  const auto& names = canonical_joint_names();
  for (int i = 0; i < kCanonicalJoints; ++i)
    if (names[i] == name) return i;
  return -1;
}

int feature_dim(const FeatureOptions& options) {
  return kPositionDims + (options.velocities() ? kPositionDims : 0);
}

FeatureLayout feature_layout(const FeatureOptions& options) {
  FeatureLayout layout;
  layout.blocks.push_back({"positions", 0, kPositionDims, options.position_weight, "m"});
  if (options.velocities())
    layout.blocks.push_back({"velocities", kPositionDims, kPositionDims, options.velocity_weight, "m/s"});
  int offset = 0;
  for (const auto& b : layout.blocks) {
    if (b.offset != offset) throw DataError("feature layout: block '" + b.name + "' does not start where the previous ends");
    offset += b.size;
  }
  layout.dim = offset;
  if (layout.dim != feature_dim(options)) throw DataError("feature layout: blocks do not add up to feature_dim");
  return layout;
}

AlignFrame align_frame(const Eigen::Vector3d* p) {
  AlignFrame a;
  a.origin = Eigen::Vector3d(p[kRoot].x(), 0.0, p[kRoot].z());
  Eigen::Vector3d across = (p[kLHip] - p[kRHip]) + (p[kLShoulder] - p[kRShoulder]);
  across.y() = 0.0;
  // forward = across × up, with up = +y: (ax, 0, az) × (0, 1, 0) = (-az, 0, ax).
  const double fx = -across.z(), fz = across.x();
  a.yaw = (fx == 0.0 && fz == 0.0) ? 0.0 : std::atan2(fx, fz);
  a.rotation = Eigen::AngleAxisd(-a.yaw, Eigen::Vector3d::UnitY()).toRotationMatrix();
  return a;
}

void pose_features(const Eigen::Vector3d* positions16, const Eigen::Vector3d* previous16, double dt,
                   const FeatureOptions& options, float* out) {
  const AlignFrame a = align_frame(positions16);
  const double wp = options.position_weight;
  for (int j = 0; j < kCanonicalJoints; ++j) {
    const Eigen::Vector3d local = a.to_local(positions16[j]);
    for (int c = 0; c < 3; ++c) out[3 * j + c] = static_cast<float>(wp * local[c]);
  }
  if (!options.velocities()) return;
  if (previous16 == nullptr || !(dt > 0.0))
    throw DataError("pose_features: the velocity block needs the previous positions and dt > 0");
  const double wv = options.velocity_weight / dt;
  for (int j = 0; j < kCanonicalJoints; ++j) {
    const Eigen::Vector3d v = a.rotation * (positions16[j] - previous16[j]);
    for (int c = 0; c < 3; ++c) out[kPositionDims + 3 * j + c] = static_cast<float>(wv * v[c]);
  }
}

}  // namespace posebench::data
