#include "bench/pipeline/controllers.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <stdexcept>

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
  // Geometric rather than the solver's contact flag: contacts flicker on and off between steps.
  double lowest = std::numeric_limits<double>::infinity();
  for (const auto& p : r.box_corners(link)) lowest = std::min(lowest, p.y());
  return lowest < 0.02;
}

namespace {

// Composite inertia tensor (world axes, about `about`) of the links outboard of character joint j, for
// link poses given by `pos_of(l)` (centre of mass) and `rot_of(l)` (orientation).
template <class Pos, class Rot>
Matrix3d outboard_tensor(const Ragdoll& ragdoll, int j, const Vector3d& about, Pos pos_of, Rot rot_of, Matrix3d* inboard) {
  const auto& c = ragdoll.character();
  Matrix3d out_I = Matrix3d::Zero(), in_I = Matrix3d::Zero();
  for (int l = 0; l < ragdoll.link_count(); ++l) {
    const Matrix3d R = rot_of(l);
    const Vector3d r = pos_of(l) - about;
    const double m = ragdoll.link_mass(l);
    const Matrix3d I = R * ragdoll.link_inertia(l) * R.transpose() +
                       m * (r.squaredNorm() * Matrix3d::Identity() - r * r.transpose());
    (descends(c, ragdoll.joint_of_link(l), j) ? out_I : in_I) += I;
  }
  if (inboard) *inboard = in_I;
  return out_I;
}

double scalar_inertia(const data::deepmimic::JointDef& jd, const Matrix3d& I, const Vector3d& hinge_axis) {
  return jd.type == JointType::Spherical ? I.trace() / 3.0 : hinge_axis.dot(I * hinge_axis);
}

}  // namespace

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
  auto link_rot = [&](int l) { return rot[ragdoll.joint_of_link(l)].toRotationMatrix(); };
  auto link_pos = [&](int l) {
    const int lj = ragdoll.joint_of_link(l);
    return Vector3d(pos[lj] + rot[lj] * ragdoll.link_com_offset(l));
  };
  EffectiveInertia out;
  out.outboard.assign(nj, 0.0);
  out.inboard.assign(nj, 0.0);
  for (int j = 0; j < nj; ++j) {
    const auto& jd = c.joints[j];
    if (jd.type != JointType::Spherical && jd.type != JointType::Revolute) continue;
    Matrix3d in_I;
    const Matrix3d out_I = outboard_tensor(ragdoll, j, pos[j], link_pos, link_rot, &in_I);
    const Vector3d a = rot[j] * Vector3d::UnitZ();
    out.outboard[j] = scalar_inertia(jd, out_I, a);
    out.inboard[j] = scalar_inertia(jd, in_I, a);
  }
  return out;
}

namespace {

// outboard_inertia_now for link states and joint poses read once by the caller (PdController::apply
// needs it for every joint each step).
double outboard_inertia(const Ragdoll& r, int j, const std::vector<LinkState>& s, const data::WorldPose& pose) {
  const auto& jd = r.character().joints[j];
  if (jd.type != JointType::Spherical && jd.type != JointType::Revolute) return 0.0;
  const Matrix3d I = outboard_tensor(
      r, j, pose.position[j], [&](int l) { return s[l].position; },
      [&](int l) { return s[l].orientation.toRotationMatrix(); }, nullptr);
  return scalar_inertia(jd, I, pose.orientation[j] * Vector3d::UnitZ());
}

}  // namespace

double outboard_inertia_now(const Ragdoll& r, int j) { return outboard_inertia(r, j, r.link_states(), r.joint_pose()); }

