// BVH reader: hand-computed forward kinematics on small fixtures (tests/fixtures/data), rotation-order
// variants, position channels replacing OFFSETs, CRLF, frame-count warning, every bad-input class
// (each error names the file and line), family detection and unit scaling on real data.
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <string>

#include "datasets_tools/data_dir.h"
#include "datasets_tools/bvh.h"
#include "tests/bvh_testing.h"
#include "datasets_tools/joint_map.h"

using namespace posebench::data;
using namespace posebench::data::testing;

namespace {
const std::string kFixtures = std::string(POSEBENCH_TEST_FIXTURES) + "/data/";
const BvhOptions kCm{0.01};  // fixtures are in cm with made-up joint names: give the scale explicitly

void expect_near(const Eigen::Vector3d& got, const Eigen::Vector3d& want, const char* what) {
  EXPECT_NEAR((got - want).norm(), 0.0, 1e-12) << what << ": got " << got.transpose() << ", want " << want.transpose();
}


}  // namespace

TEST(Bvh, HierarchyEndSitesAndChannels) {
  const Clip c = read_bvh(kFixtures + "two_joints_zxy.bvh", kCm);
  ASSERT_EQ(c.skeleton.size(), 3);
  EXPECT_EQ(c.skeleton.joints[0].name, "hip");
  EXPECT_EQ(c.skeleton.joints[1].name, "a");
  EXPECT_EQ(c.skeleton.joints[1].parent, 0);
  EXPECT_EQ(c.skeleton.joints[2].name, "a_end");
  EXPECT_TRUE(c.skeleton.joints[2].end_site);
  EXPECT_EQ(c.skeleton.joints[2].parent, 1);
  EXPECT_EQ(c.frames, 2);
  EXPECT_DOUBLE_EQ(c.frame_time, 0.5);
  expect_near(c.skeleton.joints[1].offset, {0, 0.1, 0}, "offset in metres");
}

// Frame 1: root at (1,2,3) cm, root Zrot 90; joint a Zrot 90 then Xrot 90 (order Z X Y).
//   a   = root + Rz90 (0, 10, 0) cm             = (1-10, 2, 3) cm
//   end = a + Rz90 Rz90 Rx90 (0, 5, 0) = a + Rz180 (0, 0, 5) = a + (0, 0, 5) cm
TEST(Bvh, ForwardKinematicsZxyOrder) {
  const Clip c = read_bvh(kFixtures + "two_joints_zxy.bvh", kCm);
  const WorldPose p0 = forward_kinematics(c, 0);
  expect_near(p0.position[0], {0.01, 0.02, 0.03}, "f0 root");
  expect_near(p0.position[1], {0.01, 0.12, 0.03}, "f0 a");
  expect_near(p0.position[2], {0.01, 0.17, 0.03}, "f0 end");
  const WorldPose p1 = forward_kinematics(c, 1);
  expect_near(p1.position[0], {0.01, 0.02, 0.03}, "f1 root");
  expect_near(p1.position[1], {-0.09, 0.02, 0.03}, "f1 a");
  expect_near(p1.position[2], {-0.09, 0.02, 0.08}, "f1 end");
}

// Same numbers with channels listed X Y Z: root (0,0,90) -> Rz90; a (X 90, Y 0, Z 90) -> Rx90 Rz90.
//   end = a + Rz90 Rx90 Rz90 (0,5,0) = a + Rz90 Rx90 (-5,0,0) = a + Rz90 (-5,0,0) = a + (0,-5,0) cm
// (the ZXY file with the same angles gives a + (0,0,5): the listed order matters).
TEST(Bvh, ForwardKinematicsXyzOrder) {
  const Clip c = read_bvh(kFixtures + "two_joints_xyz.bvh", kCm);
  const WorldPose p1 = forward_kinematics(c, 1);
  expect_near(p1.position[1], {-0.09, 0.02, 0.03}, "f1 a");
  expect_near(p1.position[2], {-0.09, -0.03, 0.03}, "f1 end");
}

