#include "bench/pipeline/controllers.h"

#include <algorithm>
#include <cmath>

namespace posebench::pipeline {

using data::deepmimic::JointType;
using Eigen::Matrix3d;
using Eigen::Quaterniond;
using Eigen::Vector2d;
using Eigen::Vector3d;

namespace {

// Whether joint `j` is `ancestor` or below it.
bool descends(const data::deepmimic::Character& c, int j, int ancestor) {
  for (; j >= 0; j = c.joints[j].parent)
    if (j == ancestor) return true;
  return false;
}

double cross2(const Vector2d& o, const Vector2d& a, const Vector2d& b) {
  return (a - o).x() * (b - o).y() - (a - o).y() * (b - o).x();
}

std::vector<Vector2d> convex_hull(std::vector<Vector2d> p) {
  std::sort(p.begin(), p.end(), [](const Vector2d& a, const Vector2d& b) {
    return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y());
  });
  if (p.size() < 3) return p;
  std::vector<Vector2d> h(2 * p.size());
  std::size_t k = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    while (k >= 2 && cross2(h[k - 2], h[k - 1], p[i]) <= 0) --k;
    h[k++] = p[i];
  }
  for (std::size_t i = p.size() - 1, t = k + 1; i > 0; --i) {
    while (k >= t && cross2(h[k - 2], h[k - 1], p[i - 1]) <= 0) --k;
    h[k++] = p[i - 1];
  }
  h.resize(k - 1);
  return h;
}

double segment_distance(const Vector2d& p, const Vector2d& a, const Vector2d& b) {
  const Vector2d ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return (a + t * ab - p).norm();
}

}  // namespace

bool foot_down(const Ragdoll& r, int link) {
  // Geometric rather than the solver's contact flag: contacts flicker on and off between steps, and
  // switching a leg's gains between swing and stance every step makes the feet hop.
  double lowest = std::numeric_limits<double>::infinity();
  for (const auto& p : r.box_corners(link)) lowest = std::min(lowest, p.y());
  return lowest < 0.02;
}

EffectiveInertia effective_inertia(const Ragdoll& ragdoll) {
  const auto& c = ragdoll.character();
  const int nj = c.size();
  // Rest pose, as in the Ragdoll constructor (the root's placement does not matter).
  std::vector<Vector3d> pos(nj);
  std::vector<Quaterniond> rot(nj);
  for (int j = 0; j < nj; ++j) {
    const auto& jd = c.joints[j];
    if (jd.parent < 0) {
      pos[j] = Vector3d::Zero();
      rot[j] = jd.attach_rotation;
    } else {
      pos[j] = pos[jd.parent] + rot[jd.parent] * jd.attach;
      rot[j] = rot[jd.parent] * jd.attach_rotation;
    }
  }
  EffectiveInertia out;
  out.outboard.assign(nj, 0.0);
  out.inboard.assign(nj, 0.0);
  out.outboard_tensor.assign(nj, Matrix3d::Zero());
  out.inboard_tensor.assign(nj, Matrix3d::Zero());
  out.adjacent.assign(nj, 0.0);
  for (int j = 0; j < nj; ++j) {
    const auto& jd = c.joints[j];
    if (jd.type != JointType::Spherical && jd.type != JointType::Revolute) continue;
    Matrix3d out_I = Matrix3d::Zero(), in_I = Matrix3d::Zero(), child_I = Matrix3d::Zero(),
             parent_I = Matrix3d::Zero();
    const int child_link = ragdoll.link_of_joint(j), parent_link = ragdoll.link_of_joint(jd.parent);
    for (int l = 0; l < ragdoll.link_count(); ++l) {
      const int lj = ragdoll.joint_of_link(l);
      const Matrix3d R = rot[lj].toRotationMatrix();
      const Vector3d r = pos[lj] + R * ragdoll.link_com_offset(l) - pos[j];
      const double m = ragdoll.link_mass(l);
      const Matrix3d I = R * ragdoll.link_inertia(l) * R.transpose() +
                         m * (r.squaredNorm() * Matrix3d::Identity() - r * r.transpose());
      (descends(c, lj, j) ? out_I : in_I) += I;
      if (l == child_link) child_I = I;
      if (l == parent_link) parent_I = I;
    }
    const double ic = Eigen::SelfAdjointEigenSolver<Matrix3d>(child_I).eigenvalues().minCoeff();
    const double ip = Eigen::SelfAdjointEigenSolver<Matrix3d>(parent_I).eigenvalues().minCoeff();
    out.adjacent[j] = (ic > 0 && ip > 0) ? ic * ip / (ic + ip) : std::max(ic, ip);
    const Matrix3d Rj = rot[j].toRotationMatrix();
    out.outboard_tensor[j] = Rj.transpose() * out_I * Rj;
    out.inboard_tensor[j] = Rj.transpose() * in_I * Rj;
    if (jd.type == JointType::Spherical) {
      out.outboard[j] = out_I.trace() / 3.0;
      out.inboard[j] = in_I.trace() / 3.0;
    } else {
      const Vector3d a = rot[j] * Vector3d::UnitZ();
      out.outboard[j] = a.dot(out_I * a);
      out.inboard[j] = a.dot(in_I * a);
    }
  }
  return out;
}

