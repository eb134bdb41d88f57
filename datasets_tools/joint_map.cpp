#include "datasets_tools/joint_map.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>

#include "datasets_tools/bvh.h"
#include "datasets_tools/errors.h"
#include "datasets_tools/json_input.h"
#include "datasets_tools/limits.h"
#include "datasets_tools/sha256.h"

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
                  " joints: " + names + "); closest family '" + best->name + "' cannot map " + missing +
                  "; for another rig, say which joint is which in a joint-map file (format posebench-joint-map/1, "
                  "docs/data.md) and build with `posebench data build NAME --from DIR --joint-map MAP.json`");
}

JointMap make_joint_map(const Skeleton& skeleton, const std::string& family, const std::string& source) {
  return make_joint_map(skeleton, family.empty() ? detect_family(skeleton, source) : skeleton_family(family), source);
}

JointMap make_joint_map(const Skeleton& skeleton, const SkeletonFamily& f, const std::string& source) {
  JointMap map;
  map.family = f.name;
  std::string missing;
  int n_missing = 0;
  for (int c = 0; c < kCanonicalJoints; ++c) {
    map.entries[c].joint = skeleton.find(f.joints[c]);
    if (map.entries[c].joint >= 0) continue;
    ++n_missing;
    std::string close;
    for (const auto& n : closest_joint_names(skeleton, f.joints[c])) close += (close.empty() ? "" : ", ") + n;
    missing += (missing.empty() ? "" : "; ") + std::string(canonical_joint_names()[c]) + " -> '" + f.joints[c] +
               "' (closest: " + close + ")";
  }
  if (!missing.empty())
    throw DataError((source.empty() ? "" : source + ": ") + "skeleton does not fit '" + f.name + "': " +
                    std::to_string(n_missing) + " source joint(s) not in this file: " + missing);
  return map;
}

namespace {

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::size_t edit_distance(const std::string& a, const std::string& b) {
  std::vector<std::size_t> prev(b.size() + 1), cur(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) prev[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    cur[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j)
      cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (a[i - 1] == b[j - 1] ? 0 : 1)});
    std::swap(prev, cur);
  }
  return prev[b.size()];
}

std::vector<std::string> closest_of(const std::vector<std::string>& candidates, const std::string& name, int count) {
  const std::string key = lower(name);
  std::vector<std::pair<std::size_t, std::size_t>> scored;  // (distance, candidate index)
  for (std::size_t i = 0; i < candidates.size(); ++i) scored.push_back({edit_distance(key, lower(candidates[i])), i});
  std::stable_sort(scored.begin(), scored.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  std::vector<std::string> out;
  for (std::size_t i = 0; i < scored.size() && static_cast<int>(out.size()) < count; ++i)
    out.push_back(candidates[scored[i].second]);
  return out;
}

std::string joined(const std::vector<std::string>& v, const std::string& sep = ", ") {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : sep) + x;
  return s;
}

std::string fmt_limit(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

}  // namespace

std::vector<std::string> closest_joint_names(const Skeleton& skeleton, const std::string& name, int count) {
  std::vector<std::string> names;
  for (const auto& j : skeleton.joints)
    if (!j.end_site) names.push_back(j.name);
  return closest_of(names, name, count);
}

