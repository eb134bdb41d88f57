#include "bench/pipeline/targets.h"

#include <algorithm>
#include <cmath>

namespace posebench::pipeline {

namespace dm = data::deepmimic;
using Eigen::Quaterniond;
using Eigen::Vector3d;

PoseTarget clip_target(const TransitionContext& ctx, const ClipPlayer& player, double t) {
  PoseTarget target = pose_target(ctx, player, player.local_pose(t));
  if (!ctx.config.target_velocity) return target;
  const double h = 0.5 * player.clip().frame_time;
  const double ta = std::max(0.0, t - h), tb = t + h;
  const PoseTarget a = pose_target(ctx, player, player.local_pose(ta)), b = pose_target(ctx, player, player.local_pose(tb));
  target.velocity.assign(ctx.character.size(), Vector3d::Zero());
  for (int j = 1; j < ctx.character.size(); ++j) {
    if (ctx.character.joints[j].type == dm::JointType::Revolute) {
      target.velocity[j].z() = std::remainder(b.state.angle[j] - a.state.angle[j], 2 * M_PI) / (tb - ta);
    } else if (ctx.character.joints[j].type == dm::JointType::Spherical) {
      Quaterniond d = b.state.rotation[j] * a.state.rotation[j].conjugate();
      if (d.w() < 0) d.coeffs() = -d.coeffs();
      const Eigen::AngleAxisd aa(d.normalized());
      target.velocity[j] = aa.axis() * aa.angle() / (tb - ta);
    }
  }
  return target;
}

PoseTarget pose_target(const TransitionContext& ctx, const ClipPlayer& player, const LocalPose& lp) {
  PoseTarget target;
  target.state = dm::joint_state(player.clip(), 0, ctx.character);
  for (int j = 1; j < ctx.character.size(); ++j) {
    target.state.rotation[j] = (ctx.character.joints[j].attach_rotation.conjugate() * lp.rotation[j]).normalized();
    const Quaterniond& q = target.state.rotation[j];
    target.state.angle[j] = 2.0 * std::atan2(q.z(), q.w());
    if (target.state.angle[j] > M_PI) target.state.angle[j] -= 2 * M_PI;
  }
  return target;
}

HeldPose held_pose(const TransitionContext& ctx, const ClipPlayer& player, double t) {
  // At t = duration a "wrap" clip is already in its next cycle, whose frame 0 equals the last frame
  // only for truly cyclic clips (jump is marked wrap but is not); a held end means the last frame.
  LocalPose lp = player.local_pose(std::min(t, std::nextafter(player.duration(), 0.0)));
  const data::Skeleton& sk = player.clip().skeleton;
  data::WorldPose w = forward_kinematics(sk, lp);
  for (const char* name : {"left_ankle", "right_ankle"}) {
    const int j = ctx.character.find(name);
    if (j <= 0) continue;
    const Vector3d f = w.orientation[j] * Vector3d::UnitX();
    const Quaterniond level(Eigen::AngleAxisd(std::atan2(-f.z(), f.x()), Vector3d::UnitY()));
    lp.rotation[j] = (w.orientation[ctx.character.joints[j].parent].conjugate() * level).normalized();
  }
  w = forward_kinematics(sk, lp);
  Ragdoll probe(ctx.character, ctx.config.ragdoll);
  probe.set_link_states(probe.states_from_poses(w, nullptr, nullptr, 0));
  lp.root_position.y() += 0.001 - probe.lowest_point();
  return {forward_kinematics(sk, lp), pose_target(ctx, player, lp)};
}

PoseTarget current_target(const TransitionContext& ctx, const Ragdoll& r, const ClipPlayer& player) {
  PoseTarget target;
  target.state = dm::joint_state(player.clip(), 0, ctx.character);
  for (int j = 1; j < ctx.character.size(); ++j) {
    target.state.rotation[j] = r.local_rotation(j);
    target.state.angle[j] = ctx.character.joints[j].type == dm::JointType::Revolute ? r.hinge_angle(j) : 0.0;
  }
  return target;
}

}  // namespace posebench::pipeline
