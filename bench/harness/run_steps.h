// The steps of one run, shared by the harness's four rooms (docs/harness.md):
//   plan.cpp        config -> planned runs, shards, signatures, and whether a run's file is already done
//   measure.cpp     the run's inputs (database, query sets, ground truth), the timed build, timed batches,
//                   the single-query pass, RSS
//   record.cpp      measurements and metrics -> result records, raw files, run files, progress (.partial)
//   supervisor.cpp  forked children: database location, one child per run, time budget, crash records
//   index_cache.cpp the saved-index cache: a run's index loaded from it, or built and saved into it
// runner.cpp holds the two drivers (execute_run, run_benchmarks) that call these steps in order.
// Internal to bench/harness: nothing outside it includes this header (measure_point, which
// `posebench search` calls too, is in measure.h).
// Units: seconds, bytes, microseconds for latencies; distances are true Euclidean distances.
// Threads: every function runs on the calling thread, except timed_batch's worker threads.
#pragma once

#include <chrono>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

#include "bench/harness/measure.h"
#include "bench/harness/runner.h"
#include "datasets_tools/database.h"
#include "search/index.h"

namespace posebench::bench::detail {

using Clock = std::chrono::steady_clock;
inline double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }
std::string hms(double seconds);  ///< "1h02m", "3m05s", "42s"; "?" when not finite

using Say = std::function<void(const std::string&)>;  ///< progress line for stderr (may do nothing)

// ---- plan.cpp
nlohmann::json signature_json(const PlannedRun& r, const Config& c);
/// The (query set, query label) pairs a run's records must cover, from its signature.
std::set<std::pair<std::string, std::string>> expected_points(const nlohmann::json& signature);

// ---- measure.cpp
struct Queries {
  std::string name;
  data::Array2D<float> queries;
  data::Array2D<std::int64_t> gt_ids;
  data::Array2D<float> gt_dists;
  search::MatrixView view() const { return {queries.data.data(), queries.rows, queries.cols}; }
};

/// Everything a run reads before it builds: the database (kept alive: `base` may view it), the scaled
/// base of scaling runs, the query sets with their ground truth, the dataset fingerprint.
struct RunInputs {
  data::PoseDatabase db;
  data::Array2D<float> scaled;
  search::MatrixView base;
  std::vector<Queries> sets;
};
/// Loads the inputs into `in`, updating `dataset` (the fingerprint) as it goes; ground truth missing
/// from the database (query files, scaling bases) is computed with brute and cached under out_dir/gt.
void load_inputs(const PlannedRun& r, const Config& c, const std::string& db_folder, const std::string& out_dir,
                 RunInputs& in, nlohmann::json& dataset, const std::function<void(const std::string&)>& phase,
                 const Say& say);

struct BuildMeasurement {
  std::unique_ptr<search::Index> index;
  bool loaded = false;          ///< true: read from the index cache (load_s), false: built (build_s)
  double build_s = 0;
  double load_s = 0;
  std::int64_t rss_growth = 0, peak_growth = -1;  ///< bytes, of the build or the load; peak -1 when the kernel cannot reset it
  // Index cache (index_cache.cpp); empty / NaN when the cache is off or the method cannot be saved.
  std::string cache_file;       ///< the cache entry loaded or written
  double save_s = NAN;          ///< built: time to write the cache entry
  double cached_build_s = NAN;  ///< loaded: build_s recorded when the entry was written (its .json)
  std::int64_t file_bytes = -1; ///< size of the cache entry
  std::string cache_note;       ///< why a cache entry was not used or not written ("" when all went well)
};
/// Runs `step` with OpenMP limited to one thread; returns its wall time and sets out.rss_growth and
/// out.peak_growth to the memory it added.
double timed_with_memory(const std::function<void()>& step, BuildMeasurement& out);
/// Builds r's index over `base` on one thread, timing it and its memory growth. `out.index` is set
/// before the build starts, so a failure can tell setup from build.
void build_index(const PlannedRun& r, const search::MatrixView& base, BuildMeasurement& out);

