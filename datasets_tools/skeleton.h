// The common in-memory form of a mocap clip, whatever file it came from (BVH, DeepMimic JSON), and
// forward kinematics over it. Readers produce a Clip; everything downstream (joint maps, features,
// the ragdoll's kinematic playback) consumes one.
//
// Units: metres (readers normalise their file's units), seconds, radians; y is up.
// Conventions: joints are stored parents-first (parent index < own index; the root has parent -1).
//   A joint's world transform is parent_world * Translate(local_translation) * Rotate(local_rotation).
//   local_translation is the skeleton OFFSET unless the file animates it (BVH position channels
//   *replace* the offset; they are not added to it).
#pragma once

#include <Eigen/Geometry>
#include <string>
#include <vector>

namespace posebench::data {

struct Joint {
  std::string name;
  int parent = -1;                          ///< index into Skeleton::joints, -1 for the root
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();  ///< rest translation from the parent, metres
  bool end_site = false;                    ///< a BVH End Site / a point with no rotation of its own
};

struct Skeleton {
  std::vector<Joint> joints;

  int size() const { return static_cast<int>(joints.size()); }
  /// Index of the joint called `name`, or -1.
  int find(const std::string& name) const;
};

/// One clip: per-frame local transforms of every joint, frames × joints, row-major by frame.
struct Clip {
  std::string source;        ///< the file it came from (for messages and manifests)
  std::string family;        ///< skeleton family, e.g. "cmu-daz", "bandai", "deepmimic"
  Skeleton skeleton;
  double frame_time = 0.0;   ///< seconds per frame (> 0)
  int frames = 0;
  std::vector<Eigen::Quaterniond> local_rotation;    ///< frames × joints
  std::vector<Eigen::Vector3d> local_translation;    ///< frames × joints, metres

  const Eigen::Quaterniond& rotation(int frame, int joint) const {
    return local_rotation[static_cast<std::size_t>(frame) * skeleton.size() + joint];
  }
  const Eigen::Vector3d& translation(int frame, int joint) const {
    return local_translation[static_cast<std::size_t>(frame) * skeleton.size() + joint];
  }
  double rate_hz() const { return 1.0 / frame_time; }
};

/// World pose of every joint at one frame.
struct WorldPose {
  std::vector<Eigen::Vector3d> position;       ///< per joint, metres
  std::vector<Eigen::Quaterniond> orientation; ///< per joint, world frame
};

/// Forward kinematics of one frame.
WorldPose forward_kinematics(const Clip& clip, int frame);

/// World positions of every joint for every frame: frames × joints.
std::vector<Eigen::Vector3d> forward_kinematics_positions(const Clip& clip);

}  // namespace posebench::data