// Position channels replace the OFFSET (root OFFSET 100 100 100 is ignored; a's (0,10,0) too);
// b has only Yposition: x stays its OFFSET's 7 cm. Header says 2 frames, the file has 3 rows.
TEST(Bvh, PositionChannelsReplaceOffsetAndRowsWinOverHeader) {
  std::vector<std::string> warnings;
  const Clip c = read_bvh(kFixtures + "position_channels.bvh", kCm, &warnings);
  EXPECT_EQ(c.frames, 3);
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_NE(warnings[0].find("position_channels.bvh:22"), std::string::npos) << warnings[0];
  EXPECT_NE(warnings[0].find("3 rows"), std::string::npos) << warnings[0];
  const WorldPose p0 = forward_kinematics(c, 0);
  expect_near(p0.position[0], {0, 0, 0}, "root");
  expect_near(p0.position[1], {0.03, 0.04, 0.05}, "a");
  expect_near(p0.position[2], {0.03, 0.09, 0.05}, "a end");
  expect_near(p0.position[3], {0.07, 0.0, 0.0}, "b");
  const WorldPose p1 = forward_kinematics(c, 1);
  expect_near(p1.position[2], {0.03, 0.04, 0.10}, "a end, a Xrot 90");
  expect_near(p1.position[3], {0.07, -0.02, 0.0}, "b, Yposition -2");
}

TEST(Bvh, CrlfGivesTheSameClip) {
  const Clip a = read_bvh(kFixtures + "two_joints_zxy.bvh", kCm);
  const Clip b = read_bvh(kFixtures + "two_joints_crlf.bvh", kCm);
  ASSERT_EQ(b.frames, 2);
  for (int f = 0; f < 2; ++f)
    for (int j = 0; j < 3; ++j)
      EXPECT_NEAR((forward_kinematics(a, f).position[j] - forward_kinematics(b, f).position[j]).norm(), 0, 1e-15);
}

TEST(BvhErrors, MissingFile) {
  const std::string e = error_of([] { read_bvh("/nonexistent/dir/x.bvh", kCm); });
  EXPECT_NE(e.find("/nonexistent/dir/x.bvh"), std::string::npos) << e;
}

TEST(BvhErrors, EmptyFile) {
  const std::string e = error_of([] { read_bvh(kFixtures + "empty.bvh", kCm); });
  EXPECT_NE(e.find("empty.bvh:1: empty file"), std::string::npos) << e;
  EXPECT_NE(bvh_error("  \n\n").find("empty file"), std::string::npos);
}

TEST(BvhErrors, TruncatedHierarchy) {
  const std::string cut = kGoodBvh.substr(0, kGoodBvh.find("  }\n}\nMOTION"));
  const std::string e = bvh_error(cut);
  EXPECT_NE(e.find("bad.bvh:"), std::string::npos) << e;
  EXPECT_NE(e.find("truncated hierarchy"), std::string::npos) << e;
  const std::string no_motion = kGoodBvh.substr(0, kGoodBvh.find("MOTION"));
  EXPECT_NE(bvh_error(no_motion).find("without a MOTION block"), std::string::npos) << bvh_error(no_motion);
}

TEST(BvhErrors, TruncatedMotionBlock) {
  const std::string no_time = kGoodBvh.substr(0, kGoodBvh.find("Frame Time"));
  EXPECT_NE(bvh_error(no_time).find("missing 'Frame Time:'"), std::string::npos) << bvh_error(no_time);
  const std::string no_rows = kGoodBvh.substr(0, kGoodBvh.find("1 2 3"));
  const std::string e = bvh_error(no_rows);
  EXPECT_NE(e.find("no frame rows"), std::string::npos) << e;
  const std::string no_frames = kGoodBvh.substr(0, kGoodBvh.find("Frames"));
  EXPECT_NE(bvh_error(no_frames).find("missing 'Frames:'"), std::string::npos) << bvh_error(no_frames);
}