PdController::PdController(const Ragdoll& ragdoll, PdGains gains)
    : gains_(gains), inertia_(effective_inertia(ragdoll)) {
  const auto& c = ragdoll.character();
  leg_.assign(c.size(), {});
  l_ankle_ = c.find("left_ankle");
  r_ankle_ = c.find("right_ankle");
  for (int ankle : {l_ankle_, r_ankle_}) {
    if (ankle < 0) continue;
    for (int j = ankle; j > 0; j = c.joints[j].parent) leg_[j] = {ankle};
  }
}

Vector3d PdController::joint_torque(const Ragdoll& r, int j, const PoseTarget& target, double scale, bool stance,
                                    int stance_feet) const {
  const auto& jd = r.character().joints[j];
  if (jd.type != JointType::Spherical && jd.type != JointType::Revolute) return Vector3d::Zero();
  const double share = stance ? gains_.stance_fraction / std::max(1, stance_feet) : 1.0;
  const double I = share * (stance ? inertia_.inboard[j] : inertia_.outboard[j]);
  const double ks = gains_.ks * scale * I, kd = gains_.kd * scale * I;
  const Quaterniond pf = r.joint_parent_frame(j);
  Vector3d w = r.relative_angular_velocity(j);
  if (!target.velocity.empty()) w -= target.velocity[j];
  Vector3d tau;
  if (jd.type == JointType::Spherical) {
    Quaterniond d = target.state.rotation[j] * r.local_rotation(j).conjugate();
    if (d.w() < 0) d.coeffs() = -d.coeffs();
    const Eigen::AngleAxisd aa(d.normalized());
    const Vector3d e = pf * (aa.axis() * aa.angle());
    // Tensor gains: the rest-pose tensor in the child joint frame, rotated to world.
    const Eigen::Matrix3d R = (pf * r.local_rotation(j)).toRotationMatrix();
    const Eigen::Matrix3d Iw =
        share * R * (stance ? inertia_.inboard_tensor[j] : inertia_.outboard_tensor[j]) * R.transpose();
    tau = scale * (Iw * (gains_.ks * e - gains_.kd * w));
  } else {
    const Vector3d a = pf * Vector3d::UnitZ();
    double e = target.state.angle[j] - r.hinge_angle(j);
    tau = (ks * e - kd * a.dot(w)) * a;
  }
  // Stable-PD style attenuation for joints whose gains are large for their lightest mode.
  const double imax = jd.type == JointType::Spherical
                          ? share * Eigen::SelfAdjointEigenSolver<Matrix3d>(
                                        stance ? inertia_.inboard_tensor[j] : inertia_.outboard_tensor[j])
                                        .eigenvalues()
                                        .maxCoeff()
                          : I;
  // A stance leg's foot is held by the ground, so its mode is the body above it, not the foot.
  const double ia = std::max(stance ? I : inertia_.adjacent[j], 1e-6), dt = r.options().time_step;
  tau /= 1.0 + dt * gains_.kd * scale * imax / ia + dt * dt * gains_.ks * scale * imax / ia;
  // Torque limit per joint-frame axis.
  Vector3d local = pf.conjugate() * tau;
  const double lim = jd.torque_limit;
  for (int k = 0; k < 3; ++k) local[k] = std::clamp(local[k], -lim, lim);
  return pf * local;
}

double PdController::apply(Ragdoll& r, const PoseTarget& target, const std::vector<double>& scale) const {
  const auto& c = r.character();
  const bool l_down = l_ankle_ >= 0 && foot_down(r, r.link_of_joint(l_ankle_));
  const bool r_down = r_ankle_ >= 0 && foot_down(r, r.link_of_joint(r_ankle_));
  const int feet = static_cast<int>(l_down) + static_cast<int>(r_down);
  double total = 0;
  for (int j = 1; j < c.size(); ++j) {
    const double s = scale.empty() ? 1.0 : scale[j];
    if (s <= 0) continue;
    bool stance = false;
    if (!leg_[j].empty() && gains_.stance_fraction > 0) stance = (leg_[j][0] == l_ankle_) ? l_down : r_down;
    const Vector3d t = joint_torque(r, j, target, s, stance, feet);
    r.add_joint_torque(j, t);
    total += t.norm();
  }
  return total;
}