std::vector<JointGains> deepmimic_gains(const data::deepmimic::Character& c, const std::string& ctrl_path) {
  std::vector<JointGains> out(c.size());
  if (!ctrl_path.empty()) {
    std::ifstream f(ctrl_path);
    if (!f) throw std::runtime_error("pd gains: cannot open " + ctrl_path);
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(f);
      for (const auto& pd : j.at("PDControllers")) {
        const int id = c.find(pd.at("Name").get<std::string>());
        if (id >= 0) out[id] = {pd.at("Kp").get<double>(), pd.at("Kd").get<double>()};
      }
    } catch (const std::exception& e) {
      throw std::runtime_error("pd gains: " + ctrl_path + ": " + e.what());
    }
    return out;
  }
  // DeepMimic's humanoid3d_ctrl.txt (the same character), kept here because the tests' tiny/ copy of
  // the data has no controller file; test_pipeline_ragdoll checks this table against the real file.
  const std::pair<const char*, JointGains> table[] = {
      {"chest", {1000, 100}}, {"neck", {100, 10}},     {"hip", {500, 50}},
      {"knee", {500, 50}},    {"ankle", {400, 40}},    {"shoulder", {400, 40}}, {"elbow", {300, 30}}};
  for (int j = 0; j < c.size(); ++j) {
    const auto& jd = c.joints[j];
    if (jd.type != JointType::Spherical && jd.type != JointType::Revolute) continue;
    std::string part = jd.name;
    for (const char* side : {"left_", "right_"})
      if (part.rfind(side, 0) == 0) part = part.substr(std::string(side).size());
    for (const auto& [name, g] : table)
      if (part == name) out[j] = g;
  }
  return out;
}

PdController::PdController(const Ragdoll& ragdoll, PdGains options, std::vector<JointGains> gains)
    : options_(options), gains_(std::move(gains)), inertia_(effective_inertia(ragdoll)) {
  const auto& c = ragdoll.character();
  if (gains_.empty()) gains_ = deepmimic_gains(c);
  if (static_cast<int>(gains_.size()) != c.size())
    throw std::runtime_error("pd: " + std::to_string(gains_.size()) + " gains for " + std::to_string(c.size()) +
                             " joints of " + c.source);
  l_ankle_ = c.find("left_ankle");
  r_ankle_ = c.find("right_ankle");
  l_hip_ = c.find("left_hip");
  r_hip_ = c.find("right_hip");
}

JointGains PdController::gains_now(const Ragdoll& r, int j) const {
  return gains_with(j, options_.inertia_scaling && inertia_.outboard[j] > 0 ? outboard_inertia_now(r, j) : 0.0);
}

JointGains PdController::gains_with(int j, double inertia_now) const {
  JointGains g = gains_[j];
  double m = options_.scale;
  if (options_.inertia_scaling && inertia_.outboard[j] > 0)
    m *= std::clamp(inertia_now / inertia_.outboard[j], options_.inertia_scale_min, options_.inertia_scale_max);
  g.kp *= m;
  g.kd *= m;
  return g;
}

void PdController::apply(Ragdoll& r, const PoseTarget& target, const std::vector<double>& scale) const {
  const auto& c = r.character();
  const double h = r.options().time_step;
  std::vector<LinkState> states;
  data::WorldPose pose;
  if (options_.inertia_scaling) {
    states = r.link_states();
    pose = r.joint_pose();
  }
  for (int j = 1; j < c.size(); ++j) {
    const auto& jd = c.joints[j];
    if (jd.type != JointType::Spherical && jd.type != JointType::Revolute) continue;
    const double s = scale.empty() ? 1.0 : scale[j];
    if (!(s > 0)) continue;
    const JointGains g = gains_with(j, options_.inertia_scaling ? outboard_inertia(r, j, states, pose) : 0.0);
    const double kp = s * g.kp, kd = s * g.kd;
    const double denom = kd + h * kp;
    if (!(denom > 0)) continue;
    const Quaterniond pf = r.joint_parent_frame(j);
    Vector3d e;
    if (jd.type == JointType::Spherical) {
      Quaterniond d = target.state.rotation[j] * r.local_rotation(j).conjugate();
      if (d.w() < 0) d.coeffs() = -d.coeffs();
      const Eigen::AngleAxisd aa(d.normalized());
      e = pf * (aa.axis() * aa.angle());
    } else {
      double de = target.state.angle[j] - r.hinge_angle(j);
      de = std::remainder(de, 2 * M_PI);  // the short way round
      e = de * (pf * Vector3d::UnitZ());
    }
    Vector3d num = kp * e;
    if (!target.velocity.empty()) num += kd * (pf * target.velocity[j]);
    if (!target.torque.empty()) num += target.torque[j];
    r.drive_joint(j, num / denom, 1.0 / denom, jd.torque_limit);
  }
}

