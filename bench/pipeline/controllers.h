// The seed talk's controllers for the ragdoll (ragdoll.h): PD joint control with inertia-scaled gains,
// standing balance, the fall reaction, the settle controller's pose tracking and Zordan et al.'s docking
// and root-assistance forces.
//
// PD (PdController): implicit ("stable") PD through ODE's joint motors (Ragdoll::drive_joint), so that
//   τ = kp·(e − h·ω_next) + kd·(ω_des − ω_next) + τ_ff is evaluated at the END of the step: stable for any
//   gain at 600 Hz, where explicit PD at DeepMimic's gains diverges (Tan, Liu & Turk 2011; ODE manual,
//   "Soft constraint and constraint force mixing"). e = θ_des − θ for hinges, the rotation vector of
//   q_des·q⁻¹ (parent frame, mapped to world) for 3-DOF joints; ω the child's angular velocity relative
//   to its parent. Per-joint (kp, kd) start from DeepMimic's humanoid3d_ctrl.txt (N·m/rad, N·m·s/rad)
//   and are multiplied by the seed's inertia scaling: the outboard chain's current inertia about the
//   joint divided by its rest-pose value (Zordan & Hodgins 2002), clamped, so a folded limb is driven
//   more softly than a stretched one. No gain depends on foot contact, so contact changes cause no
//   gain jumps. Motor force limit = the character's TorqueLim per joint-frame axis.
// Balance (BalanceController): capture-point feedback (x_cp = x_com + v_com/ω₀, ω₀ = √(g/h_com)) realised
//   as a virtual force on the centre of mass through the stance legs' joints (Jacobian transpose: ankle
//   strategy at the ankles, hip strategy at the hips), the ankle part limited by the foot's
//   centre-of-pressure range; the pelvis's world orientation held through the stance hip(s)
//   (SIMBICON); the COM target taken from the reference pose itself (its COM relative to its feet), so
//   pose and COM targets agree. Loss of balance = the capture point leaving the support polygon (by a
//   margin) while deviating from the reference's own capture point, or the torso tilting or sinking well
//   past the reference's: normal gait, whose capture point routinely leaves the polygon, is not a fall.
// Units: SI throughout (N, N·m, rad, s, kg·m²). Threads: controllers hold no shared state; one per ragdoll.
#pragma once

#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "bench/pipeline/ragdoll.h"
#include "datasets_tools/deepmimic.h"

namespace posebench::pipeline {

struct EffectiveInertia {
  std::vector<double> outboard;  ///< per character joint, kg·m² (0 for the root and fixed joints)
  std::vector<double> inboard;   ///< per character joint, kg·m²
};

/// Effective inertias of every joint in the rest pose: the composite inertia about the joint position
/// of every body outboard of it (I = Σ I_cm + m(|r|²𝟙 − r rᵀ)); ⅓·trace for a 3-DOF joint, a·I·a for a
/// hinge about a; "inboard" sums the bodies that are NOT outboard. Pure function of the character.
EffectiveInertia effective_inertia(const Ragdoll& ragdoll);
/// The same outboard value for joint j in the ragdoll's current pose.
double outboard_inertia_now(const Ragdoll& ragdoll, int joint);

/// Target joint angles: deepmimic::JointState layout (rotation per joint for 3-DOF joints, angle per
/// joint for hinges; root ignored), optional desired relative angular velocities and feed-forward
/// joint torques (per character joint; empty: zero).
struct PoseTarget {
  data::deepmimic::JointState state;
  /// rad/s, in the joint's parent frame (the frame JointState::rotation acts in; a hinge's is about its
  /// z axis): the rate of the target itself, so the PD's damping tracks a moving target instead of
  /// resisting all motion (zero ω_des makes every joint lag a moving target by about kd / kp).
  std::vector<Eigen::Vector3d> velocity;
  std::vector<Eigen::Vector3d> torque;    ///< N·m, world axes, on the child (−torque on the parent)
};

/// kp (N·m/rad) and kd (N·m·s/rad) of one joint.
struct JointGains {
  double kp = 0, kd = 0;
};
/// DeepMimic's humanoid3d PD gains (humanoid3d_ctrl.txt) per character joint, by joint name; 0 for the
/// root, fixed and unknown joints. Read from `ctrl_path` when it is given (errors name the file).
std::vector<JointGains> deepmimic_gains(const data::deepmimic::Character& character, const std::string& ctrl_path = "");

struct PdGains {
  double scale = 1.0;             ///< multiplies every joint's kp and kd
  bool inertia_scaling = true;    ///< multiply by current / rest-pose outboard inertia
  double inertia_scale_min = 0.5, inertia_scale_max = 2.0;
};

/// Per-step implicit PD joint control through Ragdoll::drive_joint.
class PdController {
 public:
  /// `gains` empty: deepmimic_gains(character).
  PdController(const Ragdoll& ragdoll, PdGains options = {}, std::vector<JointGains> gains = {});
  const EffectiveInertia& inertia() const { return inertia_; }
  const PdGains& options() const { return options_; }
  /// The gains joint j is driven with now (options.scale and inertia scaling applied, `scale` not).
  JointGains gains_now(const Ragdoll& ragdoll, int joint) const;

