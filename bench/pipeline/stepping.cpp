#include "bench/pipeline/stepping.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace posebench::pipeline {

namespace dm = data::deepmimic;
using Eigen::Quaterniond;
using Eigen::Vector2d;
using Eigen::Vector3d;

namespace {

Vector2d ground(const Vector3d& p) { return Vector2d(p.x(), p.z()); }

// Heading-only part of an orientation (its x axis, the facing, projected on the ground), as in
// controllers.cpp and held_pose: this character's frames face along their x axis.
Quaterniond heading_of(const Quaterniond& q) {
  const Vector3d f = q * Vector3d::UnitX();
  return Quaterniond(Eigen::AngleAxisd(std::atan2(-f.z(), f.x()), Vector3d::UnitY()));
}

double smoothstep(double u) {
  u = std::clamp(u, 0.0, 1.0);
  return u * u * (3.0 - 2.0 * u);
}

// Centroid of a foot's box corners on the ground plane.
Vector2d foot_centre(const Ragdoll& r, int link) {
  Vector2d c = Vector2d::Zero();
  const auto corners = r.box_corners(link);
  for (const auto& p : corners) c += ground(p);
  return corners.empty() ? c : Vector2d(c / static_cast<double>(corners.size()));
}

}  // namespace

double StepRecord::error_m() const { return (ground(landed) - ground(target)).norm(); }

double StepRecord::width_m() const {
  const bool left_foot = ankle >= 0 && ankle == left_ankle;
  return (landed - stance).dot(left_axis) * (left_foot ? 1.0 : -1.0);
}

StepController::StepController(const Ragdoll& r, const data::Skeleton& skeleton, SteppingOptions options)
    : o_(options), sk_(skeleton), character_(&r.character()) {
  const auto& c = *character_;
  legs_ = {{{c.find("left_hip"), c.find("left_knee"), c.find("left_ankle")},
            {c.find("right_hip"), c.find("right_knee"), c.find("right_ankle")}}};
  for (int i = 0; i < 2; ++i) {
    const auto& leg = legs_[i];
    if (leg[0] <= 0 || leg[1] <= 0 || leg[2] <= 0 || sk_.joints[leg[2]].parent != leg[1] || sk_.joints[leg[1]].parent != leg[0]) {
      o_.enabled = false;  // not a two-bone leg: this character cannot step
      return;
    }
    ankle_links_[i] = r.link_of_joint(leg[2]);
    for (int j : leg) leg_mass_[i] += r.link_mass(r.link_of_joint(j));
    reach_[i] = sk_.joints[leg[1]].offset.norm() + sk_.joints[leg[2]].offset.norm();
    // DeepMimic knees are hinges about z with limits [−π, 0]: flexion is the rotation whose sign the
    // limits allow (as the blend's foot locks read it).
    const auto& knee = c.joints[leg[1]];
    knee_flex_[i] = Vector3d(0, 0, knee.lim_high[0] <= 0 ? -1.0 : 1.0);
  }
}

void StepController::set_stance(const Ragdoll& r) {
  if (!o_.enabled) return;
  const data::WorldPose pose = r.joint_pose();
  const Vector3d mid = 0.5 * (pose.position[legs_[0][2]] + pose.position[legs_[1][2]]);
  const Quaterniond yaw = heading_of(pose.orientation[0]);
  stance_offset_ = yaw.conjugate() * (pose.position[0] - mid);
  stance_tilt_ = (yaw.conjugate() * pose.orientation[0]).normalized();
  ankle_height_ = mid.y();
  have_ankle_height_ = have_stance_ = true;
}

bool StepController::should_step(const Ragdoll& r, const SupportState& sup, const BalanceReference& ref, bool moving) const {
  if (sup.feet_down == 0 || !(sup.cp_outside > o_.trigger_margin_m)) return false;
  // The reference's capture point carried over to our feet, as apply_balance's target is.
  Vector3d ours = Vector3d::Zero(), theirs = Vector3d::Zero();
  const data::WorldPose pose = r.joint_pose();
  if (sup.left_down) { ours += pose.position[legs_[0][2]]; theirs += ref.left_ankle; }
  if (sup.right_down) { ours += pose.position[legs_[1][2]]; theirs += ref.right_ankle; }
  const Vector3d shift = (ours - theirs) / sup.feet_down;
  const Vector2d cp_ref = capture_point(ref.com + Vector3d(shift.x(), 0, shift.z()), ref.com_velocity, r.options().gravity);
  return (cp_ref - sup.capture_point).norm() > (moving ? o_.moving_trigger_deviation_m : o_.trigger_deviation_m);
}

