#include "bench/pipeline/playback.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace posebench::pipeline {

using Eigen::Quaterniond;
using Eigen::Vector3d;

namespace {

// Heading (rotation about y) of a root orientation: the yaw that takes the root's x axis (DeepMimic's
// forward) to its ground-plane projection.
double heading_of(const Quaterniond& q) {
  const Vector3d f = q * Vector3d::UnitX();
  return std::atan2(-f.z(), f.x());
}

}  // namespace

Placement Placement::matching(const data::AlignFrame& from, const data::AlignFrame& to) {
  Placement p;
  p.yaw = to.yaw - from.yaw;
  p.translation = to.origin - p.rotation() * from.origin;
  p.translation.y() = 0.0;
  return p;
}

data::WorldPose forward_kinematics(const data::Skeleton& skeleton, const LocalPose& pose) {
  const int n = skeleton.size();
  data::WorldPose w;
  w.position.resize(n);
  w.orientation.resize(n);
  for (int j = 0; j < n; ++j) {
    const auto& jt = skeleton.joints[j];
    const Quaterniond& r = pose.rotation[j];
    if (jt.parent < 0) {
      w.position[j] = pose.root_position;
      w.orientation[j] = r;
    } else {
      w.position[j] = w.position[jt.parent] + w.orientation[jt.parent] * jt.offset;
      w.orientation[j] = w.orientation[jt.parent] * r;
    }
  }
  return w;
}

ClipPlayer::ClipPlayer(data::Clip clip, bool loop_wrap) : clip_(std::move(clip)), wrap_(loop_wrap) {
  if (clip_.frames < 2 || !(clip_.frame_time > 0))
    throw std::runtime_error("playback: clip " + clip_.source + " needs >= 2 frames and frame_time > 0");
  if (wrap_) {
    // One cycle moves the root from frame 0 to the last frame: heading change and ground translation.
    const Quaterniond q0 = clip_.rotation(0, 0), q1 = clip_.rotation(clip_.frames - 1, 0);
    cycle_.yaw = heading_of(q1) - heading_of(q0);
    const Vector3d p0 = clip_.translation(0, 0), p1 = clip_.translation(clip_.frames - 1, 0);
    cycle_.translation = p1 - cycle_.rotation() * p0;
    cycle_.translation.y() = 0.0;
    const int n = clip_.skeleton.size(), last = clip_.frames - 1;
    seam_.resize(n);
    for (int j = 0; j < n; ++j) {
      // The last frame in the next cycle's coordinates (the root undone by one cycle's heading change).
      const Quaterniond end = j == 0 ? cycle_.rotation().conjugate() * clip_.rotation(last, 0) : clip_.rotation(last, j);
      Quaterniond d = (end * clip_.rotation(0, j).conjugate()).normalized();
      if (d.w() < 0) d.coeffs() = -d.coeffs();  // the short way round
      seam_[j] = d;
    }
    seam_height_ = p1.y() - p0.y();
  }
}

LocalPose ClipPlayer::interpolate(double u) const {
  const int n = clip_.skeleton.size();
  const int last = clip_.frames - 1;
  const int f0 = std::clamp(static_cast<int>(std::floor(u)), 0, last);
  const int f1 = std::min(f0 + 1, last);
  const double a = std::clamp(u - f0, 0.0, 1.0);
  LocalPose p;
  p.rotation.resize(n);
  for (int j = 0; j < n; ++j) p.rotation[j] = clip_.rotation(f0, j).slerp(a, clip_.rotation(f1, j)).normalized();
  p.root_position = (1 - a) * clip_.translation(f0, 0) + a * clip_.translation(f1, 0);
  return p;
}

LocalPose ClipPlayer::local_pose(double t) const {
  const int last = clip_.frames - 1;
  t = std::max(0.0, t);
  int cycles = 0;
  double u = t / clip_.frame_time;
  if (wrap_) {
    cycles = static_cast<int>(std::floor(u / last));
    u -= static_cast<double>(cycles) * last;
  } else {
    u = std::min(u, static_cast<double>(last));
  }
  LocalPose p = interpolate(u);
  if (cycles > 0) {
    const double s = std::clamp(1.0 - u / last, 0.0, 1.0);
    for (std::size_t j = 0; j < p.rotation.size(); ++j)
      p.rotation[j] = (Quaterniond::Identity().slerp(s, seam_[j]) * p.rotation[j]).normalized();
    p.root_position.y() += s * seam_height_;
  }
  for (int c = 0; c < cycles; ++c) {
    p.root_position = cycle_.apply(p.root_position);
    p.rotation[0] = cycle_.apply(p.rotation[0]).normalized();
  }
  return p;
}

data::WorldPose ClipPlayer::world_pose(double t, const Placement& placement) const {
  LocalPose p = local_pose(t);
  p.root_position = placement.apply(p.root_position);
  p.rotation[0] = placement.apply(p.rotation[0]).normalized();
  return forward_kinematics(clip_.skeleton, p);
}

LocalPose local_pose_of(const data::Skeleton& sk, const data::WorldPose& w) {
  LocalPose p;
  p.root_position = w.position[0];
  p.rotation.resize(sk.size());
  for (int j = 0; j < sk.size(); ++j) {
    const int par = sk.joints[j].parent;
    p.rotation[j] = par < 0 ? w.orientation[j] : (w.orientation[par].conjugate() * w.orientation[j]).normalized();
  }
  return p;
}

