#include "datasets_tools/joint_map.h"

#include "datasets_tools/errors.h"

namespace posebench::data {

namespace {
constexpr double kAsfUnit = 0.0254 / 0.45;  // CMU ASF ":length 0.45": 1 unit = 1/0.45 inch
}

const std::vector<SkeletonFamily>& skeleton_families() {
  // Canonical order: root chest neck head | l_shoulder l_elbow l_wrist | r_shoulder r_elbow r_wrist |
  //                  l_hip l_knee l_ankle | r_hip r_knee r_ankle
  static const std::vector<SkeletonFamily> families = {
      {"cmu-daz", 0.01, 5,
       {"hip", "chest", "neck", "head", "lShldr", "lForeArm", "lHand", "rShldr", "rForeArm", "rHand", "lThigh",
        "lShin", "lFoot", "rThigh", "rShin", "rFoot"}},
      {"cmu-asf", kAsfUnit, 0,
       {"hip", "thorax", "lowerneck", "head", "lhumerus", "lradius", "lwrist", "rhumerus", "rradius", "rwrist",
        "lfemur", "ltibia", "lfoot", "rfemur", "rtibia", "rfoot"}},
      {"cmu-mb", kAsfUnit, 1,
       {"Hips", "Spine1", "Neck", "Head", "LeftArm", "LeftForeArm", "LeftHand", "RightArm", "RightForeArm",
        "RightHand", "LeftUpLeg", "LeftLeg", "LeftFoot", "RightUpLeg", "RightLeg", "RightFoot"}},
      {"cmu-131", kAsfUnit, 0,
       {"Hips", "Chest2", "lowerneck", "Head", "LeftShoulder", "LeftElbow", "LeftWrist", "RightShoulder",
        "RightElbow", "RightWrist", "LeftHip", "LeftKnee", "LeftAnkle", "RightHip", "RightKnee", "RightAnkle"},
       {"LHipJoint", "Chest2"}},
      {"bandai", 0.01, 0,
       {"Hips", "Chest", "Neck", "Head", "UpperArm_L", "LowerArm_L", "Hand_L", "UpperArm_R", "LowerArm_R",
        "Hand_R", "UpperLeg_L", "LowerLeg_L", "Foot_L", "UpperLeg_R", "LowerLeg_R", "Foot_R"}},
      {"deepmimic", 1.0, 0,
       {"root", "chest", "neck", "head", "left_shoulder", "left_elbow", "left_wrist", "right_shoulder",
        "right_elbow", "right_wrist", "left_hip", "left_knee", "left_ankle", "right_hip", "right_knee",
        "right_ankle"}},
      {"boxing", 0.01, 0,
       {"Hips", "Chest", "Neck", "Head", "LeftShoulder", "LeftElbow", "LeftWrist", "RightShoulder", "RightElbow",
        "RightWrist", "LeftHip", "LeftKnee", "LeftAnkle", "RightHip", "RightKnee", "RightAnkle"},
       {"Ab"}},
  };
  return families;
}

const SkeletonFamily& skeleton_family(const std::string& name) {
  std::string valid;
  for (const auto& f : skeleton_families()) {
    if (f.name == name) return f;
    valid += (valid.empty() ? "" : ", ") + f.name;
  }
  throw DataError("unknown skeleton family '" + name + "' (known: " + valid + ")");
}

const SkeletonFamily* try_detect_family(const Skeleton& skeleton) {
  for (const auto& f : skeleton_families()) {
    bool all = true;
    for (const auto& n : f.joints)
      if (skeleton.find(n) < 0) { all = false; break; }
    for (const auto& n : f.markers)
      if (skeleton.find(n) < 0) { all = false; break; }
    if (all) return &f;
  }
  return nullptr;
}

const SkeletonFamily& detect_family(const Skeleton& skeleton, const std::string& source) {
  if (const SkeletonFamily* f = try_detect_family(skeleton)) return *f;
  // Report against the family that matched most names, so the message points at what is different.
  const SkeletonFamily* best = nullptr;
  int best_hits = -1;
  for (const auto& f : skeleton_families()) {
    int hits = 0;
    for (const auto& n : f.joints) hits += skeleton.find(n) >= 0;
    if (hits > best_hits) { best_hits = hits; best = &f; }
  }
  std::string missing;
  for (int c = 0; c < kCanonicalJoints; ++c)
    if (skeleton.find(best->joints[c]) < 0)
      missing += (missing.empty() ? "" : ", ") + std::string(canonical_joint_names()[c]) + " (" + best->joints[c] + ")";
  std::string names;
  for (int j = 0; j < skeleton.size() && j < 24; ++j) names += (j ? " " : "") + skeleton.joints[j].name;
  if (skeleton.size() > 24) names += " ...";
  throw DataError((source.empty() ? "" : source + ": ") + "unknown skeleton (" + std::to_string(skeleton.size()) +
                  " joints: " + names + "); closest family '" + best->name + "' cannot map " + missing);
}

JointMap make_joint_map(const Skeleton& skeleton, const std::string& family, const std::string& source) {
  const SkeletonFamily& f = family.empty() ? detect_family(skeleton, source) : skeleton_family(family);
  JointMap map;
  map.family = f.name;
  std::string missing;
  for (int c = 0; c < kCanonicalJoints; ++c) {
    map.entries[c].joint = skeleton.find(f.joints[c]);
    if (map.entries[c].joint < 0)
      missing += (missing.empty() ? "" : ", ") + std::string(canonical_joint_names()[c]) + " (" + f.joints[c] + ")";
  }
  if (!missing.empty())
    throw DataError((source.empty() ? "" : source + ": ") + "skeleton does not fit family '" + f.name +
                    "': cannot map " + missing);
  return map;
}

void canonical_positions(const WorldPose& pose, const JointMap& map, Eigen::Vector3d* out16) {
  for (int c = 0; c < kCanonicalJoints; ++c) {
    const JointMapEntry& e = map.entries[c];
    out16[c] = pose.position[e.joint];
    if (!e.offset.isZero()) out16[c] += pose.orientation[e.joint] * e.offset;
  }
}

}  // namespace posebench::data
