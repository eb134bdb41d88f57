// The DeepMimic reader (datasets_tools/deepmimic.h) against the real humanoid3d files and hand-made
// bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <string>

#include "datasets_tools/data_dir.h"
#include "bench/pipeline/playback.h"
#include "bench/pipeline/ragdoll.h"
#include "datasets_tools/deepmimic.h"

using namespace posebench;
namespace dm = posebench::data::deepmimic;

namespace {

std::string mocap_dir() { return posebench::data::resolve_data_dir(); }
std::string tiny(const std::string& f) { return mocap_dir() + "/tiny/deepmimic/" + f; }

const dm::Character& character() {
  static const dm::Character c = dm::read_character(tiny("character_humanoid3d.txt"));
  return c;
}

std::string message_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const dm::DeepMimicError& e) {
    return e.what();
  }
  return "(no error)";
}

}  // namespace

TEST(PipelineDeepMimic, CharacterFileHasTheHumanoid3dSkeleton) {
  const dm::Character& c = character();
  ASSERT_EQ(c.size(), 15);
  EXPECT_EQ(c.joints[0].type, dm::JointType::Root);
  EXPECT_EQ(c.joints[c.find("right_knee")].type, dm::JointType::Revolute);
  EXPECT_EQ(c.joints[c.find("left_wrist")].type, dm::JointType::Fixed);
  EXPECT_EQ(c.joints[c.find("chest")].type, dm::JointType::Spherical);
  // Values straight from the file.
  EXPECT_DOUBLE_EQ(c.joints[c.find("chest")].attach.y(), 0.236151);
  EXPECT_DOUBLE_EQ(c.joints[c.find("right_knee")].lim_low[0], -3.14);
  EXPECT_DOUBLE_EQ(c.joints[c.find("right_hip")].torque_limit, 200);
  EXPECT_EQ(c.bodies[c.find("right_ankle")].shape, dm::Shape::Box);
  EXPECT_DOUBLE_EQ(c.bodies[c.find("neck")].attach.y(), 0.175);
  EXPECT_DOUBLE_EQ(c.bodies[c.find("chest")].mass, 14.0);
  EXPECT_EQ(c.motion_row_length(), 44);  // 1 + 7 + 8 spherical×4 + 4 revolute×1... = 44
  const data::Skeleton sk = c.skeleton();
  ASSERT_EQ(sk.size(), 16);
  EXPECT_EQ(sk.joints[15].name, "head");
  EXPECT_EQ(sk.joints[15].parent, c.find("neck"));
}

TEST(PipelineDeepMimic, WalkClipDecodesRowsAndFeet) {
  dm::MotionInfo info;
  const data::Clip clip = dm::read_motion(tiny("humanoid3d_walk.txt"), character(), &info);
  EXPECT_EQ(clip.family, "deepmimic");
  EXPECT_EQ(clip.frames, 39);
  EXPECT_NEAR(clip.frame_time, 0.033332, 1e-9);
  EXPECT_TRUE(info.loop_wrap);
  EXPECT_FALSE(info.resampled);
  // Frame 0 root position and quaternion (w x y z) from the file's first row.
  EXPECT_NEAR(clip.translation(0, 0).y(), 0.847532, 1e-9);
  EXPECT_NEAR(clip.rotation(0, 0).w(), 0.998678, 1e-6);
  EXPECT_NEAR(clip.rotation(0, 0).z(), -0.049423, 1e-6);
  // Revolute knee: one angle about z, so the local rotation has no x/y part.
  const auto& knee = clip.rotation(0, character().find("right_knee"));
  EXPECT_NEAR(knee.x(), 0.0, 1e-12);
  EXPECT_NEAR(knee.y(), 0.0, 1e-12);
  // The feet are near the ground and the head above the neck.
  const data::WorldPose p = data::forward_kinematics(clip, 0);
  EXPECT_LT(std::min(p.position[5].y(), p.position[11].y()), 0.12);
  EXPECT_NEAR((p.position[15] - p.position[2]).norm(), 0.175, 1e-9);
  // joint_state inverts the reader.
  const dm::JointState js = dm::joint_state(clip, 0, character());
  EXPECT_NEAR(std::cos(js.angle[4] / 2), knee.w(), 1e-9);
}