// Which foot steps: the one in the air when only one is down; else the foot on the side the capture
// point has gone to (stepping with the other would cross the legs), or, for a push straight ahead or
// back, the foot farther from it.
int StepController::choose_swing(const Ragdoll& r, const SupportState& sup) const {
  if (sup.left_down != sup.right_down) return sup.left_down ? 1 : 0;
  const data::WorldPose pose = r.joint_pose();
  Vector2d left = ground(pose.position[legs_[0][0]] - pose.position[legs_[1][0]]);
  if (left.norm() > 1e-9) left.normalize();
  const Vector2d L = ground(pose.position[legs_[0][2]]), R = ground(pose.position[legs_[1][2]]);
  const double side = (sup.capture_point - 0.5 * (L + R)).dot(left);
  if (side > 0.02) return 0;
  if (side < -0.02) return 1;
  return (sup.capture_point - L).norm() >= (sup.capture_point - R).norm() ? 0 : 1;
}

// The swing ankle's landing point for a touchdown `remaining` seconds from now (see the file comment).
Vector3d StepController::plan_target(const Ragdoll& r, int swing, double remaining, bool* reachable) const {
  const int stance = 1 - swing;
  const data::WorldPose pose = r.joint_pose();
  const Vector3d com = r.com();
  const Vector2d cp = capture_point(com, r.com_velocity(), r.options().gravity);
  const Vector2d S = ground(pose.position[legs_[stance][2]]);
  // The stance foot's centre of pressure: toward the capture point, within the foot (its centre ± 8 cm).
  const Vector2d fc = foot_centre(r, ankle_links_[stance]);
  Vector2d to_cp = cp - fc;
  const Vector2d p = fc + (to_cp.norm() > 0.08 ? Vector2d(to_cp.normalized() * 0.08) : to_cp);
  const double w0 = std::sqrt(std::abs(r.options().gravity) / std::max(com.y(), 0.3));
  const Vector2d cp_land = p + (cp - p) * std::exp(w0 * std::max(0.0, remaining));
  Vector2d along = cp_land - S;
  if (along.norm() > 1e-9) along.normalize();
  Vector2d want = cp_land + o_.target_offset_m * along - foot_centre_offset_;
  // No crossing: at least min_width from the stance ankle on the swing foot's side (the hips' axis).
  Vector2d left = ground(pose.position[legs_[0][0]] - pose.position[legs_[1][0]]);
  if (left.norm() > 1e-9) left.normalize();
  const double side = swing == 0 ? 1.0 : -1.0;
  const double lateral = (want - S).dot(left) * side;
  if (lateral < o_.min_width_m) want += (o_.min_width_m - lateral) * side * left;
  if (reachable) *reachable = (want - S).norm() <= o_.fall_reach_m;
  if ((want - S).norm() > o_.max_reach_m) want = S + (want - S).normalized() * o_.max_reach_m;
  return Vector3d(want.x(), ankle_height_, want.y());
}

void StepController::start_swing(const Ragdoll& r, int swing, double t) {
  swing_ = swing;
  lift_t_ = t;
  const data::WorldPose pose = r.joint_pose();
  lift_from_ = pose.position[legs_[swing][2]];
  lift_left_ = pose.position[legs_[0][0]] - pose.position[legs_[1][0]];
  lift_left_.y() = 0;
  lift_left_ = lift_left_.norm() > 1e-9 ? Vector3d(lift_left_.normalized()) : Vector3d::UnitZ();
  foot_centre_offset_ = foot_centre(r, ankle_links_[swing]) - ground(lift_from_);
  state_.active = state_.swinging = true;
  state_.swing_ankle = legs_[swing][2];
  if (std::isnan(first_lift_off_)) first_lift_off_ = t;
}

// Two-bone IK of leg `leg` on `lp` (a local pose of `pose`) toward `ankle`, the foot level with its heading.
void StepController::leg_ik(const data::WorldPose& pose, int leg, const Vector3d& ankle, LocalPose& lp) const {
  const auto& j = legs_[leg];
  two_bone_ik(sk_, lp, j[0], j[1], j[2], ankle, knee_flex_[leg]);
  const data::WorldPose w = forward_kinematics(sk_, lp);
  lp.rotation[j[2]] = (w.orientation[j[1]].conjugate() * heading_of(pose.orientation[j[2]])).normalized();
}

