// The ODE ragdoll and its controllers on the real DeepMimic humanoid3d character (tiny/ copy).
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <cstdlib>
#include <random>
#include <string>

#include "datasets_tools/data_dir.h"
#include "bench/pipeline/controllers.h"
#include "bench/pipeline/playback.h"
#include "bench/pipeline/ragdoll.h"
#include "datasets_tools/deepmimic.h"

using namespace posebench;
using namespace posebench::pipeline;
namespace dm = posebench::data::deepmimic;
using Eigen::Quaterniond;
using Eigen::Vector3d;

namespace {

std::string mocap_dir() { return posebench::data::resolve_data_dir(); }
std::string tiny(const std::string& f) { return mocap_dir() + "/tiny/deepmimic/" + f; }

const dm::Character& character() {
  static const dm::Character c = dm::read_character(tiny("character_humanoid3d.txt"));
  return c;
}

// A rest-pose target (every joint rotation identity).
PoseTarget rest_target(const dm::Character& c) {
  PoseTarget t;
  t.state.rotation.assign(c.size(), Quaterniond::Identity());
  t.state.angle.assign(c.size(), 0.0);
  return t;
}

// Standing rest pose: feet boxes resting on the ground.
std::vector<LinkState> standing(const Ragdoll& r) {
  const auto& c = r.character();
  dm::JointState s;
  data::Skeleton sk = c.skeleton();
  LocalPose lp;
  lp.rotation.assign(sk.size(), Quaterniond::Identity());
  // ankle joint -> bottom of the foot box: attach.y - half height.
  const int ankle = c.find("left_ankle");
  double drop = 0;
  for (int j = ankle; j > 0; j = c.joints[j].parent) drop += c.joints[j].attach.y();
  drop += c.bodies[ankle].attach.y() - 0.5 * c.bodies[ankle].param[1];
  lp.root_position = Vector3d(0, -drop + 0.001, 0);
  return r.states_from_poses(forward_kinematics(sk, lp), nullptr, nullptr, 0.0);
}

}  // namespace

TEST(PipelineRagdoll, BuildsFromCharacterWithMergedWrists) {
  Ragdoll r(character());
  // 15 joints, two fixed wrists merged into the forearms.
  EXPECT_EQ(r.link_count(), 13);
  EXPECT_EQ(r.link_of_joint(character().find("left_wrist")), r.link_of_joint(character().find("left_elbow")));
  double m = 0;
  for (const auto& b : character().bodies) m += b.mass;
  EXPECT_NEAR(r.total_mass(), m, 1e-9);  // 45 kg
}

TEST(PipelineRagdoll, PlacedFromMocapFrameMatchesForwardKinematics) {
  const dm::Character& c = character();
  dm::MotionInfo info;
  const data::Clip clip = dm::read_motion(tiny("humanoid3d_walk.txt"), c, &info);
  Ragdoll r(c);
  for (int f : {1, 10, 20}) {
    const data::WorldPose pose = data::forward_kinematics(clip, f);
    const data::WorldPose before = data::forward_kinematics(clip, f - 1);
    const data::WorldPose after = data::forward_kinematics(clip, f + 1);
    r.set_link_states(r.states_from_poses(pose, &before, &after, clip.frame_time));
    const data::WorldPose got = r.joint_pose();
    ASSERT_EQ(got.position.size(), pose.position.size());
    for (std::size_t j = 0; j < pose.position.size(); ++j) {
      EXPECT_LT((got.position[j] - pose.position[j]).norm(), 1e-3) << clip.skeleton.joints[j].name << " frame " << f;
      EXPECT_LT(got.orientation[j].angularDistance(pose.orientation[j]), 1e-6);
    }
    // Velocities: the ragdoll's joint velocities match central differences of FK (to 5 cm/s: a rigid
    // body's point velocity vs the finite difference of a rotating point).
    const std::vector<Vector3d> v = r.joint_velocities();
    for (std::size_t j = 0; j < pose.position.size(); ++j) {
      const Vector3d fd = (after.position[j] - before.position[j]) / (2 * clip.frame_time);
      EXPECT_LT((v[j] - fd).norm(), 0.05) << clip.skeleton.joints[j].name;
    }
    // Joint-space readout equals the reader's joint state.
    const dm::JointState js = dm::joint_state(clip, f, c);
    for (int j = 1; j < c.size(); ++j) {
      if (c.joints[j].type == dm::JointType::Spherical) {
        EXPECT_LT(r.local_rotation(j).angularDistance(js.rotation[j]), 1e-6) << c.joints[j].name;
      }
      if (c.joints[j].type == dm::JointType::Revolute) {
        EXPECT_NEAR(r.hinge_angle(j), js.angle[j], 1e-6);
      }
    }
  }
}