double two_bone_ik(const data::Skeleton& sk, LocalPose& pose, int top, int mid, int end, const Vector3d& target,
                   const std::optional<Vector3d>& hinge_flex_axis) {
  if (sk.joints.at(end).parent != mid || sk.joints.at(mid).parent != top)
    throw std::invalid_argument("two_bone_ik: joints " + std::to_string(top) + ", " + std::to_string(mid) + ", " +
                                std::to_string(end) + " are not a parent-child chain");
  data::WorldPose w = forward_kinematics(sk, pose);
  const Quaterniond end_world = w.orientation[end];
  const Vector3d H = w.position[top], K = w.position[mid], A = w.position[end];
  const double a = (K - H).norm(), b = (A - K).norm();
  if (a < 1e-9 || b < 1e-9) return (A - target).norm();
  // Knee: the interior angle H-K-A that makes |A - H| the (reachable) target distance.
  const double c = std::clamp((target - H).norm(), std::abs(a - b) + 1e-6, a + b - 1e-6);
  auto interior = [](double x, double y, double z) {
    return std::acos(std::clamp((x * x + y * y - z * z) / (2 * x * y), -1.0, 1.0));
  };
  if (hinge_flex_axis) {
    // In the hinge's own frame the thigh is u = K→H = −offset(mid) and the shin R(φ)v with v = offset(end),
    // so u·R(φ)v = C + A cos φ + B sin φ, and |A − H|² = |u|² + |v|² − 2 u·R(φ)v. The straightest angle
    // is φ_s = ψ + π (ψ = atan2(B, A)); the flexion ε from it that gives the distance c is taken on the
    // flexing side.
    const Vector3d n = hinge_flex_axis->normalized(), u = -sk.joints[mid].offset, v = sk.joints[end].offset;
    const Vector3d v_perp = v - v.dot(n) * n;
    const double C = u.dot(n) * v.dot(n), Ac = u.dot(v_perp), Bc = u.dot(n.cross(v_perp)), R = std::hypot(Ac, Bc);
    if (R > 1e-12) {
      const double D = 0.5 * (u.squaredNorm() + v.squaredNorm() - c * c);
      const double flexion = M_PI - std::acos(std::clamp((D - C) / R, -1.0, 1.0));
      pose.rotation[mid] = Quaterniond(Eigen::AngleAxisd(std::remainder(std::atan2(Bc, Ac) + M_PI + flexion, 2 * M_PI), n));
    }
  } else {
    Vector3d axis = (H - K).cross(A - K);
    if (axis.norm() < 1e-9) axis = w.orientation[mid] * Vector3d::UnitZ();  // straight leg: its own bend axis
    axis.normalize();
    // Rotating A - K about (H - K) × (A - K) by +δ opens the angle at K by δ.
    const Quaterniond bend(Eigen::AngleAxisd(interior(a, b, c) - interior(a, b, (A - H).norm()), axis));
    const int mid_parent = sk.joints[mid].parent;
    pose.rotation[mid] = (w.orientation[mid_parent].conjugate() * (bend * w.orientation[mid])).normalized();
  }
  w = forward_kinematics(sk, pose);
  // Hip: swing the chain so that the ankle lies on the line to the target.
  const Quaterniond swing = Quaterniond::FromTwoVectors(w.position[end] - H, target - H);
  const int top_parent = sk.joints[top].parent;
  const Quaterniond top_world = (swing * w.orientation[top]).normalized();
  pose.rotation[top] = top_parent < 0 ? top_world : (w.orientation[top_parent].conjugate() * top_world).normalized();
  w = forward_kinematics(sk, pose);
  pose.rotation[end] = (w.orientation[mid].conjugate() * end_world).normalized();
  return (w.position[end] - target).norm();
}

Vector3d reachable_foot_target(const Vector3d& hip, const Vector3d& target, const Vector3d& free_ankle, double reach,
                               double soft) {
  const Vector3d rel = target - hip;
  const double d = rel.norm(), d_free = (free_ankle - hip).norm();
  if (!(d > d_free)) return target;
  // The extra distance saturates at R: the free leg's room to straighten (90 % of it, so the knee keeps
  // some bend) or soft × reach, whichever is less.
  const double R = std::min(soft * reach, 0.9 * std::max(0.0, reach - d_free));
  const double d_soft = R > 1e-9 ? d_free + R * std::tanh((d - d_free) / R) : d_free;
  const double u = std::clamp((-rel.y() / reach - 0.5) / 0.3, 0.0, 1.0), upright = u * u * (3 - 2 * u);
  const double aim = d + upright * (d_soft - d);
  if (aim >= d) return target;
  const double ground2 = rel.x() * rel.x() + rel.z() * rel.z();
  if (aim * aim <= ground2) return hip + rel * (aim / d);  // no height is low enough: shorten along the leg
  Vector3d out = target;
  out.y() = hip.y() - std::sqrt(aim * aim - ground2);
  return out;
}

std::array<Vector3d, data::kCanonicalJoints> canonical(const data::WorldPose& pose, const data::JointMap& map) {
  std::array<Vector3d, data::kCanonicalJoints> out;
  data::canonical_positions(pose, map, out.data());
  return out;
}

}  // namespace posebench::pipeline
