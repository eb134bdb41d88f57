// The pose database on disk and in memory, and building one from the source mocap.
//
// Folder layout (schema_version 1; numpy loads every .npy as it is):
//   features.npy   float32, C order, n × d: one row per base pose (see features.h for the columns)
//   frames.npy     int32, n × 2: (clip index into manifest "sources", source frame in that file)
//   manifest.json  schema_version, dataset, joints (16 names), feature layout by block, dim, rate_hz,
//                  units, options (the DatabaseSpec), sources [{path, sha256, bytes, frames, family,
//                  role: "base"|"heldout", rate_hz, frames_used, frames_kept}], features_sha256,
//                  keyframes {tau, kept, total, max_error}, skipped [{path, error}], build_seconds
//   queries/<set>/queries.npy  float32 m × d
//   queries/<set>/frames.npy   int32 m × 2 (clip, source frame); -1 where a query has none
//   queries/<set>/gt_ids.npy   int64 m × 100, exact neighbours in the base (row indices), ascending
//                              distance, padded -1 when n < 100
//   queries/<set>/gt_dists.npy float32 m × 100, TRUE Euclidean distances (+inf padding)
//   queries/<set>/meta.json    {set, m, k, seed, sigma (perturbed), description}
// Your own mocap (DatabaseSpec::source_dir): the manifest's data_dir is that folder, sources and inputs
//   are relative to it, and "joint_map" records {path, sha256, map} of the joint-map file when one was used.
// Sets: "heldout" (frames of held-out clips: every eighth USABLE clip in path order, never in the base)
//       and "perturbed" (base poses plus Gaussian noise of sigma metres on the position columns, seeded).
//       A set is written only when asked for (holdout_every and heldout_queries > 0; perturbed_queries
//       > 0); one that is asked for but would be empty is a DataError naming the dataset.
// Skipped: clips that failed to read and every path discovery dropped (a *.bvh folder, a dangling
//       symlink, a symlink loop, an unusable DeepMimic character and its clips), with the reason; each
//       is also reported through `progress`.
// Source frame: the index in the original file of the source frame nearest the resampled time
//       (time = frame * that file's frame time); the database's own frame times are rate_hz.
// Atomicity: write_database writes into "<path>.tmp-<pid>" beside the target and renames it in
//       place, so a database folder is complete or absent; load_database checks features_sha256.
//       ensure_database holds "<path>.lock" (flock) while building, so concurrent builders of one
//       cache entry build it once.
// Threads: load/write/build are not meant to run concurrently on the same path; a PoseDatabase is
//       immutable after loading and may be read from many threads.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "datasets_tools/features.h"
#include "datasets_tools/npy.h"
#include "datasets_tools/pose_track.h"
#include "search/index.h"

namespace posebench::data {

constexpr int kDatabaseSchemaVersion = 1;
constexpr int kGroundTruthK = 100;

/// Everything that decides a database's content. Two equal specs give byte-identical features.
struct DatabaseSpec {
  std::string name = "tiny";     ///< cmu | deepmimic | bandai | tiny | all, or your own name with source_dir
  /// Your own mocap: every *.bvh under this folder (recursively) instead of a built-in dataset. `name`
  /// must then not be a built-in database or dataset name, and be a plain folder name ([A-Za-z0-9_.-]).
  std::string source_dir;
  /// With source_dir: a joint-map file (joint_map.h, JointMapFile) that maps every clip; empty: each
  /// clip's built-in skeleton family is detected. Its sha256 is part of the hash.
  std::string joint_map;
  double rate_hz = 30.0;         ///< database frame rate; every clip is resampled to it
  double position_weight = 1.0;
  double velocity_weight = 0.0;  ///< > 0 appends the velocity block (features.h)
  double keyframe_tau = 0.0;     ///< metres in feature space; 0 keeps every resampled frame
  int holdout_every = 8;         ///< one clip in this many (path order) goes to the heldout set; 0: none
  double perturb_sigma = 0.05;   ///< metres, per position component
  int heldout_queries = 1000;    ///< at most this many heldout frames (seeded subsample)
  int perturbed_queries = 1000;
  std::uint64_t seed = 1;
  /// "pose" (the seed's 16 joints, features.h) or "motion-matching" (Holden's 27 columns, normalised over
  /// the base: motion_matching.h); only "pose" is recorded when it is the default, so specs hash as before.
  std::string feature_kind = "pose";
  std::map<std::string, double> mm_weights;  ///< motion-matching block weights over Holden's defaults
  /// Ragdoll databases only (ragdoll-cmu, -bandai, -all, -tiny: their BVH clips retargeted onto the DeepMimic
  /// character, retarget.h): also misc/Boxing_Toes.bvh (hit and going down; its origin is undocumented, and
  /// the manifest says so). Recorded only when set, so specs hash as before.
  bool with_misc = false;

  FeatureOptions features() const { return {position_weight, velocity_weight}; }
  bool motion_matching() const { return feature_kind == "motion-matching"; }
  /// Columns per row: feature_dim(features()) for pose features, 27 for motion matching.
  int dim() const;
  /// source_dir, joint_map and the map's sha256 appear only when set, so built-in specs hash as before.
  /// Reads the joint-map file (DataError naming it when unreadable).
  nlohmann::json to_json() const;
  /// 16 hex digits over every field above and the schema version: the cache folder's suffix.
  std::string hash() const;
};

struct QuerySet {
  std::string name;
  Array2D<float> queries;        ///< m × d
  Array2D<std::int32_t> frames;  ///< m × 2
  Array2D<std::int64_t> gt_ids;  ///< m × kGroundTruthK
  Array2D<float> gt_dists;       ///< m × kGroundTruthK
  nlohmann::json meta;