TEST(PipelineDeepMimic, VariableDtIsResampledToTheCommonRate) {
  const std::string text = R"({"Loop":"none","Frames":[
    [0.1, 0,1,0, 1,0,0,0, 1,0,0,0, 1,0,0,0, 1,0,0,0, 0.0, 1,0,0,0, 1,0,0,0, 0.0, 1,0,0,0, 0.0, 1,0,0,0, 1,0,0,0, 0.0],
    [0.2, 1,1,0, 1,0,0,0, 1,0,0,0, 1,0,0,0, 1,0,0,0, 0.0, 1,0,0,0, 1,0,0,0, 0.0, 1,0,0,0, 0.0, 1,0,0,0, 1,0,0,0, 0.0],
    [0.1, 3,1,0, 1,0,0,0, 1,0,0,0, 1,0,0,0, 1,0,0,0, 0.0, 1,0,0,0, 1,0,0,0, 0.0, 1,0,0,0, 0.0, 1,0,0,0, 1,0,0,0, 0.0],
    [0,   4,1,0, 1,0,0,0, 1,0,0,0, 1,0,0,0, 1,0,0,0, 0.0, 1,0,0,0, 1,0,0,0, 0.0, 1,0,0,0, 0.0, 1,0,0,0, 1,0,0,0, 0.0]]})";
  dm::MotionInfo info;
  const data::Clip clip = dm::parse_motion(text, "var.txt", character(), &info);
  EXPECT_TRUE(info.resampled);
  EXPECT_NEAR(clip.frame_time, 0.1, 1e-12);
  ASSERT_EQ(clip.frames, 5);  // 0.4 s at 0.1 s
  EXPECT_NEAR(clip.translation(2, 0).x(), 2.0, 1e-12);  // halfway through the long frame
  EXPECT_NEAR(clip.translation(4, 0).x(), 4.0, 1e-12);
}

TEST(PipelineDeepMimic, BadInputGetsClearErrors) {
  const dm::Character& c = character();
  EXPECT_NE(message_of([] { dm::read_character("/nonexistent/character.txt"); }).find("/nonexistent/character.txt"),
            std::string::npos);
  EXPECT_NE(message_of([] { dm::parse_character("{\"Skeleton\": [", "broken.txt"); }).find("broken.txt: malformed JSON"),
            std::string::npos);
  EXPECT_NE(message_of([] { dm::parse_character(R"({"Skeleton":{"Joints":[{"ID":0,"Name":"root","Type":"hinge","Parent":-1}]},"BodyDefs":[]})", "c.txt"); })
                .find("unknown joint type \"hinge\""),
            std::string::npos);
  EXPECT_NE(message_of([] { dm::parse_character(R"({"Skeleton":{"Joints":[{"ID":0,"Name":"root","Type":"none","Parent":-1,"AttachX":0,"AttachY":0,"AttachZ":0}]},"BodyDefs":[]})", "c.txt"); })
                .find("0 BodyDefs for 1 joints"),
            std::string::npos);
  // A row of the wrong length names the frame and the expected count.
  const std::string short_row = R"({"Frames":[[0.1, 0,1,0, 1,0,0,0],[0, 0,1,0, 1,0,0,0]]})";
  const std::string m = message_of([&] { dm::parse_motion(short_row, "short.txt", c); });
  EXPECT_NE(m.find("short.txt: frame 0: 8 values"), std::string::npos) << m;
  EXPECT_NE(m.find("needs 44"), std::string::npos) << m;
  const std::string good = "1,0,0,0, 1,0,0,0, 1,0,0,0, 1,0,0,0, 0.0, 1,0,0,0, 1,0,0,0, 0.0, 1,0,0,0, 0.0, 1,0,0,0, 1,0,0,0, 0.0";
  const std::string zero_dt = "{\"Frames\":[[0.1, 0,1,0, " + good + "],[0.0, 0,1,0, " + good + "],[0, 0,1,0, " + good + "]]}";
  EXPECT_NE(message_of([&] { dm::parse_motion(zero_dt, "dt.txt", c); }).find("dt.txt: frame 1: dt = 0"), std::string::npos);
  const std::string zero_q = "{\"Frames\":[[0.1, 0,1,0, 0,0,0,0, " + good.substr(8) + "],[0, 0,1,0, " + good + "]]}";
  EXPECT_NE(message_of([&] { dm::parse_motion(zero_q, "q.txt", c); }).find("frame 0: joint root: zero-length quaternion"),
            std::string::npos);
  EXPECT_NE(message_of([&] { dm::parse_motion("{\"Frames\":[[0.1, 0,1,0, " + good + "],[0, 0,1,0, " + good + ", \"x\"]]}", "s.txt", c); })
                .find("s.txt: frame 1"),
            std::string::npos);
  EXPECT_NE(message_of([&] { dm::parse_motion("[1,2]", "arr.txt", c); }).find("missing \"Frames\""), std::string::npos);
}

