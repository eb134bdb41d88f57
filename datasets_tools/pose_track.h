// From a Clip to database rows: skip the T-pose lead-in, resample to the database rate, take the 16
// canonical world positions, compute features, and keep keyframes.
//
// Resampling interpolates the LOCAL transforms (slerp of each joint's rotation, lerp of its translation)
// between the two source frames around each output time, then runs forward kinematics. Interpolating
// world positions instead would shorten limbs mid-swing (a chord of the arc the joint travels), most
// visibly when upsampling DeepMimic's 16-30 Hz clips; slerping local rotations keeps every bone its true
// length and costs the same, as FK runs only on output frames.
// Threads: pure functions; clips are processed in parallel by the database builder.
#pragma once

#include <array>
#include <vector>

#include "datasets_tools/features.h"
#include "datasets_tools/joint_map.h"
#include "datasets_tools/npy.h"
#include "datasets_tools/skeleton.h"

namespace posebench::data {

/// Canonical positions of a clip at a uniform rate.
struct PoseTrack {
  double dt = 0.0;                                                ///< seconds between frames
  std::vector<std::array<Eigen::Vector3d, kCanonicalJoints>> positions;  ///< per frame, world, metres
  std::vector<int> source_frame;  ///< per frame: nearest source frame index in the clip (file numbering)
  int size() const { return static_cast<int>(positions.size()); }
};

/// Resamples `clip` from source frame `skip_frames` on, at `rate_hz` (output frame k is at
/// source time (skip_frames * frame_time + k / rate_hz), as long as that is within the clip).
/// Throws DataError (naming clip.source) if fewer than 2 source frames remain after skipping or rate <= 0.
PoseTrack resample_track(const Clip& clip, const JointMap& map, double rate_hz, int skip_frames);

/// n × feature_dim(options) features of a track. Velocities use backward differences at the track rate
/// (the first frame uses its forward difference, so every row has a velocity).
Array2D<float> track_features(const PoseTrack& track, const FeatureOptions& options);

/// Keyframe extraction (the seed's data reduction): walks the rows in order, keeps row 0, then keeps a
/// row when its Euclidean distance to the LAST KEPT row exceeds tau. Every dropped row is therefore
/// within tau of a kept row (the one before it), which bounds the error a search over kept rows adds.
struct KeyframeResult {
  std::vector<int> kept;   ///< row indices, ascending
  double max_error = 0.0;  ///< max over dropped rows of the distance to the kept row that covers them
};
/// tau <= 0 keeps every row (max_error 0).
KeyframeResult extract_keyframes(const float* rows, std::int64_t n, std::int64_t d, double tau);

}  // namespace posebench::data
