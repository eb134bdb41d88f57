// The ODE ragdoll and its controllers on the real DeepMimic humanoid3d character (tiny/ copy).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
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

TEST(PipelineRagdoll, BalanceKeepsAStandingRagdollUpForFiveSeconds) {
  Ragdoll r(character());
  r.set_link_states(standing(r));
  PdController pd(r);
  const PoseTarget t = rest_target(character());
  const double h0 = r.com().y();
  double lowest_com = h0;
  const int steps = static_cast<int>(5.0 / r.options().time_step);
  for (int i = 0; i < steps; ++i) {
    pd.apply(r, t);
    apply_balance(r, pd);
    r.step();
    lowest_com = std::min(lowest_com, r.com().y());
  }
  ASSERT_EQ(r.check_state(), "");
  // Up: the centre of mass never drops below 0.75 m (standing: 0.89 m; lying: ~0.1 m), the head ends
  // above 1.4 m and both feet are down. Observed: lowest COM 0.83 m; the body sways (COM up to ~15 cm
  // from the start) and ends ~7 cm outside the support polygon, i.e. the balance is marginal: in the
  // Debug + sanitizer build (different rounding, no FMA) the same start falls after ~2 s.
  EXPECT_GT(lowest_com, 0.75) << "standing COM height " << h0;
  EXPECT_GT(r.joint_pose().position.back().y(), 1.4);
  const SupportState s = support_state(r);
  EXPECT_EQ(s.feet_down, 2);
  EXPECT_LT(s.com_outside, 0.15);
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
