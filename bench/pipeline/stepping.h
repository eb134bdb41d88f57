// Capture-point stepping: the balance layer's third strategy, after the ankles and the hips (controllers.h).
//
// When a push carries the capture point (x_cp = x_com + v_com/ω₀) out of the support polygon and the
// ankle and hip strategies cannot bring it back, the character steps: one foot is unloaded, lifted and
// placed where the capture point will be when it lands, so that the new support polygon contains it
// (Pratt et al. 2006, "Capture point: a step toward humanoid push recovery"). Up to max_steps steps, each
// decided and taken at once (a step waited for in the gait cycle lands after the fall has completed).
//
// The rule that decides between a step and a fall (docs/transitions.md, "Stepping"):
//   trigger: the capture point is more than trigger_margin_m outside the support polygon, farther than
//            trigger_deviation_m (moving clips: moving_trigger_deviation_m) from the reference's own
//            capture point, and the body is upright (the balance's tilt and sink tests pass);
//   step:    the landing target lies within fall_reach_m of the stance ankle (horizontally; the step is
//            clamped to max_reach_m: a shorter step still slows the body for the next);
//   fall:    otherwise, or after max_steps steps: the balance's capture-point test then runs as without
//            stepping, and the fall controller takes over once it has held for capture_point_persist_s.
// The landing target is the capture point predicted at touchdown by the linear inverted pendulum about
// the stance foot's centre of pressure, x_cp(T) = p + (x_cp − p)·e^{ω₀·T}, moved by target_offset_m along
// the step (negative: back toward the stance foot), clamped to the reach and to a lateral distance of
// at least min_width_m from the stance ankle on the swing foot's own side (the legs never cross).
// Re-planned every control step for the first replan_until of the swing, then held so the foot can
// settle onto it.
//
// The swing: the swing ankle follows a planned path from lift-off to the target (ground-plane smoothstep,
// a sine-shaped lift of lift_m), its joint targets solved by two-bone IK on the ragdoll's current pose
// (foot kept level with its heading) and tracked by the implicit PD with the path's own joint rates as
// the desired velocities, and a virtual spring on the ankle toward the path (its force realised as the
// swing leg's joint torques, Jacobian transpose: the PD alone lags a 0.3 s swing by kd/kp). The swing foot is taken out of the support polygon and the balance's stance
// torques (apply_balance's `swing_ankle`), so the stance leg alone carries the body and holds the pelvis.
// Touchdown: the swing foot down from touchdown_after of its swing on or within 3 cm of its target, or
// swing_time_s × 1.5 after lift-off. After a
// double-support pause of double_support_s the capture point is judged again: inside (by the margin),
// the stepping ends; outside, the next step starts with the foot the rule picks.
// After steps, an idle (held) reference keeps both feet where they landed: the legs' targets are the IK
// solution that puts the held pose's pelvis over the new feet (the held pose's pelvis height and
// orientation, centred between the feet as the held pose's is). A moving clip's legs return to the clip.
//
// Units: SI (m, s); ground plane (x, z), y up. Threads: one controller per ragdoll; not thread-safe.
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <vector>

#include "bench/pipeline/controllers.h"
#include "bench/pipeline/playback.h"

namespace posebench::pipeline {

struct SteppingOptions {
  bool enabled = true;
  double trigger_margin_m = 0.03;           ///< capture point this far outside the support polygon ...
  double trigger_deviation_m = 0.10;        ///< ... and this far from the reference's (idle) ...
  double moving_trigger_deviation_m = 0.80; ///< ... or from a moving clip's, whose own routinely leaves it
  double max_reach_m = 0.75;                ///< m, stance ankle to landing target, ground plane (clamped to it)
  double fall_reach_m = 1.20;               ///< m: a target farther than this at the trigger is a fall, not a step
  double min_width_m = 0.14;                ///< m, lateral distance kept between the ankles
  double target_offset_m = 0.0;             ///< m along the step beyond the predicted capture point
  double swing_time_s = 0.22;
  double lift_m = 0.07;                     ///< m, the swing ankle's lift at mid-swing
  double double_support_s = 0.12;           ///< s on both feet before the capture point is judged again
  int max_steps = 3;
  double swing_gain_scale = 1.5;            ///< PD gain scale on the swing leg's joints while it swings
  /// The swing foot's virtual spring (1/s², 1/s per kg of the swing leg): a force pulling the ankle onto
  /// its planned path, realised as the swing leg's joint torques (Jacobian transpose), beside the PD.
  double foot_kp = 1200.0, foot_kd = 70.0;
  double foot_force_cap = 6.0;              ///< × the swing leg's weight: the spring's largest force
  double touchdown_after = 0.95;            ///< fraction of the swing from which a foot down is a touchdown
  double replan_until = 0.6;                ///< fraction of the swing after which the landing target is held
};

/// What the controller is doing this control step.
struct StepState {
  bool active = false;   ///< a step sequence is under way (swinging, or the pause between steps)
  bool swinging = false;
  int swing_ankle = -1;  ///< character joint of the swinging foot's ankle (-1: none)
  Eigen::Vector3d target = Eigen::Vector3d::Constant(NAN);  ///< planned ankle landing point (world, m)
  bool gave_up = false;  ///< the capture point needs a step no leg can take (or max_steps were taken)
};

/// One landed step, for records and tests.
struct StepRecord {
  double lift_off_s = 0, touchdown_s = 0;  ///< controller time (s since its first update)
  int ankle = -1;       ///< the swing foot's ankle (character joint)
  int left_ankle = -1;  ///< the character's left ankle joint (which side `ankle` is)
  Eigen::Vector3d target = Eigen::Vector3d::Zero();  ///< the plan at touchdown (world ankle, m)
  Eigen::Vector3d landed = Eigen::Vector3d::Zero();  ///< the ankle at touchdown (world, m)
  Eigen::Vector3d stance = Eigen::Vector3d::Zero();  ///< the stance ankle at touchdown (world, m)
  /// The hips' left axis at lift-off (ground plane, unit): the swing foot's side of the stance foot.
  Eigen::Vector3d left_axis = Eigen::Vector3d::UnitZ();
  double error_m() const;  ///< ground-plane distance between the two
  /// How far the landed ankle lies on its own side of the stance ankle across left_axis (m; < 0: crossed).
  double width_m() const;
};

class StepController {
 public:
  /// `skeleton` is the character's Clip skeleton (Character::skeleton()); copied.
  StepController(const Ragdoll& ragdoll, const data::Skeleton& skeleton, SteppingOptions options);

