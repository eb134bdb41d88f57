#include "datasets_tools/deepmimic.h"

#include "datasets_tools/data_dir.h"
#include "datasets_tools/limits.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

namespace posebench::data::deepmimic {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

std::string fmt_g(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

std::string read_text(const std::string& path, const char* what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw DeepMimicError("deepmimic: cannot open " + std::string(what) + " file '" + path + "'");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Parses with a callback that follows where the parser is (object keys, array indices), so an error
// the library reports without a position (a number out of double's range is out_of_range.406, not a
// parse_error) still names the file and the field, e.g. "Frames[3][2]".
json parse_json(const std::string& text, const std::string& source) {
  struct Level {
    bool array = false;
    std::string key;         // objects: the current key
    long long index = -1;    // arrays: the last element started
  };
  std::vector<Level> path;
  auto element_starts = [&] {
    if (!path.empty() && path.back().array) ++path.back().index;
  };
  const json::parser_callback_t track = [&](int, json::parse_event_t event, json& parsed) {
    switch (event) {
      case json::parse_event_t::object_start: element_starts(); path.push_back({false, "", -1}); break;
      case json::parse_event_t::array_start: element_starts(); path.push_back({true, "", -1}); break;
      case json::parse_event_t::object_end:
      case json::parse_event_t::array_end: if (!path.empty()) path.pop_back(); break;
      case json::parse_event_t::key: if (!path.empty()) path.back().key = parsed.get<std::string>(); break;
      case json::parse_event_t::value: element_starts(); break;
    }
    return true;
  };
  auto where = [&] {
    // The value being read when the parser stopped: the next element of an array, the current key's value.
    std::string out;
    for (std::size_t i = 0; i < path.size(); ++i) {
      const Level& l = path[i];
      const bool last = i + 1 == path.size();
      if (l.array) {
        const long long at = last ? l.index + 1 : l.index;
        out += "[" + std::to_string(at) + "]";
      } else if (!l.key.empty()) {
        out += (out.empty() ? "" : ".") + l.key;
      }
    }
    return out;
  };
  try {
    return json::parse(text, track);
  } catch (const json::exception& e) {
    const std::string at = where();
    throw DeepMimicError("deepmimic: " + source + ": malformed JSON" + (at.empty() ? "" : " at " + at) + ": " + e.what());
  }
}

double number(const json& obj, const char* key, const std::string& where, bool required = true,
              double fallback = 0.0) {
  auto it = obj.find(key);
  if (it == obj.end()) {
    if (!required) return fallback;
    throw DeepMimicError("deepmimic: " + where + ": missing \"" + key + "\"");
  }
  if (!it->is_number()) throw DeepMimicError("deepmimic: " + where + ": \"" + key + "\" is not a number");
  const double v = it->get<double>();
  if (!std::isfinite(v)) throw DeepMimicError("deepmimic: " + where + ": \"" + key + "\" is not finite");
  return v;
}

// An index-like field (ID, Parent, ColGroup): converted to int only once it is known to fit.
int integer(const json& obj, const char* key, const std::string& where, bool required = true, int fallback = 0) {
  if (!required && !obj.contains(key)) return fallback;
  const double v = number(obj, key, where);
  if (v != std::floor(v) || std::abs(v) > 1e6)
    throw DeepMimicError("deepmimic: " + where + ": \"" + key + "\" is " + fmt_g(v) +
                         ", expected an integer in [-1000000, 1000000]");
  return static_cast<int>(v);
}

std::string string_field(const json& obj, const char* key, const std::string& where) {
  auto it = obj.find(key);
  if (it == obj.end() || !it->is_string())
    throw DeepMimicError("deepmimic: " + where + ": missing string \"" + key + "\"");
  return it->get<std::string>();
}

// DeepMimic's AttachTheta{X,Y,Z}: Euler angles, XYZ order.
Eigen::Quaterniond euler_xyz(double x, double y, double z) {
  return Eigen::Quaterniond(Eigen::AngleAxisd(x, Eigen::Vector3d::UnitX()) *
                            Eigen::AngleAxisd(y, Eigen::Vector3d::UnitY()) *
                            Eigen::AngleAxisd(z, Eigen::Vector3d::UnitZ()));
}

JointType joint_type(const std::string& s, const std::string& where) {
  if (s == "none") return JointType::Root;
  if (s == "spherical") return JointType::Spherical;
  if (s == "revolute") return JointType::Revolute;
  if (s == "fixed") return JointType::Fixed;
  throw DeepMimicError("deepmimic: " + where + ": unknown joint type \"" + s +
                       "\" (expected none, spherical, revolute or fixed)");
}

Shape shape_of(const std::string& s, const std::string& where) {
  if (s == "sphere") return Shape::Sphere;
  if (s == "capsule") return Shape::Capsule;
  if (s == "box") return Shape::Box;
  throw DeepMimicError("deepmimic: " + where + ": unknown body shape \"" + s + "\" (expected sphere, capsule or box)");
}

// One raw frame as read from the file, before building local transforms.
struct RawFrame {
  double dt = 0.0;
  Eigen::Vector3d root_pos;
  std::vector<Eigen::Quaterniond> rot;  // per joint (root included), identity for fixed
};

RawFrame interpolate(const RawFrame& a, const RawFrame& b, double t) {
  RawFrame r;
  r.root_pos = (1.0 - t) * a.root_pos + t * b.root_pos;
  r.rot.resize(a.rot.size());
  for (std::size_t j = 0; j < a.rot.size(); ++j) r.rot[j] = a.rot[j].slerp(t, b.rot[j]).normalized();
  return r;
}

}  // namespace

const char* to_string(JointType t) {
  switch (t) {
    case JointType::Root: return "none";
    case JointType::Spherical: return "spherical";
    case JointType::Revolute: return "revolute";
    case JointType::Fixed: return "fixed";
  }
  return "?";
}

const char* to_string(Shape s) {
  switch (s) {
    case Shape::Sphere: return "sphere";
    case Shape::Capsule: return "capsule";
    case Shape::Box: return "box";
  }
  return "?";
}

int JointDef::motion_values() const {
  switch (type) {
    case JointType::Root: return 7;
    case JointType::Spherical: return 4;
    case JointType::Revolute: return 1;
    case JointType::Fixed: return 0;
  }
  return 0;
}

int Character::find(const std::string& name) const {
  for (int i = 0; i < size(); ++i)
    if (joints[i].name == name) return i;
  return -1;
}

int Character::motion_row_length() const {
  int n = 1;  // dt
  for (const auto& j : joints) n += j.motion_values();
  return n;
}

Skeleton Character::skeleton() const {
  Skeleton s;
  for (const auto& j : joints) s.joints.push_back(Joint{j.name, j.parent, j.attach, false});
  const int neck = find("neck");
  if (neck >= 0) {
    // The neck body is the head sphere; its centre is the canonical head point.
    s.joints.push_back(Joint{"head", neck, bodies[neck].attach, true});
  } else {
    s.joints.push_back(Joint{"head", joints.empty() ? -1 : 0, Eigen::Vector3d::Zero(), true});
  }
  return s;
}

Character parse_character(const std::string& json_text, const std::string& source) {
  const json doc = parse_json(json_text, source);
  Character c;
  c.source = source;
  if (!doc.is_object() || !doc.contains("Skeleton") || !doc["Skeleton"].contains("Joints") ||
      !doc["Skeleton"]["Joints"].is_array())
    throw DeepMimicError("deepmimic: " + source + ": missing \"Skeleton\": {\"Joints\": [...]}");
  if (!doc.contains("BodyDefs") || !doc["BodyDefs"].is_array())
    throw DeepMimicError("deepmimic: " + source + ": missing \"BodyDefs\": [...]");
  const json& joints = doc["Skeleton"]["Joints"];
  if (joints.empty()) throw DeepMimicError("deepmimic: " + source + ": no joints");
  if (joints.size() > static_cast<std::size_t>(limits::kMaxJoints))
    throw DeepMimicError("deepmimic: " + source + ": " + std::to_string(joints.size()) + " joints, more than the limit of " +
                         std::to_string(limits::kMaxJoints));
  for (std::size_t i = 0; i < joints.size(); ++i) {
    const json& j = joints[i];
    const std::string where = source + ": joint " + std::to_string(i);
    if (!j.is_object()) throw DeepMimicError("deepmimic: " + where + ": not an object");
    JointDef d;
    d.name = string_field(j, "Name", where);
    const std::string w = source + ": joint " + std::to_string(i) + " (" + d.name + ")";
    const int id = integer(j, "ID", w);
    if (id != static_cast<int>(i)) throw DeepMimicError("deepmimic: " + w + ": ID " + std::to_string(id) +
                                                        " out of order (joints must be listed by ID)");
    d.type = joint_type(string_field(j, "Type", w), w);
    d.parent = integer(j, "Parent", w);
    if (i == 0 && (d.parent != -1 || d.type != JointType::Root))
      throw DeepMimicError("deepmimic: " + w + ": the first joint must be the root (Type none, Parent -1)");
    if (i > 0 && (d.parent < 0 || d.parent >= static_cast<int>(i)))
      throw DeepMimicError("deepmimic: " + w + ": parent " + std::to_string(d.parent) +
                           " must be an earlier joint");
    if (i > 0 && d.type == JointType::Root)
      throw DeepMimicError("deepmimic: " + w + ": only the first joint may have Type none");
    d.attach = {number(j, "AttachX", w), number(j, "AttachY", w), number(j, "AttachZ", w)};
    d.attach_rotation = euler_xyz(number(j, "AttachThetaX", w, false), number(j, "AttachThetaY", w, false),
                                  number(j, "AttachThetaZ", w, false));
    const int nlim = d.type == JointType::Spherical ? 3 : d.type == JointType::Revolute ? 1 : 0;
    for (int k = 0; k < 3; ++k) {
      const std::string lo = "LimLow" + std::to_string(k), hi = "LimHigh" + std::to_string(k);
      const bool need = k < nlim;
      d.lim_low[k] = number(j, lo.c_str(), w, need, 1.0);
      d.lim_high[k] = number(j, hi.c_str(), w, need, 0.0);
      if (need && d.lim_low[k] > d.lim_high[k])
        throw DeepMimicError("deepmimic: " + w + ": " + lo + " > " + hi);
    }
    d.torque_limit = number(j, "TorqueLim", w, false, 0.0);
    if (d.torque_limit < 0) throw DeepMimicError("deepmimic: " + w + ": negative TorqueLim");
    d.end_effector = number(j, "IsEndEffector", w, false, 0.0) != 0.0;
    d.diff_weight = number(j, "DiffWeight", w, false, 0.0);
    if (c.find(d.name) >= 0) throw DeepMimicError("deepmimic: " + w + ": duplicate joint name");
    c.joints.push_back(std::move(d));
  }
  const json& bodies = doc["BodyDefs"];
  if (bodies.size() != joints.size())
    throw DeepMimicError("deepmimic: " + source + ": " + std::to_string(bodies.size()) + " BodyDefs for " +
                         std::to_string(joints.size()) + " joints (need one body per joint)");
  for (std::size_t i = 0; i < bodies.size(); ++i) {
    const json& b = bodies[i];
    const std::string where = source + ": body " + std::to_string(i);
    if (!b.is_object()) throw DeepMimicError("deepmimic: " + where + ": not an object");
    BodyDef d;
    d.name = string_field(b, "Name", where);
    const std::string w = where + " (" + d.name + ")";
    if (d.name != c.joints[i].name)
      throw DeepMimicError("deepmimic: " + w + ": does not match joint " + std::to_string(i) + " (" +
                           c.joints[i].name + ")");
    d.shape = shape_of(string_field(b, "Shape", w), w);
    d.mass = number(b, "Mass", w);
    if (!(d.mass > 0)) throw DeepMimicError("deepmimic: " + w + ": Mass must be > 0");
    d.attach = {number(b, "AttachX", w), number(b, "AttachY", w), number(b, "AttachZ", w)};
    d.attach_rotation = euler_xyz(number(b, "AttachThetaX", w, false), number(b, "AttachThetaY", w, false),
                                  number(b, "AttachThetaZ", w, false));
    const int nparam = d.shape == Shape::Sphere ? 1 : d.shape == Shape::Capsule ? 2 : 3;
    for (int k = 0; k < 3; ++k) {
      const std::string p = "Param" + std::to_string(k);
      d.param[k] = number(b, p.c_str(), w, k < nparam, 0.0);
      if (k < nparam && !(d.param[k] > 0)) throw DeepMimicError("deepmimic: " + w + ": " + p + " must be > 0");
    }
    d.col_group = integer(b, "ColGroup", w, false, 1);
    d.enable_fall_contact = number(b, "EnableFallContact", w, false, 0.0) != 0.0;
    c.bodies.push_back(std::move(d));
  }
  return c;
}

Character read_character(const std::string& path) {
  return parse_character(read_text(path, "character"), path);
}

namespace {

// doc["Frames"], at least 2 and at most kMaxFrames rows.
const json& frames_array(const json& doc, const std::string& source) {
  if (!doc.is_object() || !doc.contains("Frames") || !doc["Frames"].is_array())
    throw DeepMimicError("deepmimic: " + source + ": missing \"Frames\": [...]");
  const json& frames = doc["Frames"];
  if (frames.size() < 2) throw DeepMimicError("deepmimic: " + source + ": needs at least 2 frames, has " +
                                              std::to_string(frames.size()));
  if (frames.size() > static_cast<std::size_t>(limits::kMaxFrames))
    throw DeepMimicError("deepmimic: " + source + ": \"Frames\" has " + std::to_string(frames.size()) +
                         " rows, more than the limit of " + std::to_string(limits::kMaxFrames));
  return frames;
}

// The finite numbers of one row, as many as the character needs.
std::vector<double> row_values(const json& row, const Character& character, const std::string& where) {
  const int row_len = character.motion_row_length();
  if (!row.is_array())
    throw DeepMimicError("deepmimic: " + where + ": not an array");
  if (static_cast<int>(row.size()) != row_len)
    throw DeepMimicError("deepmimic: " + where + ": " + std::to_string(row.size()) + " values, the character (" +
                         character.source + ") needs " + std::to_string(row_len) +
                         " (dt, root position 3, root quaternion 4, 4 per spherical and 1 per revolute joint)");
  std::vector<double> v(row.size());
  for (std::size_t k = 0; k < row.size(); ++k) {
    if (!row[k].is_number())
      throw DeepMimicError("deepmimic: " + where + ": value " + std::to_string(k) + " is not a number");
    v[k] = row[k].get<double>();
    if (!std::isfinite(v[k]))
      throw DeepMimicError("deepmimic: " + where + ": value " + std::to_string(k) + " is not finite");
  }
  return v;
}

// Every frame's dt but the last's (which no step follows) must be a usable frame time.
void check_dt(double dt, const std::string& where) {
  if (!(dt > 0))
    throw DeepMimicError("deepmimic: " + where + ": dt = " + std::to_string(dt) + " (must be > 0)");
  // The clip's rate is the most common dt and a varying dt is resampled at it: out of this range the
  // rate rounds to 0 or the resampled clip has billions of frames.
  if (dt < limits::kMinFrameTime || dt > limits::kMaxFrameTime)
    throw DeepMimicError("deepmimic: " + where + ": dt = " + fmt_g(dt) + " s is outside the supported range [" +
                         fmt_g(limits::kMinFrameTime) + ", " + fmt_g(limits::kMaxFrameTime) + "] s");
}

// Root position and per-joint rotations from a row's values (after dt), joint by joint.
void read_joints(const std::vector<double>& v, const Character& character, const std::string& where, RawFrame& r) {
  const int nj = character.size();
  r.rot.assign(nj, Eigen::Quaterniond::Identity());
  int k = 1;
  for (int j = 0; j < nj; ++j) {
    const JointDef& jd = character.joints[j];
    auto quat = [&](int at) {
      Eigen::Quaterniond q(v[at], v[at + 1], v[at + 2], v[at + 3]);
      const double n = q.norm();
      if (!(n > 1e-6))
        throw DeepMimicError("deepmimic: " + where + ": joint " + jd.name + ": zero-length quaternion");
      return Eigen::Quaterniond(q.coeffs() / n);
    };
    switch (jd.type) {
      case JointType::Root:
        r.root_pos = {v[k], v[k + 1], v[k + 2]};
        r.rot[j] = quat(k + 3);
        break;
      case JointType::Spherical: r.rot[j] = quat(k); break;
      case JointType::Revolute: r.rot[j] = Eigen::Quaterniond(Eigen::AngleAxisd(v[k], Eigen::Vector3d::UnitZ())); break;
      case JointType::Fixed: break;
    }
    k += jd.motion_values();
  }
}

std::vector<RawFrame> read_frames(const json& frames, const Character& character, const std::string& source) {
  std::vector<RawFrame> raw(frames.size());
  for (std::size_t f = 0; f < frames.size(); ++f) {
    const std::string where = source + ": frame " + std::to_string(f);
    const std::vector<double> v = row_values(frames[f], character, where);
    raw[f].dt = v[0];
    if (f + 1 < frames.size()) check_dt(raw[f].dt, where);
    read_joints(v, character, where, raw[f]);
  }
  return raw;
}

// The most common dt over the frames that have one (all but the last), to the microsecond.
double common_frame_time(const std::vector<RawFrame>& raw) {
  std::map<long long, int> counts;
  for (std::size_t f = 0; f + 1 < raw.size(); ++f) counts[std::llround(raw[f].dt * 1e6)]++;
  long long best = counts.begin()->first;
  for (auto& [key, n] : counts)
    if (n > counts[best]) best = key;
  return static_cast<double>(best) * 1e-6;
}

bool uniform_rate(const std::vector<RawFrame>& raw, double frame_time) {
  for (std::size_t f = 0; f + 1 < raw.size(); ++f)
    if (std::abs(raw[f].dt - frame_time) > 0.01 * frame_time) return false;
  return true;
}

// A varying dt resampled at frame_time: root positions lerped, rotations slerped.
std::vector<RawFrame> resample(const std::vector<RawFrame>& raw, double frame_time, const std::string& source) {
  std::vector<double> t(raw.size(), 0.0);
  for (std::size_t f = 1; f < raw.size(); ++f) t[f] = t[f - 1] + raw[f - 1].dt;
  const double n_out_d = std::floor(t.back() / frame_time + 1e-6) + 1;
  if (!(n_out_d <= static_cast<double>(limits::kMaxFrames)))
    throw DeepMimicError("deepmimic: " + source + ": resampling " + fmt_g(t.back()) + " s at the common dt " +
                         fmt_g(frame_time) + " s gives more than the limit of " + std::to_string(limits::kMaxFrames) +
                         " frames");
  const int n_out = static_cast<int>(n_out_d);
  std::vector<RawFrame> out;
  out.reserve(static_cast<std::size_t>(n_out));
  std::size_t seg = 0;
  for (int i = 0; i < n_out; ++i) {
    const double ti = i * frame_time;
    while (seg + 2 < raw.size() && t[seg + 1] <= ti) ++seg;
    const double u = std::clamp((ti - t[seg]) / (t[seg + 1] - t[seg]), 0.0, 1.0);
    out.push_back(interpolate(raw[seg], raw[seg + 1], u));
  }
  return out;
}

// The character's skeleton posed frame by frame: joints attached at their parent's attach point and
// rotation, the end site last.
Clip to_clip(const std::vector<RawFrame>& frames, const Character& character, const std::string& source,
             double frame_time) {
  Clip clip;
  clip.source = source;
  clip.family = "deepmimic";
  clip.skeleton = character.skeleton();
  clip.frame_time = frame_time;
  clip.frames = static_cast<int>(frames.size());
  const int nj = character.size();
  const int ns = clip.skeleton.size();
  clip.local_rotation.resize(static_cast<std::size_t>(clip.frames) * ns);
  clip.local_translation.resize(static_cast<std::size_t>(clip.frames) * ns);
  for (int f = 0; f < clip.frames; ++f) {
    const std::size_t base = static_cast<std::size_t>(f) * ns;
    for (int j = 0; j < nj; ++j) {
      const JointDef& jd = character.joints[j];
      if (jd.type == JointType::Root) {
        clip.local_translation[base + j] = frames[f].root_pos;
        clip.local_rotation[base + j] = frames[f].rot[j];
      } else {
        clip.local_translation[base + j] = jd.attach;
        clip.local_rotation[base + j] = (jd.attach_rotation * frames[f].rot[j]).normalized();
      }
    }
    clip.local_translation[base + nj] = clip.skeleton.joints[nj].offset;
    clip.local_rotation[base + nj] = Eigen::Quaterniond::Identity();
  }
  return clip;
}

}  // namespace

Clip parse_motion(const std::string& json_text, const std::string& source, const Character& character,
                  MotionInfo* info) {
  if (character.joints.empty()) throw DeepMimicError("deepmimic: " + source + ": empty character");
  const json doc = parse_json(json_text, source);
  const json& frames = frames_array(doc, source);
  std::vector<RawFrame> raw = read_frames(frames, character, source);
  const double frame_time = common_frame_time(raw);
  const bool uniform = uniform_rate(raw, frame_time);
  Clip clip = to_clip(uniform ? std::move(raw) : resample(raw, frame_time, source), character, source, frame_time);
  if (info) {
    info->loop_wrap = doc.contains("Loop") && doc["Loop"].is_string() && doc["Loop"].get<std::string>() == "wrap";
    info->file_frames = static_cast<int>(frames.size());
    info->resampled = !uniform;
  }
  return clip;
}

Clip read_motion(const std::string& path, const Character& character, MotionInfo* info) {
  return parse_motion(read_text(path, "motion"), path, character, info);
}

std::string character_path(const std::string& deepmimic_dir) {
  const fs::path p = fs::path(deepmimic_dir) / "character_humanoid3d.txt";
  if (!fs::exists(p))
    throw DeepMimicError("deepmimic: no character file at '" + p.string() +
                         "' (expected the DeepMimic humanoid3d character from xbpeng/DeepMimic data/characters)");
  return p.string();
}

std::vector<std::string> motion_files(const std::string& deepmimic_dir,
                                      std::vector<std::pair<std::string, std::string>>* dropped) {
  const fs::path root(deepmimic_dir);
  if (!fs::is_directory(root)) throw DeepMimicError("deepmimic: '" + deepmimic_dir + "' is not a directory");
  std::vector<std::pair<std::string, std::string>> found;  // (relative, absolute)
  auto drop = [&](const fs::path& p, const std::string& why) {
    if (dropped) dropped->emplace_back(p.string(), why);
  };
  auto scan = [&](const fs::path& dir) {
    std::error_code ec;
    if (!fs::is_directory(dir, ec)) return;
    fs::directory_iterator it(dir, ec);
    if (ec) return drop(dir, "cannot list folder: " + ec.message());
    // Error-code overloads throughout: one bad entry (a symlink loop) must not abort the listing.
    for (; it != fs::directory_iterator(); it.increment(ec)) {
      if (ec) return drop(dir, "cannot list folder: " + ec.message());
      const fs::path& p = it->path();
      const std::string name = p.filename().string();
      if (p.extension() != ".txt") continue;
      if (name.find("humanoid3d_") == std::string::npos) continue;
      if (name.rfind("character_", 0) == 0 || name.find("_ctrl") != std::string::npos) continue;
      const std::string why = why_not_a_file(p.string());
      if (!why.empty()) {
        drop(p, why);
        continue;
      }
      found.emplace_back(p.lexically_relative(root).generic_string(), p.string());
    }
  };
  scan(root);
  scan(root / "long");
  scan(root / "sie");
  std::sort(found.begin(), found.end());
  std::vector<std::string> out;
  for (auto& f : found) out.push_back(f.second);
  return out;
}

JointState joint_state(const Clip& clip, int frame, const Character& character) {
  if (frame < 0 || frame >= clip.frames)
    throw DeepMimicError("deepmimic: " + clip.source + ": frame " + std::to_string(frame) + " out of range [0, " +
                         std::to_string(clip.frames) + ")");
  if (clip.skeleton.size() != character.size() + 1)
    throw DeepMimicError("deepmimic: " + clip.source + ": clip has " + std::to_string(clip.skeleton.size()) +
                         " joints, character " + character.source + " needs " + std::to_string(character.size() + 1));
  JointState s;
  const int nj = character.size();
  s.rotation.assign(nj, Eigen::Quaterniond::Identity());
  s.angle.assign(nj, 0.0);
  for (int j = 0; j < nj; ++j) {
    const JointDef& jd = character.joints[j];
    if (clip.skeleton.joints[j].name != jd.name)
      throw DeepMimicError("deepmimic: " + clip.source + ": joint " + std::to_string(j) + " is '" +
                           clip.skeleton.joints[j].name + "', character has '" + jd.name + "'");
    const Eigen::Quaterniond& q = clip.rotation(frame, j);
    switch (jd.type) {
      case JointType::Root:
        s.root_position = clip.translation(frame, j);
        s.root_rotation = q;
        s.rotation[j] = q;
        break;
      case JointType::Spherical: s.rotation[j] = (jd.attach_rotation.conjugate() * q).normalized(); break;
      case JointType::Revolute: {
        const Eigen::Quaterniond l = (jd.attach_rotation.conjugate() * q).normalized();
        s.angle[j] = 2.0 * std::atan2(l.z(), l.w());
        if (s.angle[j] > M_PI) s.angle[j] -= 2 * M_PI;
        if (s.angle[j] <= -M_PI) s.angle[j] += 2 * M_PI;
        s.rotation[j] = l;
        break;
      }
      case JointType::Fixed: break;
    }
  }
  return s;
}

}  // namespace posebench::data::deepmimic
