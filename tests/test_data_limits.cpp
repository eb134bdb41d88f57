// The readers' caps (datasets_tools/limits.h, docs/limits.md): header numbers that no file can honour
// are errors naming the file, the line or field, and what is wrong, before anything is reserved. The
// bad inputs are built here, in memory or in a temporary folder.
#include <gtest/gtest.h>

#include <string>

#include "datasets_tools/bvh.h"
#include "tests/bvh_testing.h"
#include "datasets_tools/deepmimic.h"
#include "datasets_tools/joint_map.h"
#include "datasets_tools/limits.h"
#include "datasets_tools/pose_track.h"

using namespace posebench::data;
using namespace posebench::data::testing;
namespace dm = posebench::data::deepmimic;

namespace {

const BvhOptions kCm{0.01};

}  // namespace

// ---- BVH ----

TEST(BvhLimits, FrameCountBeyondTheCapIsRejected) {
  // 1e20 used to be cast to int (undefined behaviour) and accepted; 2e9 ended in std::bad_alloc.
  for (const char* n : {"1e20", "2000000000", "10000001"}) {
    const std::string e = bvh_error(replace(kGoodBvh, "Frames: 2", std::string("Frames: ") + n));
    EXPECT_NE(e.find(std::string("bad.bvh:13: 'Frames: ") + n + "' exceeds the limit of 10000000 frames"),
              std::string::npos) << e;
  }
}

TEST(BvhLimits, FrameCountTheFileCannotHoldOnlyWarns) {
  // Within the cap but more rows than 36 bytes can hold (each of 9 values needs >= 2 bytes): the count
  // sizes nothing beyond the file, and the rows win with the usual warning.
  for (const char* n : {"5000000", "1"}) {
    std::vector<std::string> warnings;
    const Clip c = parse_bvh(replace(kGoodBvh, "Frames: 2", std::string("Frames: ") + n), "ok.bvh", kCm, &warnings);
    EXPECT_EQ(c.frames, 2);
    ASSERT_EQ(warnings.size(), 1u);
    EXPECT_EQ(warnings[0], std::string("ok.bvh:13: header says ") + n + " frames, the file has 2 rows; using the rows");
  }
}

TEST(BvhLimits, FrameTimeOutsideTheSaneRangeIsRejected) {
  // 1e300 ended in vector::_M_default_append while resampling; 1e-300 silently made a 1-frame clip.
  for (const char* t : {"1e300", "1e-300", "10.5", "0.00005"}) {
    const std::string e = bvh_error(replace(kGoodBvh, "Frame Time: 0.1", std::string("Frame Time: ") + t));
    EXPECT_NE(e.find(std::string("bad.bvh:14: frame time ") + t + " s is outside the supported range [0.0001, 10] s"),
              std::string::npos) << e;
  }
  // The bounds themselves are accepted.
  for (const char* t : {"0.0001", "10"})
    EXPECT_DOUBLE_EQ(parse_bvh(replace(kGoodBvh, "Frame Time: 0.1", std::string("Frame Time: ") + t), "ok.bvh", kCm).frame_time,
                     std::stod(t));
  // Non-positive keeps its own message.
  EXPECT_NE(bvh_error(replace(kGoodBvh, "Frame Time: 0.1", "Frame Time: -1")).find("bad.bvh:14: frame time -1 is not positive"),
            std::string::npos);
}

TEST(BvhLimits, Utf8ByteOrderMarkIsTolerated) {
  const Clip c = parse_bvh("\xEF\xBB\xBF" + kGoodBvh, "bom.bvh", kCm);
  EXPECT_EQ(c.frames, 2);
  EXPECT_EQ(c.skeleton.size(), 2);
  // Line numbers are unchanged by the mark.
  const std::string e = bvh_error("\xEF\xBB\xBF" + replace(kGoodBvh, "1 2 3 0 0 0 0 0 0\n", "1 2 3 0 0 0x 0 0 0\n"));
  EXPECT_NE(e.find("bad.bvh:15: value 6 of frame 0 is not a number: '0x'"), std::string::npos) << e;
}

TEST(BvhLimits, HierarchyDepthJointCountAndChannelCountAreCapped) {
  // 300 nested joints: deeper than 256 levels.
  std::string deep = "HIERARCHY\nROOT r\n{\n OFFSET 0 0 0\n";
  for (int i = 0; i < 300; ++i) deep += "JOINT j" + std::to_string(i) + "\n{\n OFFSET 0 1 0\n";
  const std::string ed = bvh_error(deep);
  EXPECT_NE(ed.find("hierarchy nested more than 256 levels deep"), std::string::npos) << ed;
  EXPECT_NE(ed.find("bad.bvh:"), std::string::npos) << ed;
  // 1100 sibling joints: more than 1024. Line 2 + 3 per joint: the 1024th child (index 1024) starts at line 3 + 1023 * 3 + 2.
  std::string wide = "HIERARCHY\nROOT r\n{\n";
  for (int i = 0; i < 1100; ++i) wide += "JOINT j" + std::to_string(i) + "\n{ OFFSET 0 1 0\n}\n";
  wide += "OFFSET 0 0 0\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n\n";
  const std::string ew = bvh_error(wide);
  EXPECT_NE(ew.find("more than 1024 joints (End Sites included) in the hierarchy"), std::string::npos) << ew;
  const std::string ec = bvh_error(replace(kGoodBvh, "CHANNELS 3 Zrotation Xrotation Yrotation",
                                           "CHANNELS 7 Zrotation Xrotation Yrotation Zrotation Xrotation Yrotation Zrotation"));
  EXPECT_NE(ec.find("bad.bvh:9: CHANNELS count 7.000000 for joint 'a' (expected 0..6)"), std::string::npos) << ec;
}