// ---- index_cache.cpp
/// The folder `setting` names ("{cache}" expanded; "" when the cache is off).
std::string index_cache_folder(const std::string& setting);
/// Cache entry of r's index over `base`: <folder>/<sanitised build spec>-<base checksum>.pbi. The
/// build spec holds every build parameter, seeds included, so (spec, base) fixes the built index.
std::filesystem::path index_cache_file(const std::string& folder, const PlannedRun& r, const search::MatrixView& base);
/// r's index over `base`: with c.index_cache off, build_index. Else loaded from its cache entry when one
/// is there and loads (timed, single-threaded, out.loaded = true); an entry that does not load (stale,
/// truncated, corrupt, another base or spec) is named through `say` and in out.cache_note, deleted and
/// rebuilt. A built index of a method that can be saved is then written to the cache (out.save_s); a
/// failed write is a note, not a failed run.
void obtain_index(const PlannedRun& r, const Config& c, const search::MatrixView& base, BuildMeasurement& out,
                  const Say& say);

// ---- record.cpp
inline constexpr const char* kRawFiles[] = {"ids.npy", "dists.npy", "latency_us.npy"};
nlohmann::json base_record(const PlannedRun& r, const Config& c, const std::string& query_set,
                           const search::ParamMap& q);
nlohmann::json failed_records(const PlannedRun& r, const Config& c, const std::string& error,
                              const nlohmann::json& done);
nlohmann::json run_file(const PlannedRun& r, const Config& c, const nlohmann::json& dataset,
                        const nlohmann::json& records, double wall_s);
/// Sizes and build figures of a sweep point's record (set before measuring, so a failed point has them).
/// The raw results of one sweep point or stream pass in folder `raw` (created; stale temporaries of a
/// killed run removed): ids.npy and dists.npy (m × k), latency_us.npy (m × 1, float32). Returns `raw`.
std::filesystem::path write_raw_results(const std::filesystem::path& raw, const std::vector<std::int64_t>& ids,
                                        const std::vector<float>& dists, const std::vector<double>& latency_us,
                                        std::int64_t m, int k);

void record_build(nlohmann::json& rec, const RunInputs& in, const Queries& q, const BuildMeasurement& b);
/// Completes an ok record of one sweep point: raw files (under out_dir/raw), accuracy and timing
/// metrics, and the distance guarantee check for methods whose traits bound their distances.
void record_point(nlohmann::json& rec, const PlannedRun& r, const RunInputs& in, const Queries& q,
                  const search::ParamMap& qp_map, int k, const PointMeasurement& pm, const std::string& out_dir);

/// The child's progress on disk, so the parent can keep finished records and name the phase a
/// crashed or killed run died in.
class Partial {
 public:
  Partial(std::string path, const nlohmann::json* dataset) : path_(std::move(path)), dataset_(dataset) {}
  void update(const std::string& phase, const nlohmann::json& records);
 private:
  std::string path_;
  const nlohmann::json* dataset_;
};

// ---- stream_run.cpp
/// A stream run (PlannedRun::stream): builds the method and the config's cold baseline, then for each
/// stream source times the baseline's cold search() and the method's stream alternately
/// (StreamsConfig::repeats, best mean kept) and writes one record per source to out_dir/runs/<stem>.json.
void execute_stream_run(const PlannedRun& r, const Config& c, const std::string& db_folder,
                        const std::string& out_dir, const std::string& prefix, bool quiet);

// ---- supervisor.cpp
/// Locates (building if needed) r's database in a forked child; returns its folder.
std::string locate_in_child(const PlannedRun& r, const RunOptions& o);
/// Runs execute_run in a forked child under the config's time budget; when the child fails, writes the
/// run's failed result file (keeping the records its .partial file holds). Returns whether the run is ok.
bool supervise_run(const PlannedRun& r, const Config& c, const std::string& folder, const RunOptions& o,
                   const std::string& prefix, double* run_s);

}  // namespace posebench::bench::detail