namespace {

// pelvis -> hip -> knee -> ankle, thigh and shin 0.5 m each, hanging straight down from the hip at
// (0, 1, 0), the knee turned `knee` rad about z (DeepMimic's knees flex by negative angles).
struct TestLeg {
  data::Skeleton sk;
  LocalPose pose;
};
TestLeg test_leg(double knee) {
  TestLeg leg;
  leg.sk.joints = {{"pelvis", -1, Vector3d::Zero(), false},
                   {"hip", 0, Vector3d(0, 0, 0), false},
                   {"knee", 1, Vector3d(0, -0.5, 0), false},
                   {"ankle", 2, Vector3d(0, -0.5, 0), false}};
  leg.pose.root_position = Vector3d(0, 1, 0);
  leg.pose.rotation.assign(4, Quaterniond::Identity());
  leg.pose.rotation[2] = Quaterniond(Eigen::AngleAxisd(knee, Vector3d::UnitZ()));
  return leg;
}

}  // namespace

TEST(PipelineRagdoll, TwoBoneIkReachesTargetsKeepsBonesAndTheFootsOrientation) {
  // The test leg, the knee slightly bent forward; the foot turned 30° about y.
  auto [sk, p] = test_leg(-0.2);
  p.rotation[3] = Quaterniond(Eigen::AngleAxisd(0.2, Vector3d::UnitZ())) * Quaterniond(Eigen::AngleAxisd(0.5236, Vector3d::UnitY()));
  const Quaterniond foot = forward_kinematics(sk, p).orientation[3];
  // Reachable (0.9 m from the hip): reached, bones unchanged, the foot keeps its world orientation.
  const Vector3d target(0.3, 1 - std::sqrt(0.9 * 0.9 - 0.3 * 0.3 - 0.1 * 0.1), 0.1);
  EXPECT_LT(two_bone_ik(sk, p, 1, 2, 3, target), 1e-9);
  data::WorldPose w = forward_kinematics(sk, p);
  EXPECT_LT((w.position[3] - target).norm(), 1e-9);
  EXPECT_NEAR((w.position[2] - w.position[1]).norm(), 0.5, 1e-12);
  EXPECT_NEAR((w.position[3] - w.position[2]).norm(), 0.5, 1e-12);
  EXPECT_LT(w.orientation[3].angularDistance(foot), 1e-9);
  EXPECT_LT((w.position[1] - Vector3d(0, 1, 0)).norm(), 1e-12);  // nothing above the hip moves
  // Out of reach (1.5 m away, straight down): the leg stretches toward it and 0.5 m is left.
  EXPECT_NEAR(two_bone_ik(sk, p, 1, 2, 3, Vector3d(0, -0.5, 0)), 0.5, 1e-5);
  w = forward_kinematics(sk, p);
  EXPECT_NEAR(w.position[3].y(), 0.0, 1e-5);
  EXPECT_NEAR(w.position[3].x(), 0.0, 1e-5);
  // Not a chain: an error naming the joints.
  EXPECT_THROW(two_bone_ik(sk, p, 0, 2, 3, target), std::invalid_argument);
}

