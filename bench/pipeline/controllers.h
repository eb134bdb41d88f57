// The seed talk's controllers for the ragdoll (ragdoll.h): PD joint control with inertia-scaled gains,
// standing balance, the fall reaction, the settle controller and Zordan et al.'s docking forces.
//
// PD: τ = I_eff · (k_s·e − k_d·ω_rel) (I_eff the tensor for 3-DOF joints, see EffectiveInertia), e = θ_des − θ for hinges, the rotation vector of
//   q_des·q⁻¹ (shortest way, parent frame, mapped to world) for 3-DOF joints, ω_rel the child's angular
//   velocity relative to the parent. One (k_s, k_d) pair for the whole body, scaled per joint by the
//   effective inertia I_eff of the chain of bodies the joint moves (Zordan & Hodgins 2002), so k_s is a
//   squared natural frequency (1/s²) and k_d a rate (1/s). Torques are clamped per joint-frame axis to
//   the character's TorqueLim.
// Effective inertia (EffectiveInertia): in the character's rest pose (all joint rotations identity),
//   the composite inertia tensor about the joint's position of every body outboard of it,
//   I = Σ_i [ I_cm,i + m_i (|r_i|² 𝟙 − r_i r_iᵀ) ], r_i = body centre of mass − joint position; the scalar
//   is ⅓·trace(I) for a 3-DOF joint and a·I·a (a = hinge axis) for a hinge. A leg joint whose foot is on
//   the ground moves the rest of the body instead (the chain is then rooted at the foot), so the
//   "inboard" value (every body NOT outboard of the joint, about the joint) is used for stance legs,
//   shared between the stance feet.
// Stability: an explicit damper c = k_d·I_eff is unstable when c·dt exceeds about twice the inertia of
//   the mode it acts on, and the lightest mode (the two adjacent links moving against each other) can
//   be far lighter than I_eff. Each joint's torque is therefore multiplied by
//   1 / (1 + dt·c/I_adj + dt²·k/I_adj) (the scalar form of Tan et al.'s stable PD), I_adj = the
//   adjacent links' reduced inertia; this leaves well-conditioned joints almost unchanged.
// Units: SI throughout (N·m, rad, s, kg·m²). Threads: controllers hold no shared state; one per ragdoll.
#pragma once

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "bench/pipeline/ragdoll.h"
#include "datasets_tools/deepmimic.h"

namespace posebench::pipeline {

struct EffectiveInertia {
  std::vector<double> outboard;  ///< per character joint, kg·m² (0 for the root and fixed joints)
  std::vector<double> inboard;   ///< per character joint, kg·m²
  /// The full composite tensors (rest pose, about the joint, in the joint's own frame). 3-DOF joints
  /// scale their gains by these rather than the scalar: a limb's twist about its long axis has a tiny
  /// inertia, and a scalar gain that suits its swing makes the explicit damper unstable in twist.
  std::vector<Eigen::Matrix3d> outboard_tensor;
  std::vector<Eigen::Matrix3d> inboard_tensor;
  /// Reduced inertia of the two links the joint directly connects (smallest principal values, about
  /// the joint): the lightest mode a joint's torque excites. Used to keep the explicit PD stable.
  std::vector<double> adjacent;
};

/// Effective inertias of every joint in the rest pose (see the file comment). Pure function of the
/// character's bodies; `ragdoll` supplies the merged link masses and inertias.
EffectiveInertia effective_inertia(const Ragdoll& ragdoll);

/// Target joint angles: deepmimic::JointState layout (rotation per joint for 3-DOF joints, angle per
/// joint for hinges; root ignored). Optional desired relative angular velocity per joint (world axes).
struct PoseTarget {
  data::deepmimic::JointState state;
  std::vector<Eigen::Vector3d> velocity;  ///< empty: zero
};

struct PdGains {
  double ks = 900.0;  ///< 1/s², natural frequency 30 rad/s for a single body
  double kd = 60.0;   ///< 1/s, critical damping for that frequency
  double stance_fraction = 0.05; ///< stance legs use this fraction of the inboard inertia (0: outboard; tuned: 0.03 and 0.1 fall)
};

/// Per-step PD joint control. Applies torques through Ragdoll::add_joint_torque.
class PdController {
 public:
  PdController(const Ragdoll& ragdoll, PdGains gains = {});
  const EffectiveInertia& inertia() const { return inertia_; }
  const PdGains& gains() const { return gains_; }

