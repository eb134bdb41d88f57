// Skeleton families and their maps onto the 16 canonical joints (features.h), so every source gives
// the same d = 48 pose feature.
//
// Families (detected from joint names; each needs all 16 of its mapped names present):
//   cmu-daz   CMU via cgspeed, Daz-style, 43 joints (hip abdomen chest neck head ... rFoot), cm
//   cmu-asf   CMU with ASF names, 31 joints (hip lhipjoint lfemur ... rthumb), ASF units
//   cmu-mb    CMU via cgspeed, MotionBuilder-style, 31 joints (Hips LHipJoint LeftUpLeg ...), ASF units
//   cmu-131   CMU subject 131's conversion, 31 joints (Hips LHipJoint LeftHip LeftKnee ... lowerback Chest
//             Chest2 lowerneck Neck Head LeftCollar LeftShoulder ...), ASF units (about 24 units tall)
//   bandai    Bandai Namco Research Motiondataset-2, 22 joints; root = Hips (joint_Root stays at the
//             origin and Hips carries the world translation, so the root point is Hips), cm
//   deepmimic DeepMimic humanoid3d, 15 joints + the virtual "head" point the DeepMimic reader adds (the
//             neck body's centre 0.175 m above the neck joint); wrists are the hands; metres
//   boxing    misc/Boxing_Toes.bvh, 21 joints (told from cmu-131 by its 'Ab' joint) (Hips Ab Chest Neck Head LeftCollar LeftShoulder ...), cm
// ASF units: CMU's ASF files declare ":length 0.45", i.e. one unit = 1/0.45 inch = 0.0254 / 0.45 m
//   = 0.05644 m; cgspeed's MotionBuilder-style conversions keep those units. A fixed factor (rather
//   than a per-clip height estimate) keeps one subject's clips mutually consistent and crouching clips
//   unscaled; the tiny-data test checks the resulting standing heights are 1.5-1.9 m.
// T-pose lead-in (skipped before resampling): cmu-mb frame 0; cmu-daz the first 5 frames (it blends out
//   of a T-pose there).
// Threads: the tables are immutable after static initialisation.
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "datasets_tools/features.h"
#include "datasets_tools/skeleton.h"

namespace posebench::data {

struct SkeletonFamily {
  std::string name;
  double metres_per_unit = 1.0;
  int tpose_frames = 0;  ///< leading frames to skip
  /// Source joint name for each canonical joint (CanonicalJoint order).
  std::array<std::string, kCanonicalJoints> joints;
  /// Extra names that must also be present: they tell apart families whose 16 names overlap.
  std::vector<std::string> markers = {};
};

const std::vector<SkeletonFamily>& skeleton_families();
/// Throws DataError listing the families.
const SkeletonFamily& skeleton_family(const std::string& name);

/// The family whose 16 names are all present in `skeleton`. Throws DataError (prefixed by `source`)
/// naming, for the closest family, the canonical joints it could not map, when none matches.
const SkeletonFamily& detect_family(const Skeleton& skeleton, const std::string& source = "");
/// Same without throwing: nullptr when no family matches.
const SkeletonFamily* try_detect_family(const Skeleton& skeleton);

/// One canonical point: the world position of source joint `joint`, plus `offset` in its local frame.
struct JointMapEntry {
  int joint = -1;
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
};

struct JointMap {
  std::string family;
  std::array<JointMapEntry, kCanonicalJoints> entries;
};

/// The map of `skeleton` for `family` (detected when empty). Throws like detect_family.
JointMap make_joint_map(const Skeleton& skeleton, const std::string& family = "", const std::string& source = "");
/// The map of `skeleton` for a given family (a built-in one or a joint-map file's). Throws DataError
/// (prefixed by `source`) naming every canonical joint whose source joint is not in the skeleton,
/// each with the closest joint names the skeleton does have.
JointMap make_joint_map(const Skeleton& skeleton, const SkeletonFamily& family, const std::string& source = "");

/// Up to `count` names of `skeleton`'s joints closest to `name` (case-insensitive edit distance, ties
/// in skeleton order), for "did you mean" lists in error messages.
std::vector<std::string> closest_joint_names(const Skeleton& skeleton, const std::string& name, int count = 3);

/// A user's joint-map file, format "posebench-joint-map/1" (docs/data.md):
///   {"format": "posebench-joint-map/1", "units_m": 0.01, "skip_frames": 1, "up_axis": "y",
///    "joints": {"root": "Hips", "chest": "Spine2", ... all 16 canonical names (features.h) ...}}
/// units_m (required, > 0): metres per file unit. skip_frames (default 0): leading frames dropped (a
/// T-pose lead-in). up_axis (default "y"): the file's up axis, "y", "z" or "x"; the clip is rotated
/// about its origin so that it becomes +y. joints: every canonical key once, values distinct,
/// non-empty source joint names. Unknown keys are errors.
struct JointMapFile {
  std::string path;        ///< as given
  std::string sha256;      ///< of the file's bytes
  nlohmann::json content;  ///< the parsed file, recorded in the manifest
  SkeletonFamily family;   ///< name "joint-map:<file name>", joints, metres_per_unit, tpose_frames
  char up_axis = 'y';
};

/// Reads and validates `path`. Throws DataError naming the file and every problem found: missing
/// canonical keys, unknown keys (with the closest canonical names), repeated source names, bad values.
JointMapFile read_joint_map_file(const std::string& path);
/// Same from text; `source` names it in messages.
JointMapFile parse_joint_map_file(const std::string& text, const std::string& source);

/// Rotates every frame of `clip` about the world origin so that its `up_axis` ('x', 'y' or 'z')
/// becomes +y: z-up (x, y, z) -> (x, z, -y); x-up (x, y, z) -> (-y, x, z); 'y' leaves it unchanged.
/// Applied to the root's local transform, so every world position and orientation turns with it.
void rotate_up_axis_to_y(Clip& clip, char up_axis);

/// The 16 canonical WORLD positions (metres) of one pose given every joint's world pose.
void canonical_positions(const WorldPose& pose, const JointMap& map, Eigen::Vector3d* out16);

}  // namespace posebench::data
