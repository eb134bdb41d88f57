// What every step of a transition reads: the pose database's searched rows, the ragdoll's character,
// its joint map and the database's feature options, the run's settings, and the clips the ragdoll plays
// (read on first use). Built once per run; the step functions (handoff.h, settle_blend.h) take it const.
//
// Rows: only rows whose source the ragdoll can play are searched: DeepMimic clips, and in a ragdoll database
// (ragdoll-all ...) the BVH clips retargeted onto the character;
// with TransitionConfig::window > 1 each searched row is `window` consecutive poses of one clip, oldest
// first (rows without enough evenly spaced predecessors are left out).
// Lifetimes: the database is kept by reference and must outlive the context.
// Threads: not thread-safe (the clip cache fills on first use from const calls).
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "bench/pipeline/playback.h"
#include "bench/pipeline/transition_types.h"
#include "datasets_tools/database.h"
#include "datasets_tools/deepmimic.h"
#include "datasets_tools/joint_map.h"

namespace posebench::pipeline {

/// The clips the ragdoll plays, read on first use and kept for the run: a DeepMimic motion from the data
/// directory, or a ragdoll database's retargeted BVH clip as its builder made it (data::source_clip_retargeted),
/// which plays at the database rate and does not loop.
class ClipCache {
 public:
  /// `manifest` (the database's) says which sources are retargeted; kept by pointer, must outlive the cache.
  ClipCache(std::string data_dir, const data::deepmimic::Character& character, const nlohmann::json& manifest)
      : data_dir_(std::move(data_dir)), character_(&character), manifest_(&manifest) {}
  /// The player of the clip at `rel_path` (relative to the data directory); throws if it does not read.
  const ClipPlayer& get(const std::string& rel_path) const;
  /// The player's frame that holds source frame `source_frame` (file numbering, as frames.npy records it)
  /// of the clip at `rel_path`: the same number for a DeepMimic motion; for a retargeted clip the first
  /// frame resampled from it (the nearest when none was). Throws as get() does.
  int frame_of(const std::string& rel_path, int source_frame) const;

 private:
  struct Entry {
    std::unique_ptr<ClipPlayer> player;
    std::vector<int> source_frame;  // retargeted clips: per player frame, its source frame (non-decreasing)
  };
  const Entry& entry(const std::string& rel_path) const;
  std::string data_dir_;
  const data::deepmimic::Character* character_;
  const nlohmann::json* manifest_;
  mutable std::map<std::string, Entry> entries_;  // by path
};

struct TransitionContext {
  /// Throws if the database has no playable rows, if its dim disagrees with its feature options, or
  /// if the window cannot be built (see the file comment).
  TransitionContext(const data::PoseDatabase& db, const std::string& data_dir, TransitionConfig config);
  TransitionContext(const TransitionContext&) = delete;
  TransitionContext& operator=(const TransitionContext&) = delete;

  const data::PoseDatabase& db;
  std::string data_dir;
  TransitionConfig config;
  data::deepmimic::Character character;
  data::JointMap map;
  data::FeatureOptions features;
  double db_rate = 30;
  int dim = 0;       ///< searched width (window · feat_dim)
  int feat_dim = 0;  ///< one pose's features
  std::vector<float> rows;                ///< searched rows, row_count() × dim, row-major
  std::vector<std::int64_t> row_db;       ///< searched row -> database row
  std::vector<std::string> clip_paths;    ///< database clip index -> relative path
  ClipCache clips;

  search::MatrixView searched() const { return {rows.data(), row_count(), dim}; }
  std::int64_t row_count() const { return static_cast<std::int64_t>(row_db.size()); }
  const ClipPlayer& player(const std::string& rel_path) const { return clips.get(rel_path); }
  /// Clip (database clip index) and frame of a searched row, the frame in that clip's player (ClipCache::frame_of).
  std::pair<int, int> row_source(std::int64_t row) const;
  /// Per searched row: its clip and time (s): what rank(r=R) needs. A DeepMimic row's is its player time; a
  /// retargeted row's its source frame's time in the file (read from the manifest, so that the ladder does
  /// not retarget every clip of a big database; within a frame of the source's of the player time).
  std::vector<int> row_clips() const;
  std::vector<double> row_times_s() const;
  /// The ragdoll's total mass (kg).
  double body_mass() const;
};

/// The ragdoll's 16 canonical joint positions (world, m).
CanonPose canonical_of(const TransitionContext& ctx, const Ragdoll& r);
/// One pose's feature row (feat_dim floats) through data::pose_features, the database's own feature
/// function; velocities, when the database has them, from the rigid-body point velocities.
std::vector<float> features_of(const TransitionContext& ctx, const Ragdoll& r);
/// The windowed query from stream rows (feat_dim each, oldest first): the last `window` rows, the first
/// repeated when there are fewer.
std::vector<float> window_query(const TransitionContext& ctx, const std::vector<float>& stream);
/// Root velocity (m/s) of the clip `player` plays at its frame `frame`, in that pose's heading frame
/// (data::align_frame: its facing yaw removed): the root joint's central difference over one frame, one-sided
/// at the clip's ends.
Eigen::Vector3d clip_root_velocity(const TransitionContext& ctx, const ClipPlayer& player, int frame);
/// The ragdoll's root joint velocity (m/s, from its rigid-body velocities) in its heading frame.
Eigen::Vector3d ragdoll_root_velocity(const TransitionContext& ctx, const Ragdoll& r);
/// Brute force's distance from `q` (dim floats) to its nearest searched row (feature units).
double exact_best(const TransitionContext& ctx, const std::vector<float>& q);
/// Distance from `q` to searched row `row`, computed as exact_best computes it (so the nearest row's is
/// exact_best's, bit for bit); NaN for a row out of range.
double row_distance(const TransitionContext& ctx, const std::vector<float>& q, std::int64_t row);

}  // namespace posebench::pipeline