TEST(BvhErrors, RowWithWrongNumberOfValues) {
  const std::string e = error_of([] { read_bvh(kFixtures + "bad_row_length.bvh", kCm); });
  EXPECT_NE(e.find("bad_row_length.bvh:11:"), std::string::npos) << e;
  EXPECT_NE(e.find("has 2 values"), std::string::npos) << e;
  const std::string longer = replace(kGoodBvh, "1 2 3 0 0 0 0 0 0\n1 2 3", "1 2 3 0 0 0 0 0 0\n1 2 3 4");
  EXPECT_NE(bvh_error(longer).find("bad.bvh:16: frame 1 has 10 values"), std::string::npos) << bvh_error(longer);
}

TEST(BvhErrors, NanInfAndGarbage) {
  for (const char* v : {"nan", "NaN", "inf", "-inf", "1e999"}) {
    const std::string e = bvh_error(replace(kGoodBvh, "1 2 3 0 0 0 0 0 0\n1 2 3", std::string("1 2 3 0 0 0 0 0 0\n1 ") + v + " 3"));
    EXPECT_NE(e.find("bad.bvh:16:"), std::string::npos) << v << ": " << e;
    EXPECT_TRUE(e.find("not finite") != std::string::npos || e.find("not a number") != std::string::npos) << e;
  }
  const std::string e = bvh_error(replace(kGoodBvh, "1 2 3 0 0 0 0 0 0\n", "1 2 3 0 0 0x 0 0 0\n"));
  EXPECT_NE(e.find("bad.bvh:15: value 6 of frame 0 is not a number: '0x'"), std::string::npos) << e;
  const std::string o = bvh_error(replace(kGoodBvh, "OFFSET 0 10 0", "OFFSET 0 nan 0"));
  EXPECT_NE(o.find("bad.bvh:8:"), std::string::npos) << o;
}

TEST(BvhErrors, NonPositiveFrameTime) {
  for (const char* t : {"0", "-0.1", "0.0"}) {
    const std::string e = bvh_error(replace(kGoodBvh, "Frame Time: 0.1", std::string("Frame Time: ") + t));
    EXPECT_NE(e.find("bad.bvh:14:"), std::string::npos) << e;
    EXPECT_NE(e.find("not positive"), std::string::npos) << e;
  }
}

TEST(BvhErrors, UnknownChannelName) {
  const std::string e = bvh_error(replace(kGoodBvh, "CHANNELS 3 Zrotation Xrotation", "CHANNELS 3 Zrotation Wrotation"));
  EXPECT_NE(e.find("bad.bvh:9: unknown channel name 'Wrotation'"), std::string::npos) << e;
}

TEST(BvhErrors, ChannelCountDisagreesWithNames) {
  const std::string e = bvh_error(replace(kGoodBvh, "CHANNELS 3 Zrotation", "CHANNELS 4 Zrotation"));
  EXPECT_NE(e.find("bad.bvh:9:"), std::string::npos) << e;
}

TEST(BvhErrors, UnknownSkeletonNamesUnmappedJoints) {
  // No explicit scale: the family must be detected, and "hip"/"a" fits none.
  const std::string e = error_of([] { read_bvh(kFixtures + "two_joints_zxy.bvh"); });
  EXPECT_NE(e.find("two_joints_zxy.bvh"), std::string::npos) << e;
  EXPECT_NE(e.find("unknown skeleton"), std::string::npos) << e;
  EXPECT_NE(e.find("cannot map"), std::string::npos) << e;
  EXPECT_NE(e.find("l_shoulder"), std::string::npos) << e;
}

// ---- real data: ../shared/mocap/tiny (or $POSEBENCH_DATA/tiny) ----
namespace {
std::string data_dir() { return posebench::data::resolve_data_dir(); }
// Head-joint height above the lower ankle. The head joint sits at the skull base and the ankle ~8 cm
// above the floor, so for standing adults (statures 1.5-1.9 m) this is about 1.2-1.6 m.
double head_over_ankle(const Clip& c, int frame) {
  const JointMap m = make_joint_map(c.skeleton);
  Eigen::Vector3d p[kCanonicalJoints];
  canonical_positions(forward_kinematics(c, frame), m, p);
  return p[kHead].y() - std::min(p[kLAnkle].y(), p[kRAnkle].y());
}
}  // namespace