JointMapFile parse_joint_map_file(const std::string& text, const std::string& source) {
  constexpr const char* kFormat = "posebench-joint-map/1";
  const nlohmann::json j = parse_json_unique_keys(text, source);  // a key given twice is an error, not "last wins"
  if (!j.is_object()) throw DataError(source + ": a joint map is a JSON object (format " + std::string(kFormat) + ")");
  std::vector<std::string> problems;
  const std::set<std::string> top = {"format", "units_m", "skip_frames", "up_axis", "joints", "description"};
  for (const auto& [k, v] : j.items())
    if (!top.count(k)) problems.push_back("unknown key '" + k + "' (keys: format, units_m, skip_frames, up_axis, joints, description)");
  if (!j.contains("format") || j["format"] != kFormat)
    problems.push_back("\"format\" must be \"" + std::string(kFormat) + "\" (got " +
                       (j.contains("format") ? j["format"].dump() : std::string("nothing")) + ")");
  JointMapFile m;
  m.path = source;
  m.content = j;
  m.sha256 = sha256_hex(text);
  m.family.name = "joint-map:" + source.substr(source.find_last_of('/') + 1);
  if (!j.contains("units_m")) {
    problems.push_back("\"units_m\" (metres per file unit, e.g. 0.01 for centimetres) is required");
  } else if (!j["units_m"].is_number() || !(j["units_m"].get<double>() > limits::kMinScale) ||
             !std::isfinite(j["units_m"].get<double>())) {
    // Below the floor the positions round to zero in float32 features: an all-zero database.
    problems.push_back("\"units_m\" must be a positive number of metres per file unit, finite and above " + fmt_limit(limits::kMinScale) +
                       " (e.g. 0.01 for centimetres; got " + j["units_m"].dump() + ")");
  } else {
    m.family.metres_per_unit = j["units_m"].get<double>();
  }
  if (j.contains("skip_frames")) {
    if (!j["skip_frames"].is_number_integer() || j["skip_frames"].get<long long>() < 0 || j["skip_frames"].get<long long>() > 1000000)
      problems.push_back("\"skip_frames\" must be a whole number >= 0 (got " + j["skip_frames"].dump() + ")");
    else
      m.family.tpose_frames = j["skip_frames"].get<int>();
  }
  if (j.contains("up_axis")) {
    const auto& u = j["up_axis"];
    if (!u.is_string() || (u != "x" && u != "y" && u != "z"))
      problems.push_back("\"up_axis\" must be \"y\", \"z\" or \"x\" (got " + u.dump() + ")");
    else
      m.up_axis = u.get<std::string>()[0];
  }
  if (!j.contains("joints") || !j["joints"].is_object()) {
    problems.push_back("\"joints\" must be an object mapping each of the 16 canonical joints to a source joint name");
  } else {
    const auto& js = j["joints"];
    std::vector<std::string> canon(canonical_joint_names().begin(), canonical_joint_names().end());
    std::vector<std::string> missing, unknown;
    std::map<std::string, std::vector<std::string>> users;  // source name -> canonical keys using it
    for (const auto& [k, v] : js.items()) {
      const int c = canonical_joint_index(k);
      if (c < 0) {
        unknown.push_back("'" + k + "' (closest canonical: " + joined(closest_of(canon, k, 2)) + ")");
        continue;
      }
      if (!v.is_string() || v.get<std::string>().empty()) {
        problems.push_back("joint '" + k + "' must map to a non-empty source joint name (got " + v.dump() + ")");
        continue;
      }
      m.family.joints[c] = v.get<std::string>();
      users[v.get<std::string>()].push_back(k);
    }
    for (const auto& c : canon)
      if (!js.contains(c)) missing.push_back(c);
    if (!missing.empty())
      problems.push_back(std::to_string(missing.size()) + " canonical joint(s) missing: " + joined(missing) +
                         " (all 16 are required: " + joined(canon) + ")");
    if (!unknown.empty()) problems.push_back("unknown joint key(s): " + joined(unknown));
    for (const auto& [name, keys] : users)
      if (keys.size() > 1) problems.push_back("'" + name + "' is given for " + joined(keys, " and ") + " (each canonical joint needs its own source joint)");
  }
  if (!problems.empty()) throw DataError(source + ": bad joint map: " + joined(problems, "; "));
  return m;
}

JointMapFile read_joint_map_file(const std::string& path) {
  return parse_joint_map_file(read_file_capped(path, limits::kMaxJointMapBytes, "joint map"), path);
}

void rotate_up_axis_to_y(Clip& clip, char up_axis) {
  if (up_axis == 'y') return;
  if (up_axis != 'z' && up_axis != 'x') throw DataError(clip.source + ": unknown up axis '" + std::string(1, up_axis) + "'");
  const Eigen::Quaterniond r(up_axis == 'z' ? Eigen::AngleAxisd(-M_PI / 2, Eigen::Vector3d::UnitX())
                                            : Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()));
  const int nj = clip.skeleton.size();
  for (int j = 0; j < nj; ++j) {
    if (clip.skeleton.joints[j].parent >= 0) continue;
    for (int f = 0; f < clip.frames; ++f) {
      const std::size_t i = static_cast<std::size_t>(f) * nj + j;
      clip.local_translation[i] = r * clip.local_translation[i];
      clip.local_rotation[i] = (r * clip.local_rotation[i]).normalized();
    }
  }
}

void canonical_positions(const WorldPose& pose, const JointMap& map, Eigen::Vector3d* out16) {
  for (int c = 0; c < kCanonicalJoints; ++c) {
    const JointMapEntry& e = map.entries[c];
    out16[c] = pose.position[e.joint];
    if (!e.offset.isZero()) out16[c] += pose.orientation[e.joint] * e.offset;
  }
}

}  // namespace posebench::data