  /// Drives every actuated joint toward `target` for the next step. `scale` multiplies both gains per
  /// character joint (empty: 1; <= 0: the joint is left passive).
  void apply(Ragdoll& ragdoll, const PoseTarget& target, const std::vector<double>& scale = {}) const;

  int left_ankle() const { return l_ankle_; }
  int right_ankle() const { return r_ankle_; }
  int left_hip() const { return l_hip_; }
  int right_hip() const { return r_hip_; }

 private:
  JointGains gains_with(int joint, double inertia_now) const;
  PdGains options_;
  std::vector<JointGains> gains_;
  EffectiveInertia inertia_;
  int l_ankle_ = -1, r_ankle_ = -1, l_hip_ = -1, r_hip_ = -1;
};

/// Whether a foot link is on the ground: its lowest box corner within 2 cm of it.
bool foot_down(const Ragdoll& ragdoll, int link);

/// The feet's support polygon on the ground (convex hull of the foot boxes' corners of the feet that
/// are down (foot_down)) and the centre of mass and capture point relative to it.
struct SupportState {
  int feet_down = 0;
  bool left_down = false, right_down = false;
  std::vector<Eigen::Vector2d> polygon;  ///< (x, z), counter-clockwise; empty when no foot is down
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  Eigen::Vector2d com = Eigen::Vector2d::Zero();
  Eigen::Vector2d capture_point = Eigen::Vector2d::Zero();  ///< x_com + v_com / ω₀, ground plane
  double com_outside = 0.0;  ///< m the COM's ground projection lies outside the polygon (0 inside)
  double cp_outside = 0.0;   ///< m the capture point lies outside the polygon (0 inside; +inf: no foot down)
};
/// `swing_ankle` (a character joint, -1: none): that foot is in a step's swing and does not count as down.
SupportState support_state(const Ragdoll& ragdoll, int swing_ankle = -1);
/// Capture point of a COM at `com` moving at `velocity` (m, m/s): ground-plane (x, z).
Eigen::Vector2d capture_point(const Eigen::Vector3d& com, const Eigen::Vector3d& velocity, double gravity = 9.81);

/// What balance aims for, from the reference (mocap) pose at this instant.
struct BalanceReference {
  Eigen::Quaterniond pelvis = Eigen::Quaterniond::Identity();  ///< world orientation of the root
  Eigen::Vector3d com = Eigen::Vector3d::Zero();          ///< the reference pose's COM (world)
  Eigen::Vector3d com_velocity = Eigen::Vector3d::Zero();
  Eigen::Vector3d left_ankle = Eigen::Vector3d::Zero(), right_ankle = Eigen::Vector3d::Zero();
  double torso_tilt = 0;  ///< rad, the reference chest's tilt from vertical
};
/// The reference quantities of a kinematic pose (world FK of a clip frame) with its velocities.
BalanceReference balance_reference(const Ragdoll& ragdoll, const data::WorldPose& pose,
                                   const data::WorldPose* before, const data::WorldPose* after, double dt);

struct BalanceGains {
  double kp = 10.0;   ///< 1/s² per kg: capture-point error → virtual COM force
  double kd = 2.0;    ///< 1/s per kg: COM velocity error → force
  double max_force_fraction = 0.5;  ///< the virtual force is capped at this × body weight
  double hip_share = 0.5;   ///< part of the virtual force's moment realised at the hips (hip strategy)
  /// Vertical support (virtual model control): the stance legs also carry gravity_comp × the body's
  /// weight plus PD on the COM height toward the reference's, so a loaded stance knee is held by
  /// feed-forward torque instead of by the PD error it would otherwise need.
  double gravity_comp = 1.0;
  double kp_height = 0.0;   ///< 1/s²: COM height error → vertical force per kg
  double kd_height = 0.0;   ///< 1/s: COM vertical velocity error → force per kg
  bool torso_through_stance_hip = true;  ///< SIMBICON: stance hips hold the pelvis's world orientation
  bool capture_point_test = true; ///< judge loss of balance by the capture point (standing poses)
  double cp_margin = 0.03;        ///< m: capture point this far outside the support polygon ...
  double cp_deviation = 0.12;     ///< m: ... and this far from the reference's capture point = lost
  double tilt_margin = 0.6;       ///< rad of chest tilt beyond the reference's = lost
  double sink_margin = 0.25;      ///< m of COM height below the reference's = lost
};

struct BalanceState {
  SupportState support;
  Eigen::Vector2d cp_error = Eigen::Vector2d::Zero();  ///< reference capture point − ours
  Eigen::Vector3d force = Eigen::Vector3d::Zero();     ///< virtual COM force applied (world, N)
  bool lost = false;
  std::string why;  ///< which test declared the loss
};

/// Balance for one step: modifies `target` (stance hip targets, feed-forward torques on the stance
/// legs) before PdController::apply, and judges whether balance is lost. `swing_ankle`: the foot a step
/// is swinging (stepping.h), left out of the support and of the stance torques (-1: none).
BalanceState apply_balance(const Ragdoll& ragdoll, const PdController& pd, const BalanceReference& ref,
                           PoseTarget& target, const BalanceGains& gains = {}, int swing_ankle = -1);

/// Fall reaction (seed talk): lowered gains for the body, and the arms on the side the body falls
/// toward reach for the predicted landing points of their shoulders (ballistic prediction from the
/// shoulder's position and velocity). Modifies `target` (arm joints) and returns per-joint gain scales.
struct FallOptions {
  double body_scale = 0.3;  ///< gain scale for every joint but the reaching arms
  double arm_scale = 0.3;
  double elbow_bend = 0.3;  ///< radians, slightly bent reaching arms
  double protective_blend_s = 0.3;  ///< s to blend the frozen onset pose toward the protective crouch
};
struct FallReaction {
  std::vector<double> scale;  ///< per character joint
  bool left_arm = false, right_arm = false;
  Eigen::Vector3d left_landing = Eigen::Vector3d::Zero(), right_landing = Eigen::Vector3d::Zero();
};
FallReaction fall_reaction(const Ragdoll& ragdoll, PoseTarget& target, const FallOptions& options = {});
/// The protective pose a falling body's targets blend toward: the onset pose with knees and hips
/// flexed and the neck tucked; `u` in [0, 1] the blend.
void protective_pose(const data::deepmimic::Character& character, PoseTarget& target, double u);

/// Docking (Zordan et al. 2004): external springs pulling every link's centre of mass toward the same
/// link in a target pose, F = −k_f·X_err − b_f·V_err, k_f and b_f per kg of link mass. The total
/// (Σ|F| over links) is capped at `max_total_n` (<= 0: no cap; the pipeline's external-force budget,
/// external.h, is the one caller that caps). Returns Σ|F| applied and, through `power`, Σ F·v (W) and
/// through `net`, ΣF (world, N) of the applied forces.
struct DockingGains {
  double kf = 100.0;  ///< 1/s²
  double bf = 20.0;   ///< 1/s
};
double apply_docking(Ragdoll& ragdoll, const std::vector<LinkState>& target, const DockingGains& gains = {},
                     double max_total_n = 0, double* power = nullptr, Eigen::Vector3d* net = nullptr);

}  // namespace posebench::pipeline