TEST(BvhRealData, TinyFilesParseWithFamiliesAndMetres) {
  struct Case { const char* file; const char* family; int frames; int joints; };
  const Case cases[] = {
      {"tiny/cmu/07_12.bvh", "cmu-daz", 264, 0},
      {"tiny/cmu/09_01.bvh", "cmu-daz", 149, 0},
      {"tiny/cmu/16_01.bvh", "cmu-asf", 322, 0},
      {"tiny/bandai_namco/dataset-2_walk_normal_001.bvh", "bandai", 273, 0},
      {"tiny/bandai_namco/dataset-2_run_normal_001.bvh", "bandai", 68, 0},
  };
  for (const Case& k : cases) {
    const std::string path = data_dir() + "/" + k.file;
    const Clip c = read_bvh(path);
    EXPECT_EQ(c.family, k.family) << k.file;
    EXPECT_EQ(c.frames, k.frames) << k.file;
    const JointMap m = make_joint_map(c.skeleton);
    for (const auto& e : m.entries) EXPECT_GE(e.joint, 0) << k.file;
    // The most upright frame after the T-pose lead-in: plausible human proportions in metres
    // (a unit error would give ~0.2 m for ASF units read as cm, or ~140 m for cm read as metres).
    double h = 0.0;
    for (int f = skeleton_family(c.family).tpose_frames; f < c.frames; f += 4) h = std::max(h, head_over_ankle(c, f));
    EXPECT_GT(h, 1.2) << k.file;  // observed: daz 1.41, asf 1.35, bandai walk 1.29
    EXPECT_LT(h, 1.6) << k.file;
  }
}

TEST(BvhRealData, SkeletonJointCountsPerFamily) {
  // Joint counts as the data README lists them, plus End Sites.
  const Clip daz = read_bvh(data_dir() + "/tiny/cmu/07_12.bvh");
  const Clip asf = read_bvh(data_dir() + "/tiny/cmu/16_01.bvh");
  const Clip ban = read_bvh(data_dir() + "/tiny/bandai_namco/dataset-2_run_normal_001.bvh");
  auto real_joints = [](const Clip& c) {
    int n = 0;
    for (const auto& j : c.skeleton.joints) n += !j.end_site;
    return n;
  };
  EXPECT_EQ(real_joints(daz), 43);
  EXPECT_EQ(real_joints(asf), 31);
  EXPECT_EQ(real_joints(ban), 22);
  // Bandai: joint_Root stays at the origin, Hips carries the translation -> the canonical root is Hips.
  EXPECT_EQ(make_joint_map(ban.skeleton).entries[kRoot].joint, ban.skeleton.find("Hips"));
}

TEST(BvhRealData, FamiliesOutsideTiny) {
  // One clip of each family that tiny/ lacks (skipped when the full data set is not there).
  struct Case { const char* file; const char* family; int rows; };
  const Case cases[] = {{"cmu/01/01_01.bvh", "cmu-mb", 2752}, {"cmu/131/131_01.bvh", "cmu-131", 994},
                        {"misc/Boxing_Toes.bvh", "boxing", 3070}};
  for (const Case& k : cases) {
    const std::string path = data_dir() + "/" + k.file;
    if (!std::ifstream(path)) GTEST_SKIP() << path << " not present";
    std::vector<std::string> warnings;
    const Clip c = read_bvh(path, {}, &warnings);
    EXPECT_EQ(c.family, k.family) << k.file;
    EXPECT_EQ(c.frames, k.rows) << k.file;  // Boxing: the header says 3069, the rows win
    if (std::string(k.family) == "boxing") {
      EXPECT_EQ(warnings.size(), 1u);
    }
    double h = 0.0;
    for (int f = skeleton_family(c.family).tpose_frames; f < c.frames; f += 25) h = std::max(h, head_over_ankle(c, f));
    EXPECT_GT(h, 1.2) << k.file;  // observed: mb 1.34, 131 1.28, boxing 1.47
    EXPECT_LT(h, 1.6) << k.file;
  }
}