TEST(PipelineRagdoll, HingeIkFlexesTheKneeOnItsOwnSideEvenFromAHyperextendedStart) {
  // The test leg, the knee 0.02 rad past straight, aimed at a point 0.9 m from the hip. Re-bent in the
  // plane it bends in now, the knee folds the wrong way (positive angle); as a hinge with its flexing
  // axis it bends forward.
  const auto [sk, start] = test_leg(0.02);
  const Vector3d target(0.2, 1 - std::sqrt(0.9 * 0.9 - 0.2 * 0.2), 0.0);
  auto knee_angle = [](const LocalPose& p) { return Eigen::AngleAxisd(p.rotation[2]).angle() * Eigen::AngleAxisd(p.rotation[2]).axis().z(); };
  const double flexion = 2 * std::acos(0.9);  // interior angle π − flexion for 0.5 / 0.5 / 0.9 m
  LocalPose planar = start, hinge = start;
  EXPECT_LT(two_bone_ik(sk, planar, 1, 2, 3, target), 1e-9);
  EXPECT_NEAR(knee_angle(planar), flexion, 1e-9);  // folded backwards
  EXPECT_LT(two_bone_ik(sk, hinge, 1, 2, 3, target, Vector3d(0, 0, -1)), 1e-9);
  EXPECT_NEAR(knee_angle(hinge), -flexion, 1e-9);
  const data::WorldPose w = forward_kinematics(sk, hinge);
  EXPECT_LT((w.position[3] - target).norm(), 1e-9);
  EXPECT_NEAR((w.position[3] - w.position[2]).norm(), 0.5, 1e-12);
  // Out of reach: straight (no flexion), pointing at the target.
  LocalPose far = start;
  EXPECT_NEAR(two_bone_ik(sk, far, 1, 2, 3, Vector3d(0, -0.5, 0), Vector3d(0, 0, -1)), 0.5, 1e-5);
  EXPECT_NEAR(knee_angle(far), 0.0, 5e-3);  // the IK stops 1 µm short of straight: 0.003 rad
  EXPECT_LE(knee_angle(far), 0.0);
}

TEST(PipelineRagdoll, ReachableFootTargetRaisesTheAnkleInsteadOfStraighteningPastTheFreeLeg) {
  // A 1 m leg, hip at (0, 1, 0). Lock targets farther than the free ankle keep their ground position
  // and are raised so that the distance to the hip saturates below the leg's length; nearer targets
  // and lying legs are left alone.
  const Vector3d hip(0, 1, 0), down = Vector3d(0.1, -1, 0).normalized();
  const double reach = 1.0;
  struct Sweep {
    double last_dist = 0, last_lift = 0, max_curvature = 0;
  };
  // The target slides away horizontally in n steps of `step` m.
  auto sweep = [&](double free_dist, double step, int n) {
    const Vector3d free_ankle = hip + free_dist * down;
    Sweep sw;
    std::vector<double> dists;
    for (int i = 1; i <= n; ++i) {
      const Vector3d target = free_ankle + Vector3d(step * i, 0, 0);
      const Vector3d aim = reachable_foot_target(hip, target, free_ankle, reach);
      EXPECT_EQ(aim.x(), target.x()) << free_dist << " " << i;  // the foot does not slide ...
      EXPECT_EQ(aim.z(), target.z()) << free_dist << " " << i;
      const double dist = (aim - hip).norm(), lift = aim.y() - target.y();
      EXPECT_GE(dist, sw.last_dist - 1e-12) << free_dist << " " << i;  // ... the leg straightens monotonically ...
      EXPECT_LE(dist, free_dist + 0.9 * (reach - free_dist) + 1e-12) << free_dist << " " << i;  // ... never fully
      EXPECT_GE(lift, sw.last_lift - 1e-12) << free_dist << " " << i;
      dists.push_back(dist);
      sw.last_dist = dist;
      sw.last_lift = lift;
    }
    for (std::size_t i = 2; i < dists.size(); ++i)
      sw.max_curvature = std::max(sw.max_curvature, std::abs(dists[i] - 2 * dists[i - 1] + dists[i - 2]));
    return sw;
  };
  // Nearly straight (0.9997 m: 2.8° of bend left), the target 10 cm on (7.3 cm farther from the hip):
  // all but 0.3 mm of that goes into raising the ankle.
  const Sweep straight = sweep(0.9997, 0.001, 100);
  const double excess = (hip + 0.9997 * down + Vector3d(0.1, 0, 0) - hip).norm() - 0.9997;
  EXPECT_GT(excess, 0.01);
  EXPECT_GT(straight.last_lift, excess - 0.0003);
  EXPECT_LT(straight.last_lift, 1.2 * excess);
  // Bent (0.97 m), the target 30 cm on: the leg straightens most of its 2.7 cm of room, with no kink
  // where the saturation sets in (a hard stop would cut the distance's ~1 mm steps to 0 at once).
  const Sweep bent = sweep(0.97, 0.003, 100);
  EXPECT_GT(bent.last_dist, 0.97 + 0.02);
  EXPECT_LT(bent.max_curvature, 2e-4);
  // Targets no farther than the free ankle are left alone.
  const Vector3d free_ankle = hip + 0.97 * down, nearer = hip + 0.95 * down;
  EXPECT_EQ(reachable_foot_target(hip, free_ankle, free_ankle, reach), free_ankle);
  EXPECT_EQ(reachable_foot_target(hip, nearer, free_ankle, reach), nearer);
  // A lying leg (hip barely above the target): raising would not shorten it, so nothing changes.
  const Vector3d low_hip(0, 0.15, 0), low_free(0.9997, 0.1, 0), low_target(1.03, 0.1, 0);
  EXPECT_EQ(reachable_foot_target(low_hip, low_target, low_free, reach), low_target);
}