  /// Once per control step, before apply_balance: decides whether to step and, while stepping,
  /// replaces the legs' targets in `target` (and their desired velocities) and fills `gain_scale`
  /// (per character joint; resized and set to 1 where untouched) for PdController::apply. `moving`:
  /// the reference is a playing clip (false: an idle pose held still, whose legs are re-solved over the
  /// new feet after steps, from set_stance's pelvis). `t`: seconds since the impact.
  StepState update(const Ragdoll& ragdoll, const BalanceReference& ref, bool moving, double t, PoseTarget& target,
                   std::vector<double>& gain_scale);

  /// Where an idle pose's pelvis sits over its feet: set once from the held pose (ragdoll placed on it).
  void set_stance(const Ragdoll& placed_on_held_pose);

  int steps() const { return static_cast<int>(steps_.size()) + (state_.swinging ? 1 : 0); }
  const std::vector<StepRecord>& landed() const { return steps_; }
  double first_step_s() const { return first_lift_off_; }  ///< NaN: no step
  const StepState& state() const { return state_; }
  const SteppingOptions& options() const { return o_; }

 private:
  bool should_step(const Ragdoll& r, const SupportState& sup, const BalanceReference& ref, bool moving) const;
  int choose_swing(const Ragdoll& r, const SupportState& sup) const;
  Eigen::Vector3d plan_target(const Ragdoll& r, int swing, double remaining, bool* reachable) const;
  void start_swing(const Ragdoll& r, int swing, double t);
  void swing_targets(const Ragdoll& r, double t, PoseTarget& target, std::vector<double>& gain_scale);
  void stance_targets(const Ragdoll& r, PoseTarget& target) const;
  void leg_ik(const data::WorldPose& pose, int leg, const Eigen::Vector3d& ankle, LocalPose& lp) const;
  void write_leg(const LocalPose& lp, const LocalPose* ahead, double dt, int leg, PoseTarget& target) const;

  SteppingOptions o_;
  data::Skeleton sk_;
  const data::deepmimic::Character* character_;
  std::array<std::array<int, 3>, 2> legs_{};  // (hip, knee, ankle) per side: 0 left, 1 right
  std::array<int, 2> ankle_links_{};
  std::array<double, 2> reach_{};
  std::array<double, 2> leg_mass_{};  // kg: thigh, shin and foot links
  std::array<Eigen::Vector3d, 2> knee_flex_{};
  double ankle_height_ = 0.08;  // ankle above the ground with the foot flat (set from the feet at start)
  bool have_ankle_height_ = false;
  // The held pose's pelvis relative to its feet: height, offset from the ankles' midpoint (pelvis frame),
  // and its tilt (orientation without heading).
  bool have_stance_ = false;
  Eigen::Vector3d stance_offset_ = Eigen::Vector3d::Zero();
  Eigen::Quaterniond stance_tilt_ = Eigen::Quaterniond::Identity();
  bool stepped_ = false;  // the feet have moved: an idle reference's legs are re-solved over them

  StepState state_;
  int swing_ = -1;  // 0 left, 1 right
  double lift_t_ = 0, land_t_ = -1;
  Eigen::Vector3d lift_from_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d lift_left_ = Eigen::Vector3d::UnitZ();
  Eigen::Vector2d foot_centre_offset_ = Eigen::Vector2d::Zero();  // foot box centre − ankle, ground plane
  std::vector<StepRecord> steps_;
  double first_lift_off_ = NAN;
};

}  // namespace posebench::pipeline
