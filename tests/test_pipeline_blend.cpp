// The offset blend with velocity (settle_blend.h: OffsetDecay, inertialization) on hand-made poses: it
// starts at the ragdoll's pose and leaves it at the ragdoll's velocity (root and joint rotations), ends
// on the clip exactly, and moves smoothly in between; the link-state rewind it takes the velocity from
// (states_one_frame_before) undoes a step of constant velocity.
#include <gtest/gtest.h>

#include <cmath>

#include "bench/pipeline/settle_blend.h"

using namespace posebench;
using namespace posebench::pipeline;
using Eigen::AngleAxisd;
using Eigen::Quaterniond;
using Eigen::Vector3d;

namespace {

constexpr double kH = 1.0 / 60.0;  // s per frame
constexpr int kFrames = 18;        // a 0.3 s blend

// Two joints: a root moving at `v` (m/s) and turning about y at `w` (rad/s), and a child bent about z
// at rate `wz` (rad/s), at time t (s) from `start` offsets.
LocalPose pose(double t, const Vector3d& p0, const Vector3d& v, double yaw0, double w, double bend0, double wz) {
  LocalPose p;
  p.root_position = p0 + t * v;
  p.rotation = {Quaterniond(AngleAxisd(yaw0 + w * t, Vector3d::UnitY())), Quaterniond(AngleAxisd(bend0 + wz * t, Vector3d::UnitZ()))};
  return p;
}

double angle_between(const Quaterniond& a, const Quaterniond& b) { return a.angularDistance(b); }

// The ragdoll: at (0.3, 0.9, 0.1), moving at (1.5, 0, −0.4) m/s, yawed 0.4 rad and turning at 2 rad/s,
// its child bent 0.6 rad and unbending at −3 rad/s. The clip: at the origin, walking at 1 m/s along x,
// no turn, child bent 0.2 rad and bending at 1 rad/s.
struct HandBack {
  LocalPose sim = pose(0, {0.3, 0.9, 0.1}, {1.5, 0, -0.4}, 0.4, 2.0, 0.6, -3.0);
  LocalPose sim_before = pose(-kH, {0.3, 0.9, 0.1}, {1.5, 0, -0.4}, 0.4, 2.0, 0.6, -3.0);
  LocalPose clip(double t) const { return pose(t, {0, 0.9, 0}, {1.0, 0, 0}, 0.0, 0.0, 0.2, 1.0); }
  OffsetDecay decay{sim, sim_before, clip(0), clip(kH), kH, kFrames};
  LocalPose shown(int k) const { return decay.shown(clip(k * kH), k); }
};

}  // namespace

TEST(PipelineBlend, StartsAtTheRagdollAndEndsOnTheClip) {
  const HandBack s;
  const LocalPose first = s.shown(0), final = s.shown(kFrames);
  EXPECT_LT((first.root_position - s.sim.root_position).norm(), 1e-12);
  EXPECT_LT((final.root_position - s.clip(kFrames * kH).root_position).norm(), 1e-12);
  for (int j = 0; j < 2; ++j) {
    EXPECT_LT(angle_between(first.rotation[j], s.sim.rotation[j]), 1e-9) << j;
    EXPECT_LT(angle_between(final.rotation[j], s.clip(kFrames * kH).rotation[j]), 1e-9) << j;
  }
}

TEST(PipelineBlend, LeavesTheHandBackAtTheRagdollsVelocity) {
  const HandBack s;
  // The first frame's step is the ragdoll's own step (to the blend's curvature, O(1/frames²)), where
  // decaying the offset alone steps with the clip: 0.54 m/s off in the root, 2 and 4 rad/s in the joints.
  const LocalPose f1 = s.shown(1);
  const Vector3d v_shown = (f1.root_position - s.sim.root_position) / kH;
  const Vector3d v_sim = (s.sim.root_position - s.sim_before.root_position) / kH;
  EXPECT_LT((v_shown - v_sim).norm(), 0.05) << v_shown.transpose();
  const double w_yaw = angle_between(f1.rotation[0], s.sim.rotation[0]) / kH;
  const double w_bend = angle_between(f1.rotation[1], s.sim.rotation[1]) / kH;
  EXPECT_NEAR(w_yaw, 2.0, 0.1);
  EXPECT_NEAR(w_bend, 3.0, 0.15);
}

TEST(PipelineBlend, MovesWithoutAJumpInBetween) {
  const HandBack s;
  // While an offset of 0.32 m and 0.64 m/s decays in 0.3 s, the frame-to-frame velocity changes stay
  // under the viewer score's 0.5 m/s (decaying the offset alone jumps 0.64 m/s at the first frame), and
  // the blend's last step joins the clip's velocity.
  double worst = 0;
  for (int k = 0; k + 2 <= kFrames + 4; ++k) {
    const Vector3d a = (s.shown(k + 1).root_position - s.shown(k).root_position) / kH;
    const Vector3d b = (s.shown(k + 2).root_position - s.shown(k + 1).root_position) / kH;
    worst = std::max(worst, (b - a).norm());
  }
  EXPECT_LT(worst, 0.5) << worst;
  const Vector3d v_end = (s.shown(kFrames + 1).root_position - s.shown(kFrames).root_position) / kH;
  EXPECT_LT((v_end - Vector3d(1.0, 0, 0)).norm(), 1e-9);
}

TEST(PipelineBlend, RewindingLinkStatesUndoesAStepOfConstantVelocity) {
  LinkState now;
  now.position = {1.0, 0.8, -0.2};
  now.orientation = Quaterniond(AngleAxisd(0.7, Vector3d(1, 2, 3).normalized()));
  now.linear_velocity = {2.0, -1.0, 0.5};
  now.angular_velocity = {0.0, 6.0, -2.0};
  const LinkState before = states_one_frame_before({now}, kH)[0];
  EXPECT_LT((before.position + kH * now.linear_velocity - now.position).norm(), 1e-12);
  // Turning at ω (world axes) for one frame brings the earlier orientation back to now's.
  const double a = now.angular_velocity.norm() * kH;
  const Quaterniond turned = Quaterniond(AngleAxisd(a, now.angular_velocity.normalized())) * before.orientation;
  EXPECT_LT(angle_between(turned, now.orientation), 1e-12);
  EXPECT_GT(angle_between(before.orientation, now.orientation), 0.5 * a);
}
