// Joint-map files (format posebench-joint-map/1, joint_map.h): validation messages, the closest-name
// suggestions, the up-axis rotation, and that a map equivalent to a built-in family maps a real clip
// to exactly the same canonical points.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <unistd.h>

#include "datasets_tools/bvh.h"
#include "datasets_tools/database.h"
#include "search/brute.h"
#include "datasets_tools/data_dir.h"
#include "datasets_tools/errors.h"
#include "datasets_tools/features.h"
#include "datasets_tools/joint_map.h"
#include "datasets_tools/skeleton.h"

namespace pd = posebench::data;
using nlohmann::json;

namespace {

json cmu_daz_map() {
  return json{{"format", "posebench-joint-map/1"},
              {"units_m", 0.01},
              {"skip_frames", 5},
              {"joints",
               {{"root", "hip"}, {"chest", "chest"}, {"neck", "neck"}, {"head", "head"}, {"l_shoulder", "lShldr"},
                {"l_elbow", "lForeArm"}, {"l_wrist", "lHand"}, {"r_shoulder", "rShldr"}, {"r_elbow", "rForeArm"},
                {"r_wrist", "rHand"}, {"l_hip", "lThigh"}, {"l_knee", "lShin"}, {"l_ankle", "lFoot"},
                {"r_hip", "rThigh"}, {"r_knee", "rShin"}, {"r_ankle", "rFoot"}}}};
}

std::string error_of(const json& j) {
  try {
    pd::parse_joint_map_file(j.dump(), "my-map.json");
  } catch (const pd::DataError& e) {
    return e.what();
  }
  return "";
}

bool has(const std::string& s, const std::string& what) { return s.find(what) != std::string::npos; }

TEST(JointMapFile, AValidMapParsesIntoAFamily) {
  json j = cmu_daz_map();
  j["up_axis"] = "z";
  const pd::JointMapFile m = pd::parse_joint_map_file(j.dump(), "dir/my-map.json");
  EXPECT_EQ(m.family.name, "joint-map:my-map.json");
  EXPECT_DOUBLE_EQ(m.family.metres_per_unit, 0.01);
  EXPECT_EQ(m.family.tpose_frames, 5);
  EXPECT_EQ(m.up_axis, 'z');
  EXPECT_EQ(m.family.joints[pd::canonical_joint_index("l_wrist")], "lHand");
  EXPECT_EQ(m.sha256.size(), 64u);
  // Defaults: no skip, y up.
  j.erase("skip_frames");
  j.erase("up_axis");
  const pd::JointMapFile d = pd::parse_joint_map_file(j.dump(), "m.json");
  EXPECT_EQ(d.family.tpose_frames, 0);
  EXPECT_EQ(d.up_axis, 'y');
}

TEST(JointMapFile, EveryMissingUnknownAndRepeatedJointIsNamedAtOnce) {
  json j = cmu_daz_map();
  j["joints"].erase("neck");
  j["joints"].erase("r_ankle");
  j["joints"]["l_wirst"] = "lHand";   // a typo of l_wrist
  j["joints"]["r_wrist"] = "lHand";   // the same source joint twice
  const std::string e = error_of(j);
  EXPECT_TRUE(has(e, "my-map.json")) << e;
  EXPECT_TRUE(has(e, "2 canonical joint(s) missing: neck, r_ankle")) << e;
  EXPECT_TRUE(has(e, "unknown joint key(s): 'l_wirst' (closest canonical: l_wrist")) << e;
  EXPECT_TRUE(has(e, "'lHand' is given for l_wrist and r_wrist")) << e;
}

TEST(JointMapFile, BadValuesAndFormatAreErrors) {
  {
    json j = cmu_daz_map();
    j["format"] = "posebench-joint-map/2";
    EXPECT_TRUE(has(error_of(j), "\"format\" must be \"posebench-joint-map/1\"")) << error_of(j);
  }
  {
    json j = cmu_daz_map();
    j.erase("units_m");
    EXPECT_TRUE(has(error_of(j), "\"units_m\" (metres per file unit")) << error_of(j);
    j["units_m"] = -1;
    EXPECT_TRUE(has(error_of(j), "\"units_m\" must be a positive number")) << error_of(j);
  }
  {
    json j = cmu_daz_map();
    j["skip_frames"] = 1.5;
    EXPECT_TRUE(has(error_of(j), "\"skip_frames\" must be a whole number")) << error_of(j);
    j["skip_frames"] = 1;
    j["up_axis"] = "w";
    EXPECT_TRUE(has(error_of(j), "\"up_axis\" must be")) << error_of(j);
    j["up_axis"] = "y";
    j["unit"] = 1;
    EXPECT_TRUE(has(error_of(j), "unknown key 'unit'")) << error_of(j);
  }
  {
    json j = cmu_daz_map();
    j["joints"]["head"] = "";
    EXPECT_TRUE(has(error_of(j), "joint 'head' must map to a non-empty source joint name")) << error_of(j);
  }
  EXPECT_THROW(pd::parse_joint_map_file("{not json", "x.json"), pd::DataError);
  EXPECT_THROW(pd::read_joint_map_file("/no/such/map.json"), pd::DataError);
}

// The map file equivalent to the cmu-daz family maps a real clip to the same joints, and a joint the
// clip does not have is named with the closest names it does have.
TEST(JointMapFile, EquivalentMapFitsARealClipLikeTheFamily) {
  const std::string file = pd::resolve_data_dir() + "/tiny/cmu/07_12.bvh";
  const pd::Clip clip = pd::read_bvh(file);
  ASSERT_EQ(clip.family, "cmu-daz");
  const pd::JointMapFile m = pd::parse_joint_map_file(cmu_daz_map().dump(), "daz.json");
  const pd::JointMap by_family = pd::make_joint_map(clip.skeleton, "cmu-daz");
  const pd::JointMap by_file = pd::make_joint_map(clip.skeleton, m.family);
  for (int c = 0; c < pd::kCanonicalJoints; ++c) EXPECT_EQ(by_family.entries[c].joint, by_file.entries[c].joint) << c;

  json bad = cmu_daz_map();
  bad["joints"]["l_wrist"] = "lHnd";
  bad["joints"]["head"] = "Head";
  const pd::JointMapFile b = pd::parse_joint_map_file(bad.dump(), "bad.json");
  try {
    pd::make_joint_map(clip.skeleton, b.family, file);
    FAIL() << "expected an error";
  } catch (const pd::DataError& e) {
    const std::string s = e.what();
    EXPECT_TRUE(has(s, file)) << s;
    EXPECT_TRUE(has(s, "2 source joint(s) not in this file")) << s;
    EXPECT_TRUE(has(s, "l_wrist -> 'lHnd' (closest: lHand")) << s;
    EXPECT_TRUE(has(s, "head -> 'Head' (closest: head")) << s;  // case-insensitive closeness
  }
}

TEST(JointMapFile, ClosestNamesSkipEndSitesAndRankByEditDistance) {
  pd::Skeleton s;
  s.joints = {{"Hips", -1}, {"Spine", 0}, {"Spine1", 1}, {"Spine2", 2}, {"Head", 3}, {"Head_end", 4}};
  s.joints[5].end_site = true;
  // Spine, Spine1 and Spine2 are all one edit from "spine3": ties keep skeleton order.
  EXPECT_EQ(pd::closest_joint_names(s, "spine3", 3), (std::vector<std::string>{"Spine", "Spine1", "Spine2"}));
  // Head_end is an End Site, never suggested; Hips (3 edits) beats the spines (5 and more).
  EXPECT_EQ(pd::closest_joint_names(s, "head_end", 2), (std::vector<std::string>{"Head", "Hips"}));
}

// z-up and x-up clips turn into y-up: a root at (1, 2, 3) with a child offset along the file's up
// axis ends with the child straight above the root.
TEST(JointMapFile, UpAxisRotationMakesTheFileUpAxisPlusY) {
  for (char up : {'y', 'z', 'x'}) {
    pd::Clip clip;
    clip.source = "synthetic";
    clip.skeleton.joints = {{"root", -1}, {"top", 0}};
    clip.frame_time = 1.0 / 30;
    clip.frames = 1;
    const Eigen::Vector3d up_vec = up == 'y' ? Eigen::Vector3d::UnitY() : up == 'z' ? Eigen::Vector3d::UnitZ() : Eigen::Vector3d::UnitX();
    clip.local_translation = {Eigen::Vector3d(1, 2, 3), 0.5 * up_vec};
    clip.local_rotation = {Eigen::Quaterniond::Identity(), Eigen::Quaterniond::Identity()};
    pd::rotate_up_axis_to_y(clip, up);
    const pd::WorldPose p = pd::forward_kinematics(clip, 0);
    const Eigen::Vector3d d = p.position[1] - p.position[0];
    EXPECT_NEAR(d.x(), 0, 1e-12) << up;
    EXPECT_NEAR(d.y(), 0.5, 1e-12) << up;
    EXPECT_NEAR(d.z(), 0, 1e-12) << up;
    const Eigen::Vector3d root = p.position[0];
    const Eigen::Vector3d want = up == 'y' ? Eigen::Vector3d(1, 2, 3) : up == 'z' ? Eigen::Vector3d(1, 3, -2) : Eigen::Vector3d(-2, 1, 3);
    EXPECT_NEAR((root - want).norm(), 0, 1e-12) << up;
  }
}

// build_database on a folder of your own (the CLI test does the same through the binary): two real
// CMU clips with every joint renamed, through the equivalent map, give the database the originals give
// through their detected family, bit for bit.
TEST(JointMapFile, OwnFolderBuildMatchesTheBuiltInFamily) {
  namespace fs = std::filesystem;
  const fs::path root = fs::temp_directory_path() / ("posebench_jointmap_" + std::to_string(::getpid()));
  fs::remove_all(root);
  const std::string src = pd::resolve_data_dir() + "/tiny/cmu/";
  auto copy = [&](const std::string& clip, const fs::path& dir, bool rename) {
    std::ifstream in(src + clip);
    std::string line, out;
    while (std::getline(in, line)) {
      if (rename)
        for (const char* kw : {"ROOT ", "JOINT "}) {
          const std::size_t at = line.find(kw);
          if (at != std::string::npos && line.find_first_not_of(" \t") == at) line.insert(at + std::string(kw).size(), "mx_");
        }
      out += line + "\n";
    }
    fs::create_directories(dir);
    std::ofstream(dir / clip) << out;
  };
  for (const char* c : {"07_12.bvh", "09_01.bvh"}) {
    copy(c, root / "plain", false);
    copy(c, root / "renamed" / "a", true);
  }
  json map = cmu_daz_map();
  for (auto& [k, v] : map["joints"].items()) v = "mx_" + v.get<std::string>();
  std::ofstream(root / "map.json") << map.dump();

  pd::DatabaseSpec a;
  a.name = "mine";
  a.holdout_every = 2;
  a.perturbed_queries = 50;
  a.source_dir = (root / "plain").string();
  pd::DatabaseSpec b = a;
  b.source_dir = (root / "renamed").string();
  b.joint_map = (root / "map.json").string();
  EXPECT_NE(a.hash(), b.hash());  // folder and map are part of the cache key
  pd::build_database(a, "", (root / "a").string(), posebench::search::exact_knn);
  pd::build_database(b, "", (root / "b").string(), posebench::search::exact_knn);
  const pd::PoseDatabase da = pd::load_database((root / "a").string()), db = pd::load_database((root / "b").string());
  EXPECT_EQ(da.features.data, db.features.data);
  EXPECT_EQ(da.frames.data, db.frames.data);
  EXPECT_EQ(da.query_set("heldout").gt_ids.data, db.query_set("heldout").gt_ids.data);
  EXPECT_EQ(db.manifest.at("joint_map").at("map"), map);
  EXPECT_EQ(db.manifest.at("sources")[0].at("path"), "a/07_12.bvh");

  // A changed map is another spec; a built-in name or a map without a folder is refused.
  pd::DatabaseSpec c = b;
  c.name = "bandai";
  EXPECT_THROW(pd::build_database(c, "", (root / "c").string(), posebench::search::exact_knn), pd::DataError);
  c = a;
  c.source_dir.clear();
  c.joint_map = b.joint_map;
  EXPECT_THROW(pd::build_database(c, "", (root / "c").string(), posebench::search::exact_knn), pd::DataError);
  EXPECT_FALSE(fs::exists(root / "c"));
  fs::remove_all(root);
}

}  // namespace