// The leg's joints of `lp` as PD targets (pose_target's conversion), with rates toward `ahead`.
void StepController::write_leg(const LocalPose& lp, const LocalPose* ahead, double dt, int leg, PoseTarget& target) const {
  const auto& c = *character_;
  if (target.velocity.empty()) target.velocity.assign(c.size(), Vector3d::Zero());
  for (int j : legs_[leg]) {
    auto to_state = [&](const LocalPose& p) { return (c.joints[j].attach_rotation.conjugate() * p.rotation[j]).normalized(); };
    const Quaterniond q = to_state(lp);
    target.state.rotation[j] = q;
    double angle = 2.0 * std::atan2(q.z(), q.w());
    if (angle > M_PI) angle -= 2 * M_PI;
    target.state.angle[j] = angle;
    target.velocity[j].setZero();
    if (!ahead || !(dt > 0)) continue;
    const Quaterniond qa = to_state(*ahead);
    if (c.joints[j].type == dm::JointType::Revolute) {
      double a2 = 2.0 * std::atan2(qa.z(), qa.w());
      target.velocity[j].z() = std::remainder(a2 - angle, 2 * M_PI) / dt;
    } else {
      Quaterniond d = qa * q.conjugate();
      if (d.w() < 0) d.coeffs() = -d.coeffs();
      const Eigen::AngleAxisd aa(d.normalized());
      target.velocity[j] = aa.axis() * aa.angle() / dt;
    }
  }
}

void StepController::swing_targets(const Ragdoll& r, double t, PoseTarget& target, std::vector<double>& gain_scale) {
  const double T = std::max(o_.swing_time_s, 1e-3);
  const double elapsed = t - lift_t_;
  if (elapsed <= o_.replan_until * T) state_.target = plan_target(r, swing_, T - elapsed, nullptr);
  const data::WorldPose pose = r.joint_pose();
  // The planned path at a time: the ground position eases from lift-off to the target, the height from
  // the lift-off height to the flat-foot height with a sine-shaped lift; past the swing time the foot
  // is pressed 1 cm below its flat height until it touches down.
  // Every point of the path keeps min_width from the stance ankle across the hips' current axis, so a foot
  // starting inside never swings across the stance leg; the hold fades out over the swing's last part, so
  // the path still ends on the target (which plan_target keeps that far out when it plans it).
  const Vector3d S = pose.position[legs_[1 - swing_][2]];
  Vector3d left = pose.position[legs_[0][0]] - pose.position[legs_[1][0]];
  left.y() = 0;
  if (left.norm() > 1e-9) left.normalize();
  const double side = swing_ == 0 ? 1.0 : -1.0;
  auto keep_width = [&](Vector3d& p, double s) {
    const double lateral = (p - S).dot(left) * side;
    if (lateral < o_.min_width_m) p += (1.0 - smoothstep((s - 0.6) / 0.3)) * (o_.min_width_m - lateral) * side * left;
  };
  auto path = [&](double e) {
    const double s = std::clamp(e / T, 0.0, 1.0), u = smoothstep(s);
    Vector3d p = lift_from_ + u * (state_.target - lift_from_);
    p.y() = (1.0 - u) * lift_from_.y() + u * ankle_height_ + o_.lift_m * std::sin(M_PI * s) - (e >= T ? 0.01 : 0.0);
    keep_width(p, s);
    return p;
  };
  const double dt = 1.0 / 120.0;
  // The rates: the IK dt later, on the pelvis carried on by its own velocity (the body moves under a
  // foot aimed at a fixed point; rates from a still pelvis would damp the very motion that keeps it there).
  LocalPose now = local_pose_of(sk_, pose), ahead = now;
  const LinkState root = r.link_states()[0];  // a copy: link_states() returns by value
  ahead.root_position += dt * root.linear_velocity;
  const double w = root.angular_velocity.norm();
  if (w > 1e-9) ahead.rotation[0] = (Quaterniond(Eigen::AngleAxisd(w * dt, root.angular_velocity / w)) * ahead.rotation[0]).normalized();
  const data::WorldPose pose_ahead = forward_kinematics(sk_, ahead);
  leg_ik(pose, swing_, path(elapsed), now);
  leg_ik(pose_ahead, swing_, path(elapsed + dt), ahead);
  write_leg(now, &ahead, dt, swing_, target);
  for (int j : legs_[swing_]) gain_scale[j] = o_.swing_gain_scale;
  // The virtual spring on the ankle, as hip and knee torques (a force at the ankle exerts none there).
  const int ankle = legs_[swing_][2];
  const Vector3d A = pose.position[ankle], vA = r.joint_velocities()[ankle];
  Vector3d F = leg_mass_[swing_] * (o_.foot_kp * (path(elapsed) - A) + o_.foot_kd * ((path(elapsed + dt) - path(elapsed)) / dt - vA));
  const double cap = o_.foot_force_cap * leg_mass_[swing_] * std::abs(r.options().gravity);
  if (F.norm() > cap) F *= cap / F.norm();
  if (target.torque.empty()) target.torque.assign(character_->size(), Vector3d::Zero());
  for (int k = 0; k < 2; ++k) {
    const int j = legs_[swing_][k];
    target.torque[j] += (A - pose.position[j]).cross(F);
  }
}