Vector2d capture_point(const Vector3d& com, const Vector3d& v, double g) {
  const double w0 = std::sqrt(std::abs(g) / std::max(com.y(), 0.05));
  return Vector2d(com.x() + v.x() / w0, com.z() + v.z() / w0);
}

SupportState support_state(const Ragdoll& r, int swing_ankle) {
  SupportState s;
  std::vector<Vector2d> pts;
  const auto& c = r.character();
  for (const char* name : {"left_ankle", "right_ankle"}) {
    const int j = c.find(name);
    if (j < 0 || j == swing_ankle) continue;
    const int l = r.link_of_joint(j);
    if (!foot_down(r, l)) continue;
    ++s.feet_down;
    (name[0] == 'l' ? s.left_down : s.right_down) = true;
    for (const auto& p : r.box_corners(l)) pts.emplace_back(p.x(), p.z());
  }
  const Vector3d com = r.com();
  s.com = Vector2d(com.x(), com.z());
  s.capture_point = capture_point(com, r.com_velocity(), r.options().gravity);
  if (pts.empty()) {
    s.cp_outside = std::numeric_limits<double>::infinity();
    return s;
  }
  s.polygon = convex_hull(pts);
  Vector2d centre = Vector2d::Zero();
  for (const auto& p : s.polygon) centre += p;
  s.centre = centre / static_cast<double>(s.polygon.size());
  auto outside = [&](const Vector2d& x) {
    bool inside = s.polygon.size() >= 3;
    for (std::size_t i = 0; inside && i < s.polygon.size(); ++i)
      if (cross2(s.polygon[i], s.polygon[(i + 1) % s.polygon.size()], x) < 0) inside = false;
    if (inside) return 0.0;
    double d = std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < s.polygon.size(); ++i)
      d = std::min(d, segment_distance(x, s.polygon[i], s.polygon[(i + 1) % s.polygon.size()]));
    return d;
  };
  s.com_outside = outside(s.com);
  s.cp_outside = outside(s.capture_point);
  return s;
}

namespace {

double tilt_of(const Quaterniond& q) { return std::acos(std::clamp((q * Vector3d::UnitY()).y(), -1.0, 1.0)); }

Vector3d com_of(const Ragdoll& r, const std::vector<LinkState>& s, bool velocity) {
  Vector3d c = Vector3d::Zero();
  for (int l = 0; l < r.link_count(); ++l) c += r.link_mass(l) * (velocity ? s[l].linear_velocity : s[l].position);
  return c / r.total_mass();
}

// Yaw-free part of an orientation: the rotation that takes the heading (the frame's x axis, the
// character's facing, projected on the ground) to world x, applied to it.
Quaterniond yaw_of(const Quaterniond& q) {
  const Vector3d f = q * Vector3d::UnitX();
  return Quaterniond(Eigen::AngleAxisd(std::atan2(-f.z(), f.x()), Vector3d::UnitY()));
}

}  // namespace

BalanceReference balance_reference(const Ragdoll& r, const data::WorldPose& pose, const data::WorldPose* before,
                                   const data::WorldPose* after, double dt) {
  const auto& c = r.character();
  const std::vector<LinkState> s = r.states_from_poses(pose, before, after, dt);
  BalanceReference ref;
  ref.pelvis = pose.orientation[0];
  ref.com = com_of(r, s, false);
  ref.com_velocity = com_of(r, s, true);
  const int la = c.find("left_ankle"), ra = c.find("right_ankle"), chest = c.find("chest");
  if (la >= 0) ref.left_ankle = pose.position[la];
  if (ra >= 0) ref.right_ankle = pose.position[ra];
  ref.torso_tilt = tilt_of(pose.orientation[chest >= 0 ? chest : 0]);
  return ref;
}