TEST(PipelineRagdoll, OdeEulerMotorAnglesAreNegatedIntrinsicXyz) {
  // The ragdoll maps DeepMimic's per-axis limits onto ODE's Euler-mode stops assuming this convention.
  ensure_ode();
  WorldHandle w(dWorldCreate());
  dBodyID a = dBodyCreate(w.get()), b = dBodyCreate(w.get());
  dJointID m = dJointCreateAMotor(w.get(), nullptr);
  dJointAttach(m, a, b);
  dJointSetAMotorMode(m, dAMotorEuler);
  dJointSetAMotorAxis(m, 0, 1, 1, 0, 0);
  dJointSetAMotorAxis(m, 2, 2, 0, 0, 1);
  const Quaterniond q = Eigen::AngleAxisd(0.3, Vector3d::UnitX()) * Eigen::AngleAxisd(-0.5, Vector3d::UnitY()) *
                        Eigen::AngleAxisd(1.1, Vector3d::UnitZ());
  const dQuaternion dq = {q.w(), q.x(), q.y(), q.z()};
  dBodySetQuaternion(b, dq);
  dWorldSetGravity(w.get(), 0, 0, 0);
  dWorldStep(w.get(), 1e-9);  // Euler angles are computed during a step
  EXPECT_NEAR(dJointGetAMotorAngle(m, 0), -0.3, 1e-6);
  EXPECT_NEAR(dJointGetAMotorAngle(m, 1), 0.5, 1e-6);
  EXPECT_NEAR(dJointGetAMotorAngle(m, 2), -1.1, 1e-6);
}

TEST(PipelineRagdoll, EffectiveInertiaOfAKnownChainMatchesHandComputedValues) {
  // Root sphere (not counted), a hinge at 1 m above the root, then a box of 2 kg (0.1 x 0.4 x 0.2 m)
  // centred 0.2 m below the hinge, then a 3-DOF joint 0.4 m below the hinge with a 1 kg sphere
  // (diameter 0.2 m) centred 0.1 m below it.
  const std::string json = R"({"Skeleton": {"Joints": [
    {"ID":0,"Name":"root","Type":"none","Parent":-1,"AttachX":0,"AttachY":0,"AttachZ":0},
    {"ID":1,"Name":"a","Type":"revolute","Parent":0,"AttachX":0,"AttachY":1,"AttachZ":0,"LimLow0":-3,"LimHigh0":3,"TorqueLim":100},
    {"ID":2,"Name":"b","Type":"spherical","Parent":1,"AttachX":0,"AttachY":-0.4,"AttachZ":0,
     "LimLow0":-1,"LimHigh0":1,"LimLow1":-1,"LimHigh1":1,"LimLow2":-1,"LimHigh2":1,"TorqueLim":100}]},
   "BodyDefs": [
    {"ID":0,"Name":"root","Shape":"sphere","Mass":5,"AttachX":0,"AttachY":0,"AttachZ":0,"Param0":0.2},
    {"ID":1,"Name":"a","Shape":"box","Mass":2,"AttachX":0,"AttachY":-0.2,"AttachZ":0,"Param0":0.1,"Param1":0.4,"Param2":0.2},
    {"ID":2,"Name":"b","Shape":"sphere","Mass":1,"AttachX":0,"AttachY":-0.1,"AttachZ":0,"Param0":0.2}]})";
  const dm::Character c = dm::parse_character(json, "chain.json");
  Ragdoll r(c);
  const EffectiveInertia ei = effective_inertia(r);
  // Hinge about z: box Izz = m(x²+y²)/12 = 2(0.01+0.16)/12 = 0.028333 + m d² = 2·0.04 = 0.08;
  // sphere 2/5 m r² = 0.004 + 1·0.5² = 0.25. Total 0.362333.
  EXPECT_NEAR(ei.outboard[1], 0.028333333 + 0.08 + 0.004 + 0.25, 1e-6);
  // 3-DOF joint: sphere about a point 0.1 m away: I = 0.004·𝟙 + 1·(0.01·𝟙 − r rᵀ), trace = 0.012 + 0.02.
  EXPECT_NEAR(ei.outboard[2], (0.012 + 0.02) / 3.0, 1e-9);
  // Inboard of the 3-DOF joint (at y = 0.6): the box and the root sphere about the joint.
  // box: centre 0.2 m above the joint: Ixx = 2(0.16+0.04)/12 + 2·0.04, Iyy = 2(0.01+0.04)/12,
  // Izz = 2(0.01+0.16)/12 + 2·0.04; root sphere: centre 0.6 m below: 0.4·5·0.01 = 0.02 per axis,
  // plus 5·0.36 on x and z.
  const double box = (2 * 0.20 / 12 + 0.08) + (2 * 0.05 / 12) + (2 * 0.17 / 12 + 0.08);
  const double root = 3 * 0.02 + 2 * 5 * 0.36;
  EXPECT_NEAR(ei.inboard[2], (box + root) / 3.0, 1e-6);
}

