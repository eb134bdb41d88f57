#include "datasets_tools/motion_matching.h"

#include <algorithm>
#include <cmath>

#include "datasets_tools/errors.h"
#include "datasets_tools/limits.h"
#include "search/random.h"

namespace posebench::data {

namespace {

constexpr double kPi = 3.14159265358979323846;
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

Normalisation Normalisation::from_json(const nlohmann::json& j, const std::string& where) {
  Normalisation z;
  const auto column = [&](const char* key, std::vector<float>& out, bool positive) {
    if (!j.is_object() || !j.contains(key) || !j[key].is_array() || j[key].size() != kMotionMatchingDims)
      throw DataError(where + ": normalisation." + key + " must be a list of " + std::to_string(kMotionMatchingDims) +
                      " numbers");
    for (const auto& v : j[key]) {
      const double x = v.is_number() ? v.get<double>() : std::nan("");
      if (!std::isfinite(x) || (positive && !(x > 0)))
        throw DataError(where + ": normalisation." + key + " holds " + v.dump() + ", expected a finite number" +
                        (positive ? " > 0" : ""));
      out.push_back(static_cast<float>(x));
    }
  };
  column("mean", z.mean, false);
  column("factor", z.factor, true);
  return z;
}

void move_trajectory(float* row, const Normalisation& z, const double* dpos_m, const double* dangle_rad) {
  const auto raw = [&](int c) { return static_cast<double>(row[c]) / z.factor[c] + z.mean[c]; };
  const auto set = [&](int c, double v) { row[c] = static_cast<float>((v - z.mean[c]) * z.factor[c]); };
  for (int c = 15; c < 21; ++c) set(c, raw(c) + dpos_m[c - 15]);
  for (int i = 0; i < 3; ++i) {
    const int c = 21 + 2 * i;
    const double x = raw(c), y = raw(c + 1), t = dangle_rad[i];
    set(c, std::cos(t) * x - std::sin(t) * y);
    set(c + 1, std::sin(t) * x + std::cos(t) * y);
  }
}

nlohmann::json TrajectoryNoise::to_json() const {
  return {{"position_m", position_m}, {"direction_deg", direction_deg}, {"tau_s", tau_s}, {"smooth", smooth}, {"seed", seed},
          {"model", tau_s == 0 ? "independent per frame"
                    : smooth   ? "Gaussian, white noise low-passed twice (time constant tau_s), stationary sigma"
                               : "Ornstein-Uhlenbeck (time constant tau_s), stationary sigma"}};
}

void add_trajectory_noise(Array2D<float>& rows, const Normalisation& z, double rate_hz, const TrajectoryNoise& noise,
                          std::uint64_t stream_seed) {
  if (rows.cols != kMotionMatchingDims)
    throw DataError("trajectory noise: rows of " + std::to_string(rows.cols) + " columns, motion matching has 27");
  if (!(rate_hz > 0) || !(noise.position_m >= 0) || !(noise.direction_deg >= 0) || !(noise.tau_s >= 0))
    throw DataError("trajectory noise: the rate must be > 0 and sigma and tau >= 0");
  search::random::SplitMix64 g(noise.seed * 0x9E3779B97F4A7C15ULL ^ stream_seed);
  const double deg = kPi / 180.0;
  const double sigma[9] = {noise.position_m, noise.position_m, noise.position_m, noise.position_m,
                           noise.position_m, noise.position_m, noise.direction_deg * deg,
                           noise.direction_deg * deg, noise.direction_deg * deg};
  // Stage 1, exact discretisation of Ornstein-Uhlenbeck: u' = a u + sqrt(1 - a^2) n keeps N(0, 1).
  // Stage 2 (smooth): v' = a v + (1 - a) u, whose stationary variance is (1 + a^2) / (1 + a)^2: rescaled
  // by its inverse square root. Both start at rest and run 10 time constants before the clip's first
  // frame, so the first frame is (to a^(20 tau rate)) stationary like every other.
  const double a = noise.tau_s > 0 ? std::exp(-1.0 / (rate_hz * noise.tau_s)) : 0.0, b = std::sqrt(1 - a * a);
  const double scale = noise.smooth ? (1 + a) / std::sqrt(1 + a * a) : 1.0;
  double u[9] = {}, v[9] = {}, x[9];
  const auto step = [&] {
    for (int i = 0; i < 9; ++i) {
      u[i] = a * u[i] + b * search::random::normal(g);
      v[i] = a * v[i] + (1 - a) * u[i];
    }
  };
  const std::int64_t warm_up = noise.tau_s > 0 ? static_cast<std::int64_t>(std::ceil(10 * noise.tau_s * rate_hz)) : 0;
  for (std::int64_t t = 0; t < warm_up; ++t) step();
  for (std::int64_t t = 0; t < rows.rows; ++t) {
    step();
    for (int i = 0; i < 9; ++i) x[i] = sigma[i] * (noise.smooth && noise.tau_s > 0 ? scale * v[i] : u[i]);
    move_trajectory(rows.row(t), z, x, x + 6);
  }
}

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