// Both legs re-solved under the held pose's pelvis, centred over where the feet now are.
void StepController::stance_targets(const Ragdoll& r, PoseTarget& target) const {
  const data::WorldPose pose = r.joint_pose();
  const Vector3d la = pose.position[legs_[0][2]], ra = pose.position[legs_[1][2]];
  const Vector3d mid = 0.5 * (la + ra);
  const Quaterniond yaw = heading_of(pose.orientation[0]);
  LocalPose lp = local_pose_of(sk_, pose);
  lp.root_position = Vector3d(mid.x(), ankle_height_, mid.z()) + yaw * stance_offset_;
  lp.rotation[0] = (yaw * stance_tilt_).normalized();
  const data::WorldPose placed = forward_kinematics(sk_, lp);
  for (int leg = 0; leg < 2; ++leg) {
    Vector3d a = leg == 0 ? la : ra;
    a.y() = ankle_height_;
    leg_ik(placed, leg, a, lp);
    write_leg(lp, nullptr, 0, leg, target);
  }
}

StepState StepController::update(const Ragdoll& r, const BalanceReference& ref, bool moving, double t, PoseTarget& target,
                                 std::vector<double>& gain_scale) {
  gain_scale.assign(character_->size(), 1.0);
  if (!o_.enabled) return state_;
  if (!have_ankle_height_) {
    // A moving clip's flat-foot ankle height: the lower ankle when the controller first runs.
    const data::WorldPose pose = r.joint_pose();
    ankle_height_ = std::min(pose.position[legs_[0][2]].y(), pose.position[legs_[1][2]].y());
    have_ankle_height_ = true;
  }
  if (state_.swinging) {
    const double s = (t - lift_t_) / std::max(o_.swing_time_s, 1e-3);
    // Touchdown: the foot down late in its swing or at its target (a foot brushing the ground on the
    // way is not a landing: the spring carries it on), or the swing long overdue.
    const Vector3d A = r.joint_pose().position[legs_[swing_][2]];
    const bool at_target = (ground(A) - ground(state_.target)).norm() < 0.03;
    if ((foot_down(r, ankle_links_[swing_]) && (s >= o_.touchdown_after || at_target)) || s > 1.5) {
      StepRecord rec;
      rec.lift_off_s = lift_t_;
      rec.touchdown_s = t;
      rec.ankle = legs_[swing_][2];
      rec.target = state_.target;
      rec.landed = r.joint_pose().position[legs_[swing_][2]];
      rec.stance = r.joint_pose().position[legs_[1 - swing_][2]];
      rec.left_axis = lift_left_;
      rec.left_ankle = legs_[0][2];
      steps_.push_back(rec);
      state_.swinging = false;
      state_.swing_ankle = -1;
      land_t_ = t;
      stepped_ = true;
    } else {
      swing_targets(r, t, target, gain_scale);
      return state_;
    }
  }
  const bool held_stance = !moving && have_stance_ && stepped_;
  if (held_stance) stance_targets(r, target);
  if (state_.active && t - land_t_ < o_.double_support_s) return state_;  // the pause after a touchdown
  const SupportState sup = support_state(r);
  if (state_.gave_up || !should_step(r, sup, ref, moving)) {
    state_.active = false;  // captured (or never needed a step)
    return state_;
  }
  if (static_cast<int>(steps_.size()) >= o_.max_steps) {
    state_.active = false;
    state_.gave_up = true;
    return state_;
  }
  const int swing = choose_swing(r, sup);
  bool reachable = true;
  foot_centre_offset_ = foot_centre(r, ankle_links_[swing]) - ground(r.joint_pose().position[legs_[swing][2]]);
  plan_target(r, swing, o_.swing_time_s, &reachable);
  if (!reachable) {
    state_.active = false;
    state_.gave_up = true;
    return state_;
  }
  start_swing(r, swing, t);
  swing_targets(r, t, target, gain_scale);
  return state_;
}

}  // namespace posebench::pipeline