namespace {

// A near-immovable root (10 t) with two 1 kg children: a hinge about z and a ball joint, each pinned at
// its joint, so each child is a single body rotating about a fixed point with a known inertia.
const dm::Character& pendulums() {
  static const dm::Character c = dm::parse_character(R"({"Skeleton": {"Joints": [
    {"ID":0,"Name":"root","Type":"none","Parent":-1,"AttachX":0,"AttachY":0,"AttachZ":0},
    {"ID":1,"Name":"a","Type":"revolute","Parent":0,"AttachX":0,"AttachY":-0.5,"AttachZ":0,"LimLow0":-3,"LimHigh0":3,"TorqueLim":1000},
    {"ID":2,"Name":"b","Type":"spherical","Parent":0,"AttachX":0.6,"AttachY":0,"AttachZ":0,
     "LimLow0":-2,"LimHigh0":2,"LimLow1":-1,"LimHigh1":1,"LimLow2":-2,"LimHigh2":2,"TorqueLim":1000}]},
   "BodyDefs": [
    {"ID":0,"Name":"root","Shape":"sphere","Mass":10000,"AttachX":0,"AttachY":0,"AttachZ":0,"Param0":0.3},
    {"ID":1,"Name":"a","Shape":"box","Mass":1,"AttachX":0,"AttachY":-0.2,"AttachZ":0,"Param0":0.1,"Param1":0.4,"Param2":0.1},
    {"ID":2,"Name":"b","Shape":"sphere","Mass":1,"AttachX":0,"AttachY":-0.2,"AttachZ":0,"Param0":0.1}]})",
                                                     "pendulums.json");
  return c;
}

// The exact implicit-PD response of one body of inertia I about a fixed axis, θ(0) = ω(0) = 0, target θ*:
// I(ω' − ω)/h = kp(θ* − θ − hω') − kd·ω', θ' = θ + hω' (ODE's semi-implicit position update).
std::vector<double> implicit_response(double I, double kp, double kd, double h, double target, int steps) {
  std::vector<double> th;
  double t = 0, w = 0;
  for (int i = 0; i < steps; ++i) {
    w = (I * w + h * kp * (target - t)) / (I + h * kd + h * h * kp);
    t += h * w;
    th.push_back(t);
  }
  return th;
}

}  // namespace