  /// Drives every actuated joint toward `target`. `scale` multiplies both gains per character joint
  /// (empty: 1). Stance legs (foot link touching the ground) use the inboard inertia. Returns the
  /// sum of |τ| applied (N·m), for diagnostics.
  double apply(Ragdoll& ragdoll, const PoseTarget& target, const std::vector<double>& scale = {}) const;

  /// Torque (world) this controller would apply at `joint` for `target` and gain `scale`, clamped.
  Eigen::Vector3d joint_torque(const Ragdoll& ragdoll, int joint, const PoseTarget& target, double scale,
                               bool stance, int stance_feet) const;

  /// Character joints of the leg ending at `ankle` (hip, knee, ankle indices); used for stance logic.
  const std::vector<int>& leg_of(int joint) const { return leg_[joint]; }
  int left_ankle() const { return l_ankle_; }
  int right_ankle() const { return r_ankle_; }

 private:
  PdGains gains_;
  EffectiveInertia inertia_;
  std::vector<std::vector<int>> leg_;  // per joint: {ankle} if it belongs to that leg, else empty
  int l_ankle_ = -1, r_ankle_ = -1;
};

/// Whether a foot link is on the ground: its lowest box corner within 2 cm of it.
bool foot_down(const Ragdoll& ragdoll, int link);

/// The feet's support polygon on the ground (convex hull of the foot boxes' corners of the feet
/// that are down (foot_down)) and the centre of mass relative to it.
struct SupportState {
  int feet_down = 0;
  std::vector<Eigen::Vector2d> polygon;  ///< (x, z), counter-clockwise; empty when no foot is down
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  Eigen::Vector2d com = Eigen::Vector2d::Zero();
  double com_outside = 0.0;  ///< m the COM's ground projection lies outside the polygon (0 inside)
};
SupportState support_state(const Ragdoll& ragdoll);

/// Standing balance (seed talk; Mandel 2004): a virtual force on the centre of mass toward the
/// support polygon's centre, F = k_r·(x_des − x_com) − b_r·ẋ_com (ground plane), realised by the stance
/// ankles as M = F × X(hip→ankle) (the torque about the ankle that a force F at the hip produces),
/// shared between the stance feet.
struct BalanceGains {
  double kr = 16.0;  ///< 1/s² per kg of body mass (natural frequency 4 rad/s)
  double br = 8.0;   ///< 1/s per kg
};
/// Applies the balance torques; returns the force F (world, N; y = 0). No foot down: does nothing.
Eigen::Vector3d apply_balance(Ragdoll& ragdoll, const PdController& pd, const BalanceGains& gains = {});

/// Fall reaction (seed talk): lowered gains for the body, and the arms on the side the body falls
/// toward reach for the predicted landing points of their shoulders (ballistic prediction from the
/// shoulder's position and velocity). Modifies `target` (arm joints) and returns per-joint gain scales.
struct FallOptions {
  double body_scale = 0.3;  ///< gain scale for every joint but the reaching arms
  double arm_scale = 0.3;
  double elbow_bend = 0.3;  ///< radians, slightly bent reaching arms
};
struct FallReaction {
  std::vector<double> scale;  ///< per character joint
  bool left_arm = false, right_arm = false;
  Eigen::Vector3d left_landing = Eigen::Vector3d::Zero(), right_landing = Eigen::Vector3d::Zero();
};
FallReaction fall_reaction(const Ragdoll& ragdoll, PoseTarget& target, const FallOptions& options = {});

/// Docking (Zordan et al. 2004): external springs pulling every link's centre of mass toward the same
/// link in a target pose, F = −k_f·X_err − b_f·V_body, k_f and b_f per kg of link mass.
struct DockingGains {
  double kf = 100.0;  ///< 1/s²
  double bf = 20.0;   ///< 1/s
};
void apply_docking(Ragdoll& ragdoll, const std::vector<LinkState>& target, const DockingGains& gains = {});

}  // namespace posebench::pipeline
