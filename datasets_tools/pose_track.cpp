#include "datasets_tools/pose_track.h"

#include <cmath>

#include "datasets_tools/errors.h"
#include "datasets_tools/limits.h"

namespace posebench::data {

PoseTrack resample_track(const Clip& clip, const JointMap& map, double rate_hz, int skip_frames) {
  if (!(rate_hz > 0.0)) throw DataError(clip.source + ": resampling rate must be positive");
  if (!(clip.frame_time > 0.0)) throw DataError(clip.source + ": frame time must be positive");
  if (clip.frames - skip_frames < 2)
    throw DataError(clip.source + ": only " + std::to_string(clip.frames) + " frames, " +
                    std::to_string(skip_frames) + " of them T-pose lead-in: too short to use");
  const int nj = clip.skeleton.size();
  const double out_dt = 1.0 / rate_hz;
  const double span = (clip.frames - 1 - skip_frames) * clip.frame_time;  // seconds after the skip
  // Checked in double before the cast: a long clip at a high rate must be an error, not a wrapped int.
  const double n_out_d = std::floor(span / out_dt + 1e-9) + 1;
  if (!(n_out_d <= static_cast<double>(limits::kMaxFrames)))
    throw DataError(clip.source + ": resampling " + std::to_string(span) + " s at " + std::to_string(rate_hz) +
                    " Hz gives more than the limit of " + std::to_string(limits::kMaxFrames) + " frames");
  const int n_out = static_cast<int>(n_out_d);

  PoseTrack track;
  track.dt = out_dt;
  track.positions.resize(n_out);
  track.source_frame.resize(n_out);
  WorldPose pose;
  pose.position.resize(nj);
  pose.orientation.resize(nj);
  for (int k = 0; k < n_out; ++k) {
    const double s = skip_frames + k * out_dt / clip.frame_time;  // fractional source frame
    int i0 = static_cast<int>(std::floor(s + 1e-9));
    double a = s - i0;
    if (i0 >= clip.frames - 1) { i0 = clip.frames - 1; a = 0.0; }
    if (a < 1e-9) a = 0.0;
    const int i1 = a > 0.0 ? i0 + 1 : i0;
    for (int j = 0; j < nj; ++j) {
      Eigen::Quaterniond q = clip.rotation(i0, j);
      Eigen::Vector3d t = clip.translation(i0, j);
      if (a > 0.0) {
        q = q.slerp(a, clip.rotation(i1, j));
        t = (1.0 - a) * t + a * clip.translation(i1, j);
      }
      const int parent = clip.skeleton.joints[j].parent;
      if (parent < 0) {
        pose.position[j] = t;
        pose.orientation[j] = q;
      } else {
        pose.position[j] = pose.position[parent] + pose.orientation[parent] * t;
        pose.orientation[j] = pose.orientation[parent] * q;
      }
    }
    canonical_positions(pose, map, track.positions[k].data());
    track.source_frame[k] = static_cast<int>(std::lround(s));
  }
  return track;
}

Array2D<float> track_features(const PoseTrack& track, const FeatureOptions& options) {
  const int d = feature_dim(options);
  Array2D<float> out(track.size(), d);
  for (int k = 0; k < track.size(); ++k) {
    const Eigen::Vector3d* prev = nullptr;
    const Eigen::Vector3d* cur = track.positions[k].data();
    if (options.velocities()) {
      if (track.size() < 2) throw DataError("track_features: velocities need at least 2 frames");
      // Backward difference; the first frame borrows the forward one (same pair as frame 1).
      if (k > 0) {
        prev = track.positions[k - 1].data();
      } else {
        // Forward difference expressed in frame 0's aligned frame: v = (p1 - p0) / dt.
        std::array<Eigen::Vector3d, kCanonicalJoints> back;
        for (int j = 0; j < kCanonicalJoints; ++j) back[j] = 2.0 * cur[j] - track.positions[1][j];
        pose_features(cur, back.data(), track.dt, options, out.row(k));
        continue;
      }
    }
    pose_features(cur, prev, track.dt, options, out.row(k));
  }
  return out;
}

KeyframeResult extract_keyframes(const float* rows, std::int64_t n, std::int64_t d, double tau) {
  KeyframeResult r;
  if (n <= 0) return r;
  if (tau <= 0.0) {
    r.kept.resize(static_cast<std::size_t>(n));
    for (std::int64_t i = 0; i < n; ++i) r.kept[i] = static_cast<int>(i);
    return r;
  }
  r.kept.push_back(0);
  const float* last = rows;
  for (std::int64_t i = 1; i < n; ++i) {
    const float* x = rows + i * d;
    double s = 0.0;
    for (std::int64_t c = 0; c < d; ++c) {
      const double diff = double(x[c]) - double(last[c]);
      s += diff * diff;
    }
    const double dist = std::sqrt(s);
    if (dist > tau) {
      r.kept.push_back(static_cast<int>(i));
      last = x;
    } else if (dist > r.max_error) {
      r.max_error = dist;
    }
  }
  return r;
}

}  // namespace posebench::data