SupportState support_state(const Ragdoll& r) {
  SupportState s;
  std::vector<Vector2d> pts;
  const auto& c = r.character();
  for (const char* name : {"left_ankle", "right_ankle"}) {
    const int j = c.find(name);
    if (j < 0) continue;
    const int l = r.link_of_joint(j);
    if (!foot_down(r, l)) continue;
    ++s.feet_down;
    for (const auto& p : r.box_corners(l)) pts.emplace_back(p.x(), p.z());
  }
  const Vector3d com = r.com();
  s.com = Vector2d(com.x(), com.z());
  if (pts.empty()) return s;
  s.polygon = convex_hull(pts);
  Vector2d centre = Vector2d::Zero();
  for (const auto& p : s.polygon) centre += p;
  s.centre = centre / static_cast<double>(s.polygon.size());
  bool inside = s.polygon.size() >= 3;
  for (std::size_t i = 0; inside && i < s.polygon.size(); ++i)
    if (cross2(s.polygon[i], s.polygon[(i + 1) % s.polygon.size()], s.com) < 0) inside = false;
  if (!inside) {
    double d = std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < s.polygon.size(); ++i)
      d = std::min(d, segment_distance(s.com, s.polygon[i], s.polygon[(i + 1) % s.polygon.size()]));
    s.com_outside = d;
  }
  return s;
}

Vector3d apply_balance(Ragdoll& r, const PdController& pd, const BalanceGains& g) {
  const SupportState s = support_state(r);
  if (s.feet_down == 0) return Vector3d::Zero();
  const double m = r.total_mass();
  const Vector3d v = r.com_velocity();
  const Vector2d err = s.centre - s.com;
  const Vector2d f2 = m * (g.kr * err - g.br * Vector2d(v.x(), v.z()));
  const Vector3d F(f2.x(), 0.0, f2.y());
  const auto& c = r.character();
  const data::WorldPose pose = r.joint_pose();
  for (int ankle : {pd.left_ankle(), pd.right_ankle()}) {
    if (ankle < 0 || !foot_down(r, r.link_of_joint(ankle))) continue;
    int hip = ankle;
    while (c.joints[hip].parent > 0) hip = c.joints[hip].parent;
    const Vector3d X = pose.position[ankle] - pose.position[hip];  // X(hip -> ankle)
    Vector3d M = (F / s.feet_down).cross(X);                        // torque on the shank about the ankle
    const double lim = c.joints[ankle].torque_limit;
    if (M.norm() > lim) M *= lim / M.norm();
    // add_joint_torque puts -t on the parent (the shank): t = -M puts +M on the shank.
    r.add_joint_torque(ankle, -M);
  }
  return F;
}

FallReaction fall_reaction(const Ragdoll& r, PoseTarget& target, const FallOptions& o) {
  const auto& c = r.character();
  FallReaction fr;
  fr.scale.assign(c.size(), o.body_scale);
  const int ls = c.find("left_shoulder"), rs = c.find("right_shoulder");
  const int le = c.find("left_elbow"), re = c.find("right_elbow");
  if (ls < 0 || rs < 0 || le < 0 || re < 0) return fr;
  const data::WorldPose pose = r.joint_pose();
  const std::vector<Vector3d> vel = r.joint_velocities();
  // Fall direction: the COM's horizontal velocity, else its offset from the support centre.
  Vector3d d = r.com_velocity();
  d.y() = 0;
  if (d.norm() < 0.2) {
    const SupportState s = support_state(r);
    d = Vector3d(s.com.x() - s.centre.x(), 0, s.com.y() - s.centre.y());
  }
  if (d.norm() > 1e-6) d.normalize();
  Vector3d left = pose.position[ls] - pose.position[rs];
  left.y() = 0;
  if (left.norm() > 1e-6) left.normalize();
  const double side = d.dot(left);  // +1: falling to the left
  fr.left_arm = side > -0.5;
  fr.right_arm = side < 0.5;
  const double g = std::abs(r.options().gravity);
  auto reach = [&](int shoulder, int elbow, Vector3d& landing) {
    const Vector3d p = pose.position[shoulder], v = vel[shoulder];
    const double y = std::max(p.y(), 0.0);
    const double t = (v.y() + std::sqrt(v.y() * v.y() + 2 * g * y)) / g;  // time to reach the ground
    landing = p + v * t;
    landing.y() = 0;
    Vector3d u = landing - p;
    if (u.norm() < 1e-6) u = -Vector3d::UnitY();
    const Vector3d ul = r.joint_parent_frame(shoulder).conjugate() * u.normalized();
    target.state.rotation[shoulder] = Quaterniond::FromTwoVectors(-Vector3d::UnitY(), ul);
    target.state.angle[elbow] = o.elbow_bend;
    fr.scale[shoulder] = o.arm_scale;
    fr.scale[elbow] = o.arm_scale;
  };
  if (fr.left_arm) reach(ls, le, fr.left_landing);
  if (fr.right_arm) reach(rs, re, fr.right_landing);
  return fr;
}

void apply_docking(Ragdoll& r, const std::vector<LinkState>& target, const DockingGains& g) {
  const std::vector<LinkState> now = r.link_states();
  for (int l = 0; l < r.link_count() && l < static_cast<int>(target.size()); ++l) {
    const double m = r.link_mass(l);
    const Vector3d F = m * (-g.kf * (now[l].position - target[l].position) - g.bf * now[l].linear_velocity);
    r.add_link_force_at_com(l, F);
  }
}

}  // namespace posebench::pipeline
