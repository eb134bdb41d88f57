#include "datasets_tools/skeleton.h"

namespace posebench::data {

int Skeleton::find(const std::string& name) const {
  for (int i = 0; i < size(); ++i)
    if (joints[i].name == name) return i;
  return -1;
}

WorldPose forward_kinematics(const Clip& clip, int frame) {
  const int nj = clip.skeleton.size();
  WorldPose pose;
  pose.position.resize(nj);
  pose.orientation.resize(nj);
  for (int j = 0; j < nj; ++j) {
    const int parent = clip.skeleton.joints[j].parent;
    const Eigen::Vector3d& t = clip.translation(frame, j);
    const Eigen::Quaterniond& r = clip.rotation(frame, j);
    if (parent < 0) {
      pose.position[j] = t;
      pose.orientation[j] = r;
    } else {
      pose.position[j] = pose.position[parent] + pose.orientation[parent] * t;
      pose.orientation[j] = pose.orientation[parent] * r;
    }
  }
  return pose;
}

std::vector<Eigen::Vector3d> forward_kinematics_positions(const Clip& clip) {
  const int nj = clip.skeleton.size();
  std::vector<Eigen::Vector3d> out(static_cast<std::size_t>(clip.frames) * nj);
#pragma omp parallel for schedule(static) if (clip.frames > 256)
  for (int f = 0; f < clip.frames; ++f) {
    const WorldPose pose = forward_kinematics(clip, f);
    std::copy(pose.position.begin(), pose.position.end(), out.begin() + static_cast<std::size_t>(f) * nj);
  }
  return out;
}

}  // namespace posebench::data