namespace {

// The tests that need no support: the chest tilted beyond the reference's, the COM sunk below it.
void lost_without_support(double tilt, const Vector3d& com, const BalanceReference& ref, const BalanceGains& g,
                          BalanceState& out) {
  if (tilt > ref.torso_tilt + g.tilt_margin) {
    out.lost = true;
    out.why = "torso tilt";
  } else if (com.y() < ref.com.y() - g.sink_margin) {
    out.lost = true;
    out.why = "sinking";
  }
}

// The reference's COM relative to ITS stance ankles, carried over to ours: pose and COM targets agree.
Vector3d desired_com(const SupportState& sup, const data::WorldPose& pose, const BalanceReference& ref, int la, int ra) {
  Vector3d ours = Vector3d::Zero(), theirs = Vector3d::Zero();
  if (sup.left_down) { ours += pose.position[la]; theirs += ref.left_ankle; }
  if (sup.right_down) { ours += pose.position[ra]; theirs += ref.right_ankle; }
  ours /= sup.feet_down;
  theirs /= sup.feet_down;
  return ours + (ref.com - theirs);
}

// Jacobian transpose: each joint of a stance chain, foot upward, exerts (p_com − p_j) × F on the body
// above it (the joint's parent; add_joint_torque puts −t there); the stance hip may hold the pelvis.
void stance_torques(const Ragdoll& r, const data::WorldPose& pose, const SupportState& sup, const BalanceReference& ref,
                    const BalanceGains& g, const Vector3d& com, const Vector3d& F, double weight, int la, int ra,
                    PoseTarget& target) {
  const auto& c = r.character();
  const Vector3d F_leg = F / sup.feet_down;
  const double load = weight / sup.feet_down;  // normal force under each stance foot
  const Quaterniond pelvis_des = yaw_of(pose.orientation[0]) * (yaw_of(ref.pelvis).conjugate() * ref.pelvis);
  for (int ankle : {la, ra}) {
    if (ankle < 0 || !(ankle == la ? sup.left_down : sup.right_down)) continue;
    for (int j = ankle; j > 0; j = c.joints[j].parent) {
      Vector3d M = (com - pose.position[j]).cross(F_leg);
      if (j == ankle) {
        // The ground can hold the foot only while the centre of pressure stays under it: the torque
        // on the foot (−M) is limited by the load times the foot's extent in front of / behind and
        // beside the ankle (the foot box's corners, foot frame).
        const Quaterniond qf = pose.orientation[ankle];
        Vector3d lo = Vector3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
        for (const auto& p : r.box_corners(r.link_of_joint(ankle))) {
          const Vector3d l = qf.conjugate() * (p - pose.position[ankle]);
          lo = lo.cwiseMin(l);
          hi = hi.cwiseMax(l);
        }
        Vector3d foot = qf.conjugate() * (-M);  // torque on the foot, foot frame: (pz·N, ·, −px·N)
        foot.x() = std::clamp(foot.x(), lo.z() * load, hi.z() * load);
        foot.z() = std::clamp(foot.z(), -hi.x() * load, -lo.x() * load);
        M = -(qf * foot);
      }
      target.torque[j] -= M;
      if (c.joints[j].parent == 0) {
        // SIMBICON: the stance hip holds the pelvis at the reference's tilt (our own heading), i.e.
        // its target is the hip rotation that puts the pelvis there with the thigh where it is.
        // Only in single stance: with both feet down the legs already fix the pelvis, and a second
        // world-frame hold makes the hips fight each other in sideways pushes.
        if (g.torso_through_stance_hip && sup.feet_down == 1)
          target.state.rotation[j] = ((pelvis_des * c.joints[j].attach_rotation).conjugate() * pose.orientation[j]).normalized();
        break;
      }
    }
  }
}

}  // namespace