TEST(PipelineDeepMimic, ClipThatDoesNotFitTheCharacterIsRejected) {
  // A pose from some other skeleton (3 joints) cannot place the 15-joint ragdoll.
  pipeline::Ragdoll r(character());
  data::WorldPose small;
  small.position.assign(3, Eigen::Vector3d::Zero());
  small.orientation.assign(3, Eigen::Quaterniond::Identity());
  EXPECT_THROW(r.states_from_poses(small, nullptr, nullptr, 0), std::runtime_error);
  // joint_state of a clip read against a different character names both.
  data::Clip clip = dm::read_motion(tiny("humanoid3d_walk.txt"), character());
  clip.skeleton.joints.pop_back();
  EXPECT_NE(message_of([&] { dm::joint_state(clip, 0, character()); }).find("needs 16"), std::string::npos);
}

namespace {
// Largest rotation angle (rad) between two local poses over every joint, the root's included.
double max_joint_angle(const posebench::pipeline::LocalPose& a, const posebench::pipeline::LocalPose& b) {
  double m = 0;
  for (std::size_t j = 0; j < a.rotation.size(); ++j) m = std::max(m, a.rotation[j].angularDistance(b.rotation[j]));
  return m;
}
}  // namespace

TEST(PipelinePlayback, AWrapClipPlaysItsFramesAsStoredThenRepeatsWithoutAJumpAtTheSeam) {
  // DeepMimic's walk does not close: its last frame's joints differ from its first by up to half a
  // radian. Played as stored, every seam is a jump that throws a ragdoll tracking it (the run's seam
  // tipped an unpushed runner over in 0.35 s).
  dm::MotionInfo info;
  data::Clip clip = dm::read_motion(tiny("humanoid3d_walk.txt"), character(), &info);
  ASSERT_TRUE(info.loop_wrap);
  const int last = clip.frames - 1;
  const double T = clip.frame_time, D = last * T;
  const posebench::pipeline::ClipPlayer player(clip, true);
  // The frames as stored, joint by joint (the seam to be hidden is large).
  posebench::pipeline::LocalPose first, end;
  for (int j = 0; j < clip.skeleton.size(); ++j) {
    first.rotation.push_back(clip.rotation(0, j));
    end.rotation.push_back(clip.rotation(last, j));
  }
  first.rotation[0] = end.rotation[0] = Eigen::Quaterniond::Identity();  // heading moves by a cycle
  ASSERT_GT(max_joint_angle(first, end), 0.2);  // observed 0.50 rad
  // 1. The first pass is the stored frames, the frames the pose database holds.
  for (int f = 0; f <= last; f += 7) {
    const posebench::pipeline::LocalPose p = player.local_pose(f * T);
    for (int j = 0; j < clip.skeleton.size(); ++j)
      EXPECT_LT(p.rotation[j].angularDistance(clip.rotation(f, j)), 1e-6) << "frame " << f << " joint " << j;
    EXPECT_LT((p.root_position - clip.translation(f, 0)).norm(), 1e-9) << "frame " << f;
  }
  // 2. No jump at the first and second seams: the pose 1 ms either side differs by what 2 ms of the
  // clip's own motion moves it (an upper bound: the largest per-frame step of the first pass, scaled)
  // plus 2 ms of the seam spread over a cycle, and the root does not step.
  const double seam_angle = max_joint_angle(first, end);
  double step = 0;
  for (int f = 0; f < last; ++f) step = std::max(step, max_joint_angle(player.local_pose(f * T), player.local_pose((f + 1) * T)));
  for (double seam : {D, 2 * D}) {
    const auto a = player.local_pose(seam - 1e-3), b = player.local_pose(seam + 1e-3);
    EXPECT_LT(max_joint_angle(a, b), 2e-3 * (step / T + seam_angle / D) + 1e-4) << "at t = " << seam;
    EXPECT_LT((player.world_pose(seam - 1e-3).position[0] - player.world_pose(seam + 1e-3).position[0]).norm(), 0.01)
        << "root at t = " << seam;
  }
  // 3. A repeat reaches its own stored frames at its end: the second seam joins like the first.
  const auto at_2d = player.local_pose(2 * D - 1e-9), at_d = player.local_pose(D - 1e-9);
  for (int j = 1; j < clip.skeleton.size(); ++j)
    EXPECT_LT(at_2d.rotation[j].angularDistance(at_d.rotation[j]), 1e-6) << "joint " << j;
}