TEST(BvhLimits, ResamplingBeyondTheFrameCapIsRejected) {
  // 10 s between two frames resampled at 2 MHz: 2e7 + 1 frames.
  const Clip c = parse_bvh(replace(kGoodBvh, "Frame Time: 0.1", "Frame Time: 10"), "long.bvh", kCm);
  const std::string e = error_of([&] { resample_track(c, JointMap{}, 2e6, 0); });
  EXPECT_NE(e.find("long.bvh: resampling 10.000000 s at 2000000.000000 Hz gives more than the limit of 10000000 frames"),
            std::string::npos) << e;
}

// ---- DeepMimic ----
namespace {
// A one-joint character: rows are dt, root position (3), root quaternion (4).
const std::string kCharacter = R"({"Skeleton": {"Joints": [
  {"Name": "root", "ID": 0, "Type": "none", "Parent": -1, "AttachX": 0, "AttachY": 0, "AttachZ": 0}]},
  "BodyDefs": [{"Name": "root", "Shape": "sphere", "Mass": 1, "AttachX": 0, "AttachY": 0, "AttachZ": 0, "Param0": 0.1}]})";
const dm::Character& one_joint() {
  static const dm::Character c = dm::parse_character(kCharacter, "char.txt");
  return c;
}
std::string motion_error(const std::string& text) {
  return error_of([&] { dm::parse_motion(text, "motion.txt", one_joint()); });
}
}  // namespace

TEST(DeepMimicLimits, NumberOutOfRangeNamesTheFileAndTheField) {
  // nlohmann reports 1e400 as out_of_range.406 with no position; it used to escape without a file name.
  const std::string e = motion_error(R"({"Loop": "none", "Frames": [[0.1, 0, 1, 0, 1, 0, 0, 0], [0, 0, 1e400, 0, 1, 0, 0, 0]]})");
  EXPECT_NE(e.find("deepmimic: motion.txt: malformed JSON at Frames[1][2]: "), std::string::npos) << e;
  EXPECT_NE(e.find("number overflow parsing '1e400'"), std::string::npos) << e;
  const std::string c = error_of([] {
    dm::parse_character(R"({"Skeleton": {"Joints": [{"Name": "root", "ID": 0, "AttachX": -1e400}]}})", "char.txt");
  });
  EXPECT_NE(c.find("deepmimic: char.txt: malformed JSON at Skeleton.Joints[0].AttachX: "), std::string::npos) << c;
  // A plain syntax error keeps its position from the library, and gets the field too.
  const std::string s = motion_error(R"({"Frames": [[0.1, 0, 1, 0, 1, 0, 0, 0], [0, 0, x]]})");
  EXPECT_NE(s.find("deepmimic: motion.txt: malformed JSON at Frames[1][2]: "), std::string::npos) << s;
  EXPECT_NE(s.find("parse error at line 1"), std::string::npos) << s;
}

TEST(DeepMimicLimits, IndexFieldsMustBeIntegersInRange) {
  // Casting 1e300 to int is undefined behaviour: it must be refused first.
  const std::string e = error_of([] {
    dm::parse_character(R"({"Skeleton": {"Joints": [{"Name": "root", "ID": 1e300, "Type": "none", "Parent": -1}]}, "BodyDefs": []})",
                        "char.txt");
  });
  EXPECT_NE(e.find("deepmimic: char.txt: joint 0 (root): \"ID\" is 1e+300, expected an integer in [-1000000, 1000000]"),
            std::string::npos) << e;
}

TEST(DeepMimicLimits, FrameDtOutsideTheSaneRangeIsRejected) {
  // A tiny dt made the clip's rate round to 0 (then 0/0 frames); a huge one asked for billions of frames.
  const std::string tiny = motion_error(R"({"Frames": [[1e-9, 0, 1, 0, 1, 0, 0, 0], [0, 0, 1, 0, 1, 0, 0, 0]]})");
  EXPECT_NE(tiny.find("deepmimic: motion.txt: frame 0: dt = 1e-09 s is outside the supported range [0.0001, 10] s"),
            std::string::npos) << tiny;
  const std::string huge = motion_error(
      R"({"Frames": [[0.1, 0, 1, 0, 1, 0, 0, 0], [0.1, 0, 1, 0, 1, 0, 0, 0], [1e9, 0, 1, 0, 1, 0, 0, 0], [0, 0, 1, 0, 1, 0, 0, 0]]})");
  EXPECT_NE(huge.find("deepmimic: motion.txt: frame 2: dt = 1e+09 s is outside the supported range"), std::string::npos)
      << huge;
}

TEST(DeepMimicLimits, ResampledFrameCountIsCheckedBeforeReserving) {
  // Every dt is in range and the short one is the most common (the clip's rate), but 120 gaps of 10 s
  // resampled at 1e-4 s are 1.2e7 frames.
  std::string rows;
  for (int i = 0; i < 130; ++i) rows += "[0.0001, 0, 1, 0, 1, 0, 0, 0], ";
  for (int i = 0; i < 120; ++i) rows += "[10, 0, 1, 0, 1, 0, 0, 0], ";
  rows += "[0, 0, 1, 0, 1, 0, 0, 0]";
  const std::string e = motion_error("{\"Frames\": [" + rows + "]}");
  EXPECT_NE(e.find("deepmimic: motion.txt: resampling 1200.01 s at the common dt 0.0001 s gives more than the limit of "
                   "10000000 frames"), std::string::npos) << e;
}
