// Reader for the DeepMimic humanoid3d character and motion files (../shared/mocap/deepmimic).
//
// Character file (JSON): "Skeleton.Joints" (type none/spherical/revolute/fixed, parent, attach offset and
// attach rotation in the parent's frame, joint limits, torque limit) and "BodyDefs" (one rigid body per
// joint: shape, size parameters, mass, offset of the body centre in its joint's frame). That is a complete
// ragdoll; bench/pipeline builds its ODE model from a Character.
//
// Motion file (JSON): {"Loop": "wrap"|"none", "Frames": [[dt, root_pos(3), root_quat(4: w x y z),
// then per non-root joint in file order: 4 numbers (w x y z) for a spherical joint, 1 angle (radians) for a
// revolute joint, nothing for a fixed joint], ...]}. `dt` is the duration of that frame (time to the next
// one); the last frame's dt is 0 in these files and is ignored.
//
// Conventions (DeepMimic's, kept): metres, radians, y up; at identity rotations the character faces +x
// and its right side is +z. A revolute joint rotates about its joint frame's z axis (knees bend with a
// negative angle, elbows with a positive one). A joint's world transform is
//   parent_world * Translate(attach) * Rotate(attach_rotation) * Rotate(joint rotation).
//
// Clip output (datasets_tools/skeleton.h): family "deepmimic", the 15 file joints in file order (names as
// in the file: root chest neck right_hip right_knee right_ankle right_shoulder right_elbow right_wrist
// left_hip ...), then one virtual point joint "head" (index 15, parent neck, end_site) at the neck body's
// centre — the neck body is the head sphere, 0.175 m above the neck joint in the neck frame — so the
// canonical joint maps find a head. local_translation: the root's world position for the root, the attach
// offset for every other joint. local_rotation: the root's world orientation, the spherical joint's
// quaternion, AngleAxis(angle, z) for revolute joints, identity for fixed joints (each pre-multiplied by
// the attach rotation, which is identity in humanoid3d).
//
// Frame timing: frame_time = the clip's most common dt. A clip whose per-frame dt varies by more than
// 1 % (humanoid3d_roll has one doubled frame) is resampled at that rate: root position lerped, rotations
// slerped between the two bracketing file frames, so every Clip has a uniform rate.
//
// Errors: every problem (missing file, malformed JSON, missing key, wrong row length for the character,
// non-finite number, dt <= 0 on a frame that is not the last, zero-length quaternion, unknown joint type
// or shape, parent after child) throws DeepMimicError naming the file, and the frame / joint / body
// where it was found.
// Threads: all functions are pure (no shared state); call them from any thread.
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <stdexcept>
#include <string>
#include <vector>

#include "datasets_tools/errors.h"
#include "datasets_tools/skeleton.h"

namespace posebench::data::deepmimic {

/// A DataError, so database builds that skip bad clips catch it like any reader's error.
class DeepMimicError : public DataError {
 public:
  using DataError::DataError;
};

enum class JointType { Root, Spherical, Revolute, Fixed };  ///< Root = the file's "none" (free root)
enum class Shape { Sphere, Capsule, Box };

const char* to_string(JointType t);
const char* to_string(Shape s);

struct JointDef {
  std::string name;
  JointType type = JointType::Fixed;
  int parent = -1;                                   ///< index into Character::joints, -1 for the root
  Eigen::Vector3d attach = Eigen::Vector3d::Zero();  ///< offset from the parent joint, parent frame, m
  Eigen::Quaterniond attach_rotation = Eigen::Quaterniond::Identity();  ///< from AttachTheta{X,Y,Z}
  /// Limits, radians. Spherical: per axis x, y, z of the joint frame (DeepMimic's LimLow0..2/LimHigh0..2);
  /// revolute: [0] only (about z). Root and fixed joints: low > high in the file, meaning "none".
  std::array<double, 3> lim_low{0, 0, 0};
  std::array<double, 3> lim_high{0, 0, 0};
  double torque_limit = 0.0;  ///< N·m, per joint (0: unactuated — root, wrists)
  bool end_effector = false;
  double diff_weight = 0.0;

