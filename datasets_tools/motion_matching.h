// Motion-matching features: the vector games search every few frames (Holden's open Motion-Matching code,
// database.h, followed from its description), as a second feature kind beside the seed's 16-joint pose.
//
// Per frame, in the frame's body-aligned frame (features.h's root alignment: the root's ground position,
// facing from the hip and shoulder lines; Holden uses a "simulation bone" of his controller, which mocap
// alone does not have):
//   foot_positions        l_ankle, r_ankle positions (x, y, z)                       6  m
//   foot_velocities       their velocities (backward difference of world positions)  6  m/s
//   hip_velocity          the root's velocity                                        3  m/s
//   trajectory_positions  the root's ground position (x, z) 1/3, 2/3 and 1 s ahead    6  m
//   trajectory_directions the facing direction (x, z) at the same times              6  unit vectors
// 27 columns. The times are Holden's 20, 40 and 60 frames at 60 Hz; at another rate they are rounded to
// whole frames. The future is taken within the clip, clamped at its last frame (a clip's end holds still).
// Normalisation (over the base rows, then applied to every query): per block, each column minus its mean,
// divided by the block's standard deviation (the square root of its columns' mean variance, as Holden's
// normalize_feature) and multiplied by the block's weight, so a block's weight is its share of the distance
// whatever its units. Holden's default weights: feet positions 0.75, velocities 1, hip velocity 1,
// trajectory positions 1, directions 1.5.
// Threads: pure functions.
#pragma once

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "datasets_tools/features.h"
#include "datasets_tools/npy.h"
#include "datasets_tools/pose_track.h"

namespace posebench::data {

constexpr int kMotionMatchingDims = 27;

/// The blocks in column order, with Holden's default weights.
const std::vector<FeatureBlock>& motion_matching_blocks();
/// The layout with `weights` (block name -> weight) applied over the defaults; an unknown block name or a
/// weight that is not finite and > 1e-6 is a DataError naming it. Checks that the offsets add up to 27.
FeatureLayout motion_matching_layout(const std::map<std::string, double>& weights);

/// n × 27 raw (unnormalised) features of a track at its rate. Throws DataError for fewer than 2 frames.
Array2D<float> motion_matching_raw(const PoseTrack& track);

/// Per column: normalised = (raw - mean) * factor, factor = weight / block standard deviation.
struct Normalisation {
  std::vector<float> mean, factor;
  void apply(float* row) const;
  nlohmann::json to_json() const;
  /// The inverse of to_json (a manifest's "normalisation"); a DataError naming `where` unless it holds
  /// 27 finite means and 27 finite factors > 0.
  static Normalisation from_json(const nlohmann::json& j, const std::string& where);
};
/// Fitted over `raw` (the base rows). A block without variance (e.g. every clip standing still) is a
/// DataError naming it: its columns would divide by zero.
Normalisation fit_normalisation(const Array2D<float>& raw, const FeatureLayout& layout);

/// Moves the desired trajectory of one normalised row: each future position (x, z at 1/3, 2/3 and 1 s) by
/// `dpos_m[0..5]` metres and each future direction turned by `dangle_rad[0..2]` about +y, in raw units
/// (then normalised again with `z`). The feet and hip columns are untouched.
void move_trajectory(float* row, const Normalisation& z, const double* dpos_m, const double* dangle_rad);

/// A player who does not follow the data exactly: the desired trajectory of a query stream is the clip's
/// own future plus noise, stationary N(0, sigma^2) at every frame in each of the 6 position offsets and 3
/// direction angles, correlated over `tau_s`:
///   smooth (default): white noise low-passed twice with time constant tau_s (an Ornstein-Uhlenbeck
///     process through one more first-order stage), rescaled to sigma. Its frame-to-frame change shrinks
///     with the frame time, as a stick's desired path does once a game's spring has smoothed it (Holden's
///     controller drives the desired velocity through a critically damped spring);
///   rough: the Ornstein-Uhlenbeck process itself, whose changes shrink only with the square root of the
///     frame time (a jittery stick);
///   tau_s = 0: every frame drawn afresh (the worst case for a warm start).
struct TrajectoryNoise {
  double position_m = 0.1;
  double direction_deg = 10.0;
  double tau_s = 0.5;
  bool smooth = true;
  std::uint64_t seed = 1;
  nlohmann::json to_json() const;
};
/// Adds `noise` to the time-ordered rows of one clip at `rate_hz` (normalised with `z`), drawn from a
/// generator seeded by noise.seed and `stream_seed` (e.g. a hash of the clip's path, so a clip's noise does
/// not depend on which other clips are streamed).
void add_trajectory_noise(Array2D<float>& rows, const Normalisation& z, double rate_hz, const TrajectoryNoise& noise,
                          std::uint64_t stream_seed);

}  // namespace posebench::data
