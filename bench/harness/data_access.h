// The harness's side of the pose databases: config "build" options -> data::DatabaseSpec, locating
// (and building once into the cache) the database a run needs, the dataset fingerprint recorded in
// result files, and the scaling databases (seeded subsets of one database, topped up with left/right
// mirrored copies of its poses to reach sizes above its own).
// Threads: no shared state; the database build itself is the data library's (see database.h).
#pragma once

#include <array>
#include <cstdint>
#include <utility>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "datasets_tools/database.h"

namespace posebench::bench {

/// Database names the config may use without a "path" (the data library's catalogue).
std::vector<std::string> known_datasets();

/// Maps a config dataset's "build" object onto a DatabaseSpec. Keys: rate_hz, position_weight,
/// velocity_weight, keyframe_tau, holdout_every, perturb_sigma, heldout_queries, perturbed_queries,
/// seed. An unknown key or a wrong type throws ConfigError naming `where` and listing the valid keys.
data::DatabaseSpec database_spec(const std::string& name, const nlohmann::json& build, const std::string& where);

/// The folder of the database: `path` when given (must hold manifest.json), else ensure_database
/// (builds into the cache when missing; progress lines go to stderr unless quiet).
std::string locate_database(const std::string& name, const nlohmann::json& build, const std::string& path,
                            const std::string& data_dir, bool quiet);

/// {name, path, n_base, dim, rate_hz, features_sha256, sources_sha256, n_sources} of a loaded database.
/// sources_sha256 = SHA-256 of the lines "<sha256>  <path>\n" of the manifest's sources, in order.
nlohmann::json dataset_fingerprint(const data::PoseDatabase& db, const std::string& name);

/// Left/right mirror of canonical pose features: swaps each l_/r_ joint pair and negates x, in every
/// 48-column block (positions and velocities share the joint order). The mirror of a body-aligned
/// pose facing +Z is again a body-aligned pose facing +Z. Throws std::invalid_argument if d % 48 != 0.
data::Array2D<float> mirror_features(const data::Array2D<float>& features);

/// A database of exactly n rows drawn from `features` (N rows): n <= N: a seeded random sample of
/// rows, kept in their original order; N < n <= 2N: every row plus a seeded sample of n - N mirrored
/// rows. Throws std::invalid_argument above 2N (the message says the largest size possible).
data::Array2D<float> scaling_base(const data::Array2D<float>& features, std::int64_t n, std::uint64_t seed);

// ---- Cross query sets (docs/benchmarks.md, "Hard query sets"): queries unlike anything in the base.

/// Content and style of a Bandai Namco clip from its file name "dataset-2_<content>_<style>_<NNN>.bvh"
/// (any folder prefix). Returns false for a name without that shape.
bool bandai_clip_labels(const std::string& path, std::string* content, std::string* style);

/// A base without some clips and queries taken from those clips only.
struct CrossSplit {
  data::Array2D<float> base;     ///< rows of every other clip, in database order
  data::Array2D<float> queries;  ///< evenly spaced rows of the held-out clips (at most max_queries)
  std::int64_t held_out_rows = 0, held_out_clips = 0;
};

/// Holds out every base clip whose `field` ("style" or "content") equals `value`; clips without Bandai
/// labels (CMU, DeepMimic clips in `all`) stay in the base. Throws std::invalid_argument for another
/// field, for a database where no clip carries Bandai labels (naming the first clip), or when no clip or
/// every clip matches (listing the values present).
CrossSplit hold_out_clips(const data::PoseDatabase& db, const std::string& field, const std::string& value,
                          std::int64_t max_queries);

/// The 15 bones of the canonical skeleton as (parent, child) joint indices (features.h order):
/// spine root-chest-neck-head, chest to each shoulder-elbow-wrist, root to each hip-knee-ankle.
const std::array<std::pair<int, int>, 15>& canonical_bones();

/// Median length (metres) of each canonical bone over the rows of a position-feature matrix (d >= 48;
/// columns past 48 are ignored). Throws std::invalid_argument for d < 48 or no rows.
std::array<double, 15> median_bone_lengths(const data::Array2D<float>& features);

/// Each row's skeleton with every bone rescaled to `lengths` (direction kept, from the root outwards),
/// then shifted vertically so its lowest ankle keeps its height (feet stay on the ground). Only the
/// 48 position columns are written; rows must be position-only (d == 48), else std::invalid_argument.
/// A zero-length bone keeps length zero (no direction to scale).
data::Array2D<float> rescale_bones(const data::Array2D<float>& features, const std::array<double, 15>& lengths);

}  // namespace posebench::bench