  /// Number of motion-file values this joint takes (root 7, spherical 4, revolute 1, fixed 0).
  int motion_values() const;
};

struct BodyDef {
  std::string name;
  Shape shape = Shape::Sphere;
  double mass = 0.0;                                 ///< kg
  Eigen::Vector3d attach = Eigen::Vector3d::Zero();  ///< body centre in its joint's frame, m
  Eigen::Quaterniond attach_rotation = Eigen::Quaterniond::Identity();
  /// DeepMimic's Param0..2, metres: sphere {diameter, -, -}; capsule {diameter, cylinder height along
  /// the body's y axis (end caps excluded), -}; box {size x, size y, size z}.
  std::array<double, 3> param{0, 0, 0};
  int col_group = 1;
  bool enable_fall_contact = false;  ///< DeepMimic's "this body touching the ground means a fall"
};

/// A parsed character: joints in file order (parents first) and bodies[i] attached to joints[i].
struct Character {
  std::string source;  ///< file it came from
  std::vector<JointDef> joints;
  std::vector<BodyDef> bodies;

  int size() const { return static_cast<int>(joints.size()); }
  int find(const std::string& name) const;  ///< joint index or -1
  /// Values per motion-file row, dt included (44 for humanoid3d).
  int motion_row_length() const;
  /// The Clip skeleton: the file joints, then the virtual "head" point (see the file comment).
  Skeleton skeleton() const;
  /// Index of the virtual head joint in skeleton() (== size()).
  int head_index() const { return size(); }
};

/// Reads and validates a character file. Requires one body per joint with matching names.
Character read_character(const std::string& path);
/// Same, from JSON text; `source` names it in messages.
Character parse_character(const std::string& json_text, const std::string& source);

/// Loop mode and raw timing of a motion file, for callers that care (playback wraps "wrap" clips).
struct MotionInfo {
  bool loop_wrap = false;      ///< "Loop": "wrap"
  int file_frames = 0;         ///< rows in the file
  bool resampled = false;      ///< variable dt, resampled to frame_time
};

/// Reads a motion file against `character` into a Clip (see the file comment). `info` may be nullptr.
Clip read_motion(const std::string& path, const Character& character, MotionInfo* info = nullptr);
Clip parse_motion(const std::string& json_text, const std::string& source, const Character& character,
                  MotionInfo* info = nullptr);

/// The character file in a DeepMimic folder: `<dir>/character_humanoid3d.txt` (throws if missing).
std::string character_path(const std::string& deepmimic_dir);

/// Every motion file under a DeepMimic folder (humanoid3d_*.txt at the top, long/, sie/; the character and
/// controller files excluded), sorted by relative path so callers get a stable order. A motion-file name
/// that is not a readable regular file (a folder, a dangling symlink, a symlink loop) is left out and,
/// when `dropped` is given, appended to it as (path, why).
std::vector<std::string> motion_files(const std::string& deepmimic_dir,
                                      std::vector<std::pair<std::string, std::string>>* dropped = nullptr);

/// Per-joint motion values of one Clip frame, the inverse of the reader: for the root its position and
/// quaternion, for spherical joints the local quaternion (attach rotation removed), for revolute joints
/// the angle about z (extracted with atan2, in (-pi, pi]). Used by the ragdoll to set joint targets.
struct JointState {
  Eigen::Vector3d root_position = Eigen::Vector3d::Zero();
  Eigen::Quaterniond root_rotation = Eigen::Quaterniond::Identity();
  std::vector<Eigen::Quaterniond> rotation;  ///< per character joint (identity for fixed, root = root)
  std::vector<double> angle;                 ///< per character joint (revolute only, 0 otherwise)
};
JointState joint_state(const Clip& clip, int frame, const Character& character);

}  // namespace posebench::data::deepmimic
