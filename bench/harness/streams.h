// Query streams: time-ordered query rows cut into streams at given offsets, where they come from, and
// how they are timed. Used by `posebench search --stream` and by the harness's stream runs
// (config "streams" section, docs/streams.md).
//
// Starts: int64 row offsets where each stream begins: starts[0] = 0, strictly increasing, each < rows
//   (a 1-D .npy of int64, or n × 1). Stream i is rows [starts[i], starts[i+1]) (the last ends at rows).
// Sources:
//   held-out clips: every held-out clip of a database (manifest role "heldout"), re-read from the
//     source mocap and resampled to a stream rate with the database builder's own resampling (slerp of
//     local rotations, lerp of translations, forward kinematics) and features, one stream per clip.
//     On a 30 Hz source (Bandai) rates above 30 Hz are interpolated frames of the real motion.
//   folders: DIR/streams/queries.npy (float32 rows × d) + DIR/streams/starts.npy (int64), as
//     `posebench transitions --out DIR` writes them; DIR itself may hold the two files.
// Timing: single-query calls, one at a time, on the calling thread; microseconds.
// Threads: everything runs on the calling thread.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "datasets_tools/database.h"
#include "datasets_tools/motion_matching.h"
#include "datasets_tools/npy.h"
#include "search/index.h"

namespace posebench::bench {

/// Throws std::runtime_error naming `what` unless `starts` is valid for `rows` rows (see above).
void check_stream_starts(const std::vector<std::int64_t>& starts, std::int64_t rows, const std::string& what);
/// Reads and checks a starts file for a query matrix of `rows` rows.
std::vector<std::int64_t> read_stream_starts(const std::string& path, std::int64_t rows);

struct StreamQueries {
  std::string name;
  data::Array2D<float> queries;      ///< rows × d, time-ordered
  std::vector<std::int64_t> starts;  ///< checked
  nlohmann::json meta = nlohmann::json::object();
};

/// DIR/streams/{queries,starts}.npy (or DIR/{queries,starts}.npy). Throws naming the file when a file
/// is missing, has the wrong dtype, the wrong dimension `dim`, or bad starts.
StreamQueries read_stream_folder(const std::string& dir, std::int64_t dim, const std::string& name);

/// How a clip becomes a stream beyond its rate, as a game searches:
///   interval: a search every `interval`-th frame at the stream rate (1 = every frame; motion matching
///     searches every few frames), the first at the clip's first frame;
///   trajectory_noise: motion-matching databases only (a DataError otherwise): the desired trajectory
///     is the clip's future plus a player's noise (motion_matching.h's TrajectoryNoise), drawn at the
///     stream rate before the interval is taken, seeded per clip path.
struct StreamShape {
  int interval = 1;
  std::optional<data::TrajectoryNoise> trajectory_noise;
};

/// The held-out clips of the database in `db_folder` at `rate_hz`, one stream per clip, in manifest
/// order. At most `max_clips` clips (0 = all), spread evenly over the held-out clips, chosen
/// independently of the rate (so every rate streams the same motion). Clips the builder cannot
/// re-read here (DeepMimic motions) are skipped and counted in meta; none usable is an error.
/// Pose and motion-matching databases alike (the manifest says which; the rows are the builder's).
StreamQueries heldout_clip_streams(const std::string& db_folder, double rate_hz, int max_clips,
                                   const std::string& name, const StreamShape& shape = {});

/// A cross split of a Bandai database for streams (whole clips, unlike data_access.h's CrossSplit of
/// evenly spaced query rows): every clip
/// whose file name has `value` as its style or content (by = "style" | "content";
/// "dataset-2_<content>_<style>_<take>.bvh") is streamed at rate_hz (at most max_clips, spread); the
/// base is every base row of the other clips plus the other held-out clips re-read at the database
/// rate (only when with_base), so no streamed motion's style/content is in the base.
struct StreamCrossSplit {
  data::Array2D<float> base;
  StreamQueries streams;
  nlohmann::json meta = nlohmann::json::object();
};
StreamCrossSplit cross_split(const data::PoseDatabase& db, const std::string& db_folder, const std::string& by,
                       const std::string& value, double rate_hz, int max_clips, const std::string& name,
                       bool with_base, const StreamShape& shape = {});
/// The style or content field of a Bandai clip path ("" when the name has another form).
std::string bandai_label(const std::string& path, const std::string& by);

/// One timed pass over `queries` as streams.
struct StreamPass {
  std::vector<std::int64_t> ids;   ///< rows × k
  std::vector<float> dists;        ///< rows × k
  std::vector<double> latency_us;  ///< per query
  search::SearchStats stats;
  double mean_us() const;
};
/// Through index.open_stream (reset at each start; reset is not timed). An untimed warm-up pass over
/// the first stream (at most 100 queries) runs first.
StreamPass time_stream(const search::Index& index, search::MatrixView queries, const std::vector<std::int64_t>& starts,
                       int k, const search::QueryParams* params, const search::StreamOptions& options);
/// Cold: one search() call per query, same warm-up.
StreamPass time_cold(const search::Index& index, search::MatrixView queries, int k, const search::QueryParams* params);

/// Number of (query, rank) cells where the two passes differ in id or distance bits.
std::int64_t count_mismatches(const StreamPass& a, const StreamPass& b);

/// Step lengths |q_t - q_{t-1}| within streams (metres), for the record.
std::vector<double> stream_steps(search::MatrixView queries, const std::vector<std::int64_t>& starts);

/// The stream fields of a record, under one set of names for `posebench search --stream` (timing.json's
/// "stream" block) and the harness's stream records: from the warm pass (the stream), the cold pass
/// over the same queries (one search() per query, or a one-thread batch), and `mismatched_cells`, the
/// (query, rank) cells where stream and cold answers differ. Latency percentiles are metrics.h's
/// percentile over the per-query latencies; work figures are per query. `queries`/`starts` as timed.
nlohmann::json stream_fields(const StreamPass& warm, const StreamPass& cold, std::int64_t mismatched_cells,
                             search::MatrixView queries, const std::vector<std::int64_t>& starts, int k);

}  // namespace posebench::bench
