#include "datasets_tools/motion_matching.h"

#include <algorithm>
#include <cmath>

#include "datasets_tools/errors.h"
#include "datasets_tools/limits.h"

namespace posebench::data {

namespace {

constexpr double kTrajectorySeconds[3] = {20.0 / 60.0, 40.0 / 60.0, 60.0 / 60.0};  // Holden's 20/40/60 frames at 60 Hz

}  // namespace

const std::vector<FeatureBlock>& motion_matching_blocks() {
  static const std::vector<FeatureBlock> blocks = {
      {"foot_positions", 0, 6, 0.75, "m"},        {"foot_velocities", 6, 6, 1.0, "m/s"},
      {"hip_velocity", 12, 3, 1.0, "m/s"},         {"trajectory_positions", 15, 6, 1.0, "m"},
      {"trajectory_directions", 21, 6, 1.5, "unit"}};
  return blocks;
}

FeatureLayout motion_matching_layout(const std::map<std::string, double>& weights) {
  FeatureLayout layout;
  layout.blocks = motion_matching_blocks();
  for (const auto& [block_name, w] : weights) {
    const std::string name = block_name;  // a structured binding cannot be captured before C++20 (clang 14)
    auto it = std::find_if(layout.blocks.begin(), layout.blocks.end(), [&](const FeatureBlock& b) { return b.name == name; });
    if (it == layout.blocks.end()) {
      std::string list;
      for (const auto& b : motion_matching_blocks()) list += (list.empty() ? "" : ", ") + b.name;
      throw DataError("motion-matching weight for an unknown block '" + name + "'; the blocks are " + list);
    }
    if (!(w > limits::kMinScale) || !std::isfinite(w))
      throw DataError("motion-matching weight of '" + name + "' must be a finite number above 1e-6, got " + std::to_string(w));
    it->weight = w;
  }
  int offset = 0;
  for (const auto& b : layout.blocks) {
    if (b.offset != offset) throw DataError("motion-matching layout: block '" + b.name + "' does not start where the previous ends");
    offset += b.size;
  }
  if (offset != kMotionMatchingDims) throw DataError("motion-matching layout: blocks do not add up to 27 columns");
  layout.dim = offset;
  return layout;
}

Array2D<float> motion_matching_raw(const PoseTrack& track) {
  const int n = track.size();
  if (n < 2) throw DataError("motion-matching features need at least 2 frames of a clip");
  int ahead[3];
  for (int i = 0; i < 3; ++i) ahead[i] = static_cast<int>(std::lround(kTrajectorySeconds[i] / track.dt));
  std::vector<AlignFrame> frames(static_cast<std::size_t>(n));
  for (int t = 0; t < n; ++t) frames[t] = align_frame(track.positions[t].data());
  Array2D<float> out(n, kMotionMatchingDims);
  for (int t = 0; t < n; ++t) {
    const AlignFrame& a = frames[t];
    const auto& p = track.positions[t];
    // Backward difference; the first frame borrows the forward one (features.h's rule for velocities).
    const auto& before = track.positions[t > 0 ? t - 1 : 0];
    const auto& after = track.positions[t > 0 ? t : 1];
    float* row = out.row(t);
    int c = 0;
    for (int j : {kLAnkle, kRAnkle}) {
      const Eigen::Vector3d local = a.to_local(p[j]);
      for (int k = 0; k < 3; ++k) row[c++] = static_cast<float>(local[k]);
    }
    for (int j : {kLAnkle, kRAnkle, kRoot}) {
      const Eigen::Vector3d v = a.rotation * (after[j] - before[j]) / track.dt;
      for (int k = 0; k < 3; ++k) row[c++] = static_cast<float>(v[k]);
    }
    for (int i = 0; i < 3; ++i) {
      const AlignFrame& f = frames[std::min(n - 1, t + ahead[i])];
      const Eigen::Vector3d at = a.to_local(f.origin);
      row[c++] = static_cast<float>(at.x());
      row[c++] = static_cast<float>(at.z());
    }
    for (int i = 0; i < 3; ++i) {
      const AlignFrame& f = frames[std::min(n - 1, t + ahead[i])];
      const Eigen::Vector3d dir = a.rotation * Eigen::Vector3d(std::sin(f.yaw), 0.0, std::cos(f.yaw));
      row[c++] = static_cast<float>(dir.x());
      row[c++] = static_cast<float>(dir.z());
    }
  }
  return out;
}

void Normalisation::apply(float* row) const {
  for (std::size_t c = 0; c < mean.size(); ++c) row[c] = (row[c] - mean[c]) * factor[c];
}

nlohmann::json Normalisation::to_json() const { return {{"mean", mean}, {"factor", factor}}; }

Normalisation fit_normalisation(const Array2D<float>& raw, const FeatureLayout& layout) {
  if (raw.cols != layout.dim) throw DataError("normalisation: rows of " + std::to_string(raw.cols) + " columns, layout of " +
                                              std::to_string(layout.dim));
  if (raw.rows < 2) throw DataError("normalisation: at least 2 base rows are needed");
  Normalisation z;
  z.mean.assign(static_cast<std::size_t>(raw.cols), 0.f);
  z.factor.assign(static_cast<std::size_t>(raw.cols), 0.f);
  std::vector<double> mean(static_cast<std::size_t>(raw.cols), 0.0), var(mean.size(), 0.0);
  for (std::int64_t i = 0; i < raw.rows; ++i)
    for (std::int64_t c = 0; c < raw.cols; ++c) mean[c] += raw(i, c);
  for (double& m : mean) m /= static_cast<double>(raw.rows);
  for (std::int64_t i = 0; i < raw.rows; ++i)
    for (std::int64_t c = 0; c < raw.cols; ++c) var[c] += (raw(i, c) - mean[c]) * (raw(i, c) - mean[c]);
  for (double& v : var) v /= static_cast<double>(raw.rows);
  for (const auto& b : layout.blocks) {
    double mean_var = 0;
    for (int c = b.offset; c < b.offset + b.size; ++c) mean_var += var[c] / b.size;
    const double sd = std::sqrt(mean_var);
    if (!(sd > 1e-9))
      throw DataError("motion-matching block '" + b.name + "' has no variance over the base (every row the same); "
                      "nothing to normalise it by");
    for (int c = b.offset; c < b.offset + b.size; ++c) {
      z.mean[c] = static_cast<float>(mean[c]);
      z.factor[c] = static_cast<float>(b.weight / sd);
    }
  }
  return z;
}

}  // namespace posebench::data