BalanceState apply_balance(const Ragdoll& r, const PdController& pd, const BalanceReference& ref, PoseTarget& target,
                           const BalanceGains& g, int swing_ankle) {
  const auto& c = r.character();
  BalanceState out;
  out.support = support_state(r, swing_ankle);
  const SupportState& sup = out.support;
  const data::WorldPose pose = r.joint_pose();
  const Vector3d com = r.com(), v = r.com_velocity();
  const int chest = c.find("chest");
  lost_without_support(tilt_of(pose.orientation[chest >= 0 ? chest : 0]), com, ref, g, out);
  if (sup.feet_down == 0) return out;  // flight (running): nothing to push against

  const int la = pd.left_ankle(), ra = pd.right_ankle();
  const Vector3d com_des = desired_com(sup, pose, ref, la, ra);
  const Vector2d cp_des = capture_point(Vector3d(com_des.x(), ref.com.y(), com_des.z()), ref.com_velocity,
                                        r.options().gravity);
  out.cp_error = cp_des - sup.capture_point;
  if (g.capture_point_test && sup.cp_outside > g.cp_margin && out.cp_error.norm() > g.cp_deviation && !out.lost) {
    out.lost = true;
    out.why = "capture point";
  }

  // Virtual force on the COM from the capture-point error (horizontal), capped. Kept inline: as a function
  // of its own the compiler contracts its multiply-adds differently (x86-64-v3 has FMA), which moves every
  // balanced trajectory in its last bits, and the benchmark's records are meant to stay bit-identical.
  const double m = r.total_mass(), weight = m * std::abs(r.options().gravity);
  Vector3d F(out.cp_error.x(), 0, out.cp_error.y());
  F = m * g.kp * F;
  F.x() += m * g.kd * (ref.com_velocity.x() - v.x());
  F.z() += m * g.kd * (ref.com_velocity.z() - v.z());
  if (F.norm() > g.max_force_fraction * weight) F *= g.max_force_fraction * weight / F.norm();
  if (g.gravity_comp > 0 || g.kp_height > 0) {
    const double up = m * (g.gravity_comp * std::abs(r.options().gravity) + g.kp_height * (com_des.y() - com.y()) +
                           g.kd_height * (ref.com_velocity.y() - v.y()));
    F.y() = std::clamp(up, 0.0, 1.5 * weight);  // the ground can only push
  }
  out.force = F;
  if (target.torque.empty()) target.torque.assign(c.size(), Vector3d::Zero());
  stance_torques(r, pose, sup, ref, g, com, F, weight, la, ra, target);
  return out;
}

void protective_pose(const data::deepmimic::Character& c, PoseTarget& target, double u) {
  u = std::clamp(u, 0.0, 1.0);
  auto bend = [&](const char* name, double angle) {
    const int j = c.find(name);
    if (j < 0) return;
    if (c.joints[j].type == JointType::Revolute) {
      target.state.angle[j] += u * (angle - target.state.angle[j]);
    } else {
      const Quaterniond want(Eigen::AngleAxisd(angle, Vector3d::UnitZ()));
      target.state.rotation[j] = target.state.rotation[j].slerp(u, want).normalized();
    }
  };
  // Flexed hips and knees lower the COM and land the body on its thighs rather than its head; a
  // tucked neck and chest keep the head off the ground (rotations about the joints' z axes, which
  // flex forward on this character).
  for (const char* h : {"left_hip", "right_hip"}) bend(h, 0.8);
  for (const char* k : {"left_knee", "right_knee"}) bend(k, -1.2);
  bend("chest", 0.3);
  bend("neck", 0.4);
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

double apply_docking(Ragdoll& r, const std::vector<LinkState>& target, const DockingGains& g, double max_total_n,
                     double* power, Vector3d* net) {
  const std::vector<LinkState> now = r.link_states();
  const int n = std::min(r.link_count(), static_cast<int>(target.size()));
  std::vector<Vector3d> F(n);
  double total = 0;
  for (int l = 0; l < n; ++l) {
    const double m = r.link_mass(l);
    F[l] = m * (-g.kf * (now[l].position - target[l].position) -
                g.bf * (now[l].linear_velocity - target[l].linear_velocity));
    total += F[l].norm();
  }
  // The cap scales every link's force alike, so the assistance keeps its shape and only its size is
  // limited: the seed's docking forces as a bounded "hand of god".
  const double k = (max_total_n > 0 && total > max_total_n) ? max_total_n / total : 1.0;
  double p = 0;
  Vector3d sum = Vector3d::Zero();
  for (int l = 0; l < n; ++l) {
    r.add_link_force_at_com(l, k * F[l]);
    p += k * F[l].dot(now[l].linear_velocity);
    sum += k * F[l];
  }
  if (power) *power = p;
  if (net) *net = sum;
  return k * total;
}

}  // namespace posebench::pipeline