TEST(PipelineRagdoll, ImplicitPdStepResponsesMatchTheAnalyticImplicitResponse) {
  RagdollOptions o;
  o.gravity = 0;
  o.exact_solver = true;  // the direct LCP: the test is about the controller, not quickstep's convergence
  o.self_collision = false;
  const dm::Character& c = pendulums();
  Ragdoll r(c, o);
  const double kp = 1000, kd = 100, h = o.time_step;  // DeepMimic's chest gains
  PdGains opts;
  opts.inertia_scaling = false;
  PdController pd(r, opts, {{0, 0}, {kp, kd}, {kp, kd}});
  // Inertias about the pivots: box about z: m(x² + y²)/12 + m·0.2²; sphere about x: 2/5·m·r² + m·0.2².
  const double Ia = (0.01 + 0.16) / 12 + 0.04, Ib = 0.4 * 0.05 * 0.05 + 0.04;
  // These gains are the regime where explicit PD fails: its damping alone exceeds the stability bound
  // h·kd/I < 2 for both bodies.
  ASSERT_GT(h * kd / Ia, 2.0);
  ASSERT_GT(h * kd / Ib, 2.0);
  PoseTarget t = rest_target(c);
  t.state.angle[1] = 0.5;
  t.state.rotation[2] = Quaterniond(Eigen::AngleAxisd(0.5, Vector3d::UnitX()));
  const int steps = 300;  // 0.5 s
  const auto want_a = implicit_response(Ia, kp, kd, h, 0.5, steps), want_b = implicit_response(Ib, kp, kd, h, 0.5, steps);
  double worst_a = 0, worst_b = 0;
  for (int i = 0; i < steps; ++i) {
    pd.apply(r, t);
    r.step();
    const Quaterniond qb = r.local_rotation(2);
    worst_a = std::max(worst_a, std::abs(r.hinge_angle(1) - want_a[i]));
    worst_b = std::max(worst_b, std::abs(2 * std::atan2(qb.x(), qb.w()) - want_b[i]));
  }
  // Within 5% of the step at every instant (observed: well under 1%).
  EXPECT_LT(worst_a, 0.05 * 0.5);
  EXPECT_LT(worst_b, 0.05 * 0.5);
  EXPECT_NEAR(r.hinge_angle(1), 0.5, 0.01);
  EXPECT_EQ(r.check_state(), "");
}

TEST(PipelineRagdoll, DriveCommandsLastOneStep) {
  // A drive is a per-step command, like a force: without a new command the joint is passive again.
  RagdollOptions o;
  o.gravity = 0;
  Ragdoll r(pendulums(), o);
  PdGains opts;
  opts.inertia_scaling = false;
  PdController pd(r, opts, {{0, 0}, {500, 50}, {500, 50}});
  PoseTarget t = rest_target(pendulums());
  t.state.angle[1] = 0.5;
  pd.apply(r, t);
  r.step();
  const double w1 = r.relative_angular_velocity(1).norm();
  EXPECT_GT(w1, 0.1);
  for (int i = 0; i < 10; ++i) r.step();  // passive: the body coasts at (almost) the same speed
  EXPECT_NEAR(r.relative_angular_velocity(1).norm(), w1, 0.05 * w1);
}

TEST(PipelineRagdoll, GainTableIsDeepMimicsControllerFile) {
  const std::string ctrl = mocap_dir() + "/deepmimic/humanoid3d_ctrl.txt";
  if (!std::filesystem::exists(ctrl)) GTEST_SKIP() << "no " << ctrl;
  const auto table = deepmimic_gains(character()), file = deepmimic_gains(character(), ctrl);
  ASSERT_EQ(table.size(), file.size());
  for (std::size_t j = 0; j < table.size(); ++j) {
    EXPECT_EQ(table[j].kp, file[j].kp) << character().joints[j].name;
    EXPECT_EQ(table[j].kd, file[j].kd) << character().joints[j].name;
  }
  EXPECT_EQ(table[character().find("left_hip")].kp, 500);
}

TEST(PipelineRagdoll, PdDrivenHingeReachesItsTarget) {
  // The ragdoll floating without gravity; every joint held at rest, the right elbow driven to 1.2 rad.
  RagdollOptions o;
  o.gravity = 0;
  Ragdoll r(character(), o);
  std::vector<LinkState> s = standing(r);
  for (auto& l : s) l.position.y() += 1.0;
  r.set_link_states(s);
  PdController pd(r);
  PoseTarget t = rest_target(character());
  const int elbow = character().find("right_elbow");
  t.state.angle[elbow] = 1.2;
  for (int i = 0; i < 1200; ++i) {  // 2 s
    pd.apply(r, t);
    r.step();
  }
  EXPECT_NEAR(r.hinge_angle(elbow), 1.2, 0.01);
  EXPECT_LT(r.relative_angular_velocity(elbow).norm(), 0.05);
  EXPECT_EQ(r.check_state(), "");
}