  search::MatrixView view() const { return {queries.data.data(), queries.rows, queries.cols}; }
};

struct PoseDatabase {
  std::string path;                  ///< folder it was loaded from ("" if built in memory only)
  nlohmann::json manifest;
  Array2D<float> features;           ///< n × d
  Array2D<std::int32_t> frames;      ///< n × 2
  std::map<std::string, QuerySet> query_sets;

  std::int64_t size() const { return features.rows; }
  std::int64_t dim() const { return features.cols; }
  /// Non-owning view for Index::build; valid while this database lives and is not modified.
  search::MatrixView view() const { return {features.data.data(), features.rows, features.cols}; }
  /// Throws DataError listing the sets present.
  const QuerySet& query_set(const std::string& name) const;
  /// manifest sources[clip].path
  std::string clip_path(int clip) const;
};

/// Loads a database folder (every query set under queries/ too unless with_queries is false).
/// Validates shapes against each other and the manifest; throws DataError naming the file.
PoseDatabase load_database(const std::string& path, bool with_queries = true);

/// Checks that `path`/features.npy hashes to the manifest's features_sha256; throws DataError naming
/// the database on a mismatch. Each file is hashed once per process: the result is remembered by
/// (device, inode, size, mtime, ctime), and forked children inherit it, so `posebench run` hashes a
/// database once in the parent instead of once per run. load_database calls it.
void verify_database_features(const std::string& path, const nlohmann::json& manifest);
void verify_database_features(const std::string& path);

/// Writes `db` to `path` atomically (see above). Fills manifest "features_sha256", "dim", "n".
/// An existing folder at `path` is replaced (the two swapped in one rename). When `path` appears while
/// this writer builds (a concurrent writer of the same database won), the finished folder is kept
/// if it holds the same features, else replaced. Stale "<path>.tmp-<pid>" folders of dead writers
/// are removed first. Every file goes through datasets_tools/durable.h.
void write_database(const std::string& path, const PoseDatabase& db);

/// Progress callback: one human-readable line per call (no newline). nullptr: quiet.
using Progress = std::function<void(const std::string& line)>;

struct BuildSummary {
  std::string path;
  int clips_total = 0, clips_base = 0, clips_heldout = 0, clips_skipped = 0;
  std::int64_t source_frames = 0;  ///< frames read from the files
  std::int64_t resampled_frames = 0;
  std::int64_t base_rows = 0;      ///< after keyframe extraction
  double keyframe_max_error = 0.0;
  int dim = 0;
  double seconds = 0.0;
  std::vector<std::string> skipped;  ///< "path: error"
};

/// The exact k-NN the query sets' ground truth comes from, passed in so that this library does not
/// link a search library. For each of the m rows of `queries` (m × d) it writes the k rows of `base`
/// (n × d) nearest it to ids[q * k ...] and their TRUE Euclidean distances to dists[q * k ...],
/// ascending, padded with -1 / +inf when n < k: the search::Index::search contract. It must be
/// exact; meta.json records the ground truth as the search core's brute force, which is what every
/// posebench caller passes (search::exact_knn, search/brute.h). Called from one thread at a time.
using ExactKnn = std::function<void(search::MatrixView base, search::MatrixView queries, int k,
                                    std::int64_t* ids, float* dists)>;

/// Builds the database `spec` from `data_dir` into `out_path` (atomically). Bad clips are reported
/// through `progress` and skipped; a build with no usable clip throws DataError.
BuildSummary build_database(const DatabaseSpec& spec, const std::string& data_dir, const std::string& out_path,
                            const ExactKnn& exact_knn, const Progress& progress = nullptr);

/// The resampled feature rows (all of them, before keyframes) that the database of `manifest` was
/// built from for its BVH source clip `rel` (a manifest "sources" path), re-read from the source at
/// `rate_hz` with the same joint map (the detected family, or the manifest's joint-map file), lead-in
/// skip, up axis and feature options. Throws DataError naming the file when it cannot be read.
Array2D<float> source_clip_features(const nlohmann::json& manifest, const std::string& rel, double rate_hz);
/// The same clip's canonical pose track (the positions those rows are computed from).
PoseTrack source_clip_track(const nlohmann::json& manifest, const std::string& rel, double rate_hz);

/// True when `manifest`'s source at path `rel` is marked retargeted (a ragdoll database's BVH clip).
bool is_retargeted_source(const nlohmann::json& manifest, const std::string& rel);

/// A ragdoll database's retargeted source clip `rel` (a "sources" path marked "retargeted") as the builder
/// retargeted it, at the database's rate: a clip in the character's layout (retarget.h) whose frame k is the
/// resampled row k, and per frame k the source frame (file numbering) that frames.npy records for it.
struct RetargetedSource {
  Clip clip;
  std::vector<int> source_frame;
};
/// Throws DataError naming `rel` when it is not a retargeted source of `manifest` or cannot be read.
RetargetedSource source_clip_retargeted(const nlohmann::json& manifest, const std::string& rel);

/// cache_dir()/db/<name>-<spec.hash()>
std::string database_cache_path(const DatabaseSpec& spec);

/// Returns the path of an up-to-date database for `spec`, building it into database_cache_path(spec)
/// only when it is missing, unreadable, or a source file changed (size or mtime differ from the
/// manifest and its sha256 then differs too). Cheap when it exists: one manifest read and a stat per
/// source file. Throws MissingDataError when the data is missing.
std::string ensure_database(const DatabaseSpec& spec, const std::string& data_dir, const ExactKnn& exact_knn,
                            const Progress& progress = nullptr);

}  // namespace posebench::data