namespace {

// Standing with PD + balance from `start` for `seconds`, pushed at the chest by `impulse` (world N·s)
// after 0.5 s. Returns whether it stayed up: the COM never below 0.75 m (standing ~0.9, lying ~0.1),
// the head above 1.3 m at the end, and balance never declared lost.
struct StandResult {
  bool up = true;
  double lowest_com = 1e9;
  std::string why;
};
StandResult stand(const std::vector<LinkState>& start, double seconds, const Vector3d& impulse = Vector3d::Zero()) {
  Ragdoll r(character());
  r.set_link_states(start);
  PdController pd(r);
  const data::WorldPose ref_pose = r.joint_pose();
  const BalanceReference ref = balance_reference(r, ref_pose, nullptr, nullptr, 0);
  const int push_at = static_cast<int>(0.5 / r.options().time_step);
  const int chest = r.link_of_joint(character().find("chest"));
  StandResult out;
  const int steps = static_cast<int>(seconds / r.options().time_step);
  for (int i = 0; i < steps; ++i) {
    PoseTarget t = rest_target(character());
    const BalanceState b = apply_balance(r, pd, ref, t);
    if (b.lost && out.why.empty()) out.why = b.why;
    pd.apply(r, t);
    if (i == push_at && impulse.norm() > 0) r.add_link_force_at_com(chest, impulse / r.options().time_step);
    r.step();
    out.lowest_com = std::min(out.lowest_com, r.com().y());
  }
  out.up = r.check_state().empty() && out.lowest_com > 0.75 && r.joint_pose().position.back().y() > 1.3 && out.why.empty();
  return out;
}

// `n` standing starts, each link moved by a seeded uniform offset of up to `um` micrometres per
// coordinate (own draw from mt19937_64's raw output: the same on every standard library).
std::vector<std::vector<LinkState>> perturbed_starts(int n, double um) {
  Ragdoll r(character());
  const std::vector<LinkState> base = standing(r);
  std::vector<std::vector<LinkState>> out;
  std::mt19937_64 rng(2026);
  for (int i = 0; i < n; ++i) {
    std::vector<LinkState> s = base;
    for (auto& l : s)
      for (int k = 0; k < 3; ++k)
        l.position[k] += um * 1e-6 * (2.0 * static_cast<double>(rng() >> 11) / 9007199254740992.0 - 1.0);
    out.push_back(std::move(s));
  }
  return out;
}

}  // namespace

TEST(PipelineRagdoll, StandingSurvivesTenSecondsFromPerturbedStarts) {
  // Standing is a property of the controller, not of one trajectory: count survivors over 20 starts
  // perturbed by up to 2 µm (the previous, explicit controller fell from 20 of 20 such starts).
  int up = 0;
  std::string report;
  for (const auto& start : perturbed_starts(20, 2.0)) {
    const StandResult s = stand(start, 10.0);
    up += s.up;
    report += " " + std::to_string(s.lowest_com).substr(0, 5) + (s.why.empty() ? "" : "(" + s.why + ")");
  }
  EXPECT_GE(up, 19) << "lowest COM per start:" << report;
}

TEST(PipelineRagdoll, StandingRecoversFromModeratePushesAndFallsFromHardOnes) {
  // Forward (the character faces +x here), sideways and backward chest pushes, each over 10 perturbed
  // starts: moderate pushes are survived by (almost) all, a 60 N·s push topples all of them.
  const auto starts = perturbed_starts(10, 2.0);
  auto survivors = [&](const Vector3d& impulse) {
    int up = 0;
    for (const auto& s : starts) up += stand(s, 3.0, impulse).up;
    return up;
  };
  EXPECT_GE(survivors(Vector3d(12, 0, 0)), 9) << "12 N·s forward";
  EXPECT_GE(survivors(Vector3d(0, 0, 8)), 9) << "8 N·s sideways";
  EXPECT_GE(survivors(Vector3d(-4, 0, 0)), 9) << "4 N·s backward";
  EXPECT_EQ(survivors(Vector3d(60, 0, 0)), 0) << "60 N·s forward";
}

TEST(PipelineRagdoll, IdenticalRunsAreBitIdentical) {
  auto run = [] {
    Ragdoll r(character());
    r.set_link_states(standing(r));
    PdController pd(r);
    PoseTarget t = rest_target(character());
    t.state.angle[character().find("left_knee")] = -1.0;
    for (int i = 0; i < 600; ++i) {
      pd.apply(r, t);
      r.step();
    }
    return r.link_states();
  };
  const auto a = run(), b = run();
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].position, b[i].position);
    EXPECT_EQ(a[i].angular_velocity, b[i].angular_velocity);
  }
}
