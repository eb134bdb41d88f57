// Measure: everything a run times or reads — its inputs (database, query sets, exact ground truth
// computed with brute where the database has none), the single-threaded build with its RSS growth,
// the timed batches at each thread count and the single-query latency pass. Returns plain numbers;
// record.cpp turns them into JSON.
#include <omp.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <thread>

#include "bench/harness/data_access.h"
#include "bench/harness/measure.h"
#include "bench/harness/results.h"
#include "bench/harness/run_steps.h"
#include "datasets_tools/npy.h"
#include "datasets_tools/sha256.h"
#include "search/registry.h"

namespace fs = std::filesystem;
using nlohmann::json;

namespace posebench::bench::detail {
namespace {

double thread_cpu_s() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

std::int64_t rss_bytes() {
  std::ifstream in("/proc/self/statm");
  std::int64_t size = 0, resident = 0;
  in >> size >> resident;
  return resident * static_cast<std::int64_t>(sysconf(_SC_PAGESIZE));
}

std::int64_t peak_rss_bytes() {  // VmHWM: high-water mark of the resident set since the last reset
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmHWM:", 0) == 0) return std::stoll(line.substr(6)) * 1024;
  return -1;
}

bool reset_peak_rss() {  // Linux >= 4.0: writing 5 to clear_refs resets VmHWM to the current RSS
  std::ofstream out("/proc/self/clear_refs");
  out << "5";
  return static_cast<bool>(out.flush());
}

// Evenly spaced rows of a query set: the sets are seeded samples stored in clip order, so taking the
// first rows would take the first clips only.
std::vector<std::int64_t> query_rows(std::int64_t m, std::int64_t max_queries) {
  std::vector<std::int64_t> rows;
  const std::int64_t take = max_queries > 0 ? std::min(m, max_queries) : m;
  for (std::int64_t i = 0; i < take; ++i) rows.push_back(i * m / take);
  return rows;
}

template <class T>
data::Array2D<T> take_rows(const data::Array2D<T>& a, const std::vector<std::int64_t>& rows) {
  data::Array2D<T> out(static_cast<std::int64_t>(rows.size()), a.cols);
  for (std::size_t i = 0; i < rows.size(); ++i) std::copy_n(a.row(rows[i]), a.cols, out.row(static_cast<std::int64_t>(i)));
  return out;
}


// Exact ground truth of `q` over `base`, computed with the `brute` method and cached in `dir`
// (written under a temporary name, then renamed). Used for scaling databases (RESULTS/gt/<dataset@n>-
// seed<s>/<set>/) and query files (RESULTS/gt/<dataset>/<set>-<file sha256 prefix>/).
// Returns false when the cached ground truth was used.
bool cached_ground_truth(Queries& q, const search::MatrixView& base, const fs::path& dir) {
  const int g = static_cast<int>(std::min<std::int64_t>(data::kGroundTruthK, base.rows));
  if (fs::exists(dir / "gt_dists.npy")) {
    auto ids = data::read_npy<std::int64_t>((dir / "gt_ids.npy").string());
    auto dists = data::read_npy<float>((dir / "gt_dists.npy").string());
    if (ids.rows == q.queries.rows && dists.rows == q.queries.rows && ids.cols == g) {
      q.gt_ids = std::move(ids);
      q.gt_dists = std::move(dists);
      return false;
    }
  }
  auto brute = search::make_index("brute");
  brute->build(base);
  q.gt_ids = data::Array2D<std::int64_t>(q.queries.rows, g);
  q.gt_dists = data::Array2D<float>(q.queries.rows, g);
  brute->search(q.view(), g, q.gt_ids.data.data(), q.gt_dists.data.data());
  const fs::path tmp = dir.string() + ".tmp-" + std::to_string(::getpid());
  fs::create_directories(tmp);
  data::write_npy((tmp / "gt_ids.npy").string(), q.gt_ids);
  data::write_npy((tmp / "gt_dists.npy").string(), q.gt_dists);
  std::error_code ec;
  fs::rename(tmp, dir, ec);  // another shard may have won the race: same content, keep theirs
  if (ec) fs::remove_all(tmp);
  return true;
}

struct BatchTime {
  double wall_s = 0;
  double cpu_s = 0;  ///< CPU time of the calling thread; meaningful for 1-thread batches only
};

// Batch search of `q` split over `threads` std::threads, each with OpenMP limited to one thread so a
// method's own OpenMP batch path cannot oversubscribe: every method gets the same parallelism.
// On one thread the whole search runs on the calling thread, so its CPU time is the search's CPU time.
BatchTime timed_batch(const search::Index& index, const search::MatrixView& q, int k, const search::QueryParams* qp,
                      int threads, std::int64_t* ids, float* dists, search::SearchStats* stats) {
  const auto t0 = Clock::now();
  if (threads <= 1) {
    omp_set_num_threads(1);
    const double c0 = thread_cpu_s();
    index.search(q, k, ids, dists, qp, stats);
    const double cpu = thread_cpu_s() - c0;
    return {seconds_since(t0), cpu};
  }
  std::vector<std::thread> pool;
  std::vector<std::exception_ptr> errors(threads);
  for (int t = 0; t < threads; ++t) {
    const std::int64_t lo = q.rows * t / threads, hi = q.rows * (t + 1) / threads;
    pool.emplace_back([&, t, lo, hi] {
      try {
        omp_set_num_threads(1);
        if (hi > lo) index.search({q.row(lo), hi - lo, q.cols}, k, ids + lo * k, dists + lo * k, qp, nullptr);
      } catch (...) {
        errors[t] = std::current_exception();
      }
    });
  }
  for (auto& th : pool) th.join();
  for (auto& e : errors)
    if (e) std::rethrow_exception(e);
  return {seconds_since(t0), NAN};
}

// Repeats a batch pass until it has taken min_total_s (at most max_reps) and keeps the fastest wall
// and CPU times: the best-of figures are the least disturbed by other processes on a shared machine.
// `already` (wall_s > 0): a pass already timed, counted as the first repetition.
BatchTime best_batch(const search::Index& index, const search::MatrixView& q, int k, const search::QueryParams* qp,
                     int threads, double min_total_s, int max_reps, BatchTime already = {}) {
  std::vector<std::int64_t> ids(static_cast<std::size_t>(q.rows * k));
  std::vector<float> dists(ids.size());
  BatchTime best = already.wall_s > 0 ? already : BatchTime{1e300, 1e300};
  double total = std::max(0.0, already.wall_s);
  for (int rep = already.wall_s > 0 ? 1 : 0; rep < max_reps && (rep == 0 || total < min_total_s); ++rep) {
    const BatchTime t = timed_batch(index, q, k, qp, threads, ids.data(), dists.data(), nullptr);
    best.wall_s = std::min(best.wall_s, t.wall_s);
    best.cpu_s = std::isnan(t.cpu_s) ? NAN : std::min(best.cpu_s, t.cpu_s);
    total += t.wall_s;
  }
  return best;
}

// Speed relative to brute, measured so that a shared machine's changing load cancels out: the query set
// is cut into slices of about a millisecond of brute work, each slice is searched by brute and by the
// method back to back (which goes first alternates), and a round's ratio is brute's CPU time over the
// method's, summed over its slices. The median over rounds drops the round a neighbour's burst hit.
struct Interleaved {
  double median = 0, min = 0, max = 0;
  int rounds = 0;
};

Interleaved interleaved_speedup(const search::Index& index, const search::Index& brute, const search::MatrixView& q,
                                int k, const search::QueryParams* qp) {
  constexpr std::int64_t kSlice = 32;
  constexpr int kMinRounds = 7, kMaxRounds = 21;
  constexpr double kMinTotalS = 1.0;
  if (q.rows == 0) return {};
  std::vector<std::int64_t> ids(static_cast<std::size_t>(std::min(q.rows, kSlice) * k));
  std::vector<float> dists(ids.size());
  omp_set_num_threads(1);
  auto cpu_of = [&](const search::Index& idx, const search::QueryParams* p, const search::MatrixView& v) {
    const double c0 = thread_cpu_s();
    idx.search(v, k, ids.data(), dists.data(), p, nullptr);
    return thread_cpu_s() - c0;
  };
  (void)cpu_of(brute, nullptr, {q.row(0), std::min(q.rows, kSlice), q.cols});  // warm brute's pages and caches
  std::vector<double> ratios;
  double total = 0;
  for (int round = 0; round < kMaxRounds && (round < kMinRounds || total < kMinTotalS); ++round) {
    double b = 0, m = 0;
    for (std::int64_t lo = 0, s = 0; lo < q.rows; lo += kSlice, ++s) {
      const search::MatrixView v{q.row(lo), std::min(kSlice, q.rows - lo), q.cols};
      if ((s + round) % 2 == 0) {
        b += cpu_of(brute, nullptr, v);
        m += cpu_of(index, qp, v);
      } else {
        m += cpu_of(index, qp, v);
        b += cpu_of(brute, nullptr, v);
      }
    }
    total += b + m;
    if (m > 0) ratios.push_back(b / m);
  }
  if (ratios.empty()) return {};
  std::sort(ratios.begin(), ratios.end());
  const std::size_t n = ratios.size();
  const double med = n % 2 ? ratios[n / 2] : 0.5 * (ratios[n / 2 - 1] + ratios[n / 2]);
  return {med, ratios.front(), ratios.back(), static_cast<int>(n)};
}

}  // namespace

namespace {

// The query sets, each capped to r.max_queries evenly spaced rows; sets read from files come without
// ground truth (from_file true).
void load_query_sets(const PlannedRun& r, const data::PoseDatabase& db, RunInputs& in, std::vector<bool>& from_file) {
  for (const auto& name : r.query_sets) {
    if (r.cross.enabled && name == r.cross.set) {  // filled by make_cross_inputs
      in.sets.push_back({name, {}, {}, {}});
      from_file.push_back(false);
      continue;
    }
    auto file = r.query_files.find(name);
    if (file != r.query_files.end()) {
      const auto all = data::read_npy<float>(file->second);
      if (all.cols != db.dim())
        throw std::runtime_error("query file '" + file->second + "' has " + std::to_string(all.cols) +
                                 " columns, the database has " + std::to_string(db.dim()));
      in.sets.push_back({name, take_rows(all, query_rows(all.rows, r.max_queries)), {}, {}});
      from_file.push_back(true);
      continue;
    }
    const data::QuerySet& qs = db.query_set(name);
    const auto rows = query_rows(qs.queries.rows, r.max_queries);
    in.sets.push_back({name, take_rows(qs.queries, rows), take_rows(qs.gt_ids, rows), take_rows(qs.gt_dists, rows)});
    from_file.push_back(false);
  }
}

// Scaling runs: the seeded subset (or mirrored superset) of the database, with ground truth over it.
// With a cross set (hold_out kind) its clips leave the database first and every size is drawn from the rest.
void make_scaling_base(const PlannedRun& r, const std::string& out_dir, RunInputs& in, json& dataset, const Say& say) {
  std::int64_t n_db = in.db.size();
  std::string gt_key = r.dataset + "-seed" + std::to_string(r.scale_seed);
  if (r.cross.enabled) {
    const CrossConfig& x = r.cross;
    CrossSplit split = hold_out_clips(in.db, x.hold_out_field, x.hold_out_value, x.queries);
    for (auto& q : in.sets)
      if (q.name == x.set) q.queries = take_rows(split.queries, query_rows(split.queries.rows, r.max_queries));
    json info = x.to_json();
    info["held_out_rows"] = split.held_out_rows;
    info["held_out_clips"] = split.held_out_clips;
    dataset["cross"] = info;
    n_db = split.base.rows;
    in.scaled = scaling_base(split.base, r.scale_size, r.scale_seed);
    gt_key += "-" + data::sha256_hex(x.to_json().dump()).substr(0, 16);
  } else {
    in.scaled = scaling_base(in.db.features, r.scale_size, r.scale_seed);
  }
  in.base = {in.scaled.data.data(), in.scaled.rows, in.scaled.cols};
  dataset["scale_of"] = r.scale_of;
  dataset["source_n_base"] = n_db;
  dataset["n_base"] = in.scaled.rows;
  dataset["mirrored_rows"] = std::max<std::int64_t>(0, in.scaled.rows - n_db);
  dataset["scale_seed"] = r.scale_seed;
  // How this size's rows were made (docs/benchmarks.md, "Scaling"): a seeded subset of the database, every
  // row, or every row plus mirrored copies; "resampled" when clips recorded below the build rate were
  // interpolated up to it (their neighbouring frames are closer than any recording's).
  double target_hz = 0;
  if (in.db.manifest.contains("options")) target_hz = in.db.manifest["options"].value("rate_hz", 0.0);
  std::int64_t upsampled = 0, base_frames = 0;
  if (in.db.manifest.contains("sources"))
    for (const auto& src : in.db.manifest["sources"]) {
      if (src.value("role", "") != "base") continue;
      const std::int64_t rows = src.value("frames_kept", static_cast<std::int64_t>(0));
      base_frames += rows;
      if (target_hz > 0 && src.value("rate_hz", target_hz) < target_hz * (1 - 1e-3)) upsampled += rows;
    }
  const double up_fraction = base_frames > 0 ? static_cast<double>(upsampled) / static_cast<double>(base_frames) : 0.0;
  std::string made = in.scaled.rows < n_db ? "subset" : in.scaled.rows == n_db ? "all rows" : "all rows + mirrored";
  if (up_fraction > 0) made = "resampled, " + made;
  dataset["rows_made"] = made;
  dataset["resampled_fraction"] = up_fraction;
  const fs::path gt = fs::path(out_dir) / "gt" / sanitize(gt_key);
  for (auto& q : in.sets)
    if (cached_ground_truth(q, in.base, gt / q.name))
      say("computed exact ground truth of '" + q.name + "' over " + std::to_string(in.scaled.rows) +
          " rows (cached in " + out_dir + "/gt)");
}

// Query files over the database itself: ground truth keyed by the file's bytes.
void file_ground_truth(const PlannedRun& r, const std::string& out_dir, const std::vector<bool>& from_file,
                       RunInputs& in, const Say& say) {
  for (std::size_t i = 0; i < in.sets.size(); ++i) {
    if (!from_file[i]) continue;
    const std::string file = r.query_files.at(in.sets[i].name);
    const fs::path gt = fs::path(out_dir) / "gt" / sanitize(r.dataset) /
                        (sanitize(in.sets[i].name) + "-" + data::sha256_file(file).substr(0, 16) + "-" +
                         std::to_string(in.sets[i].queries.rows));
    if (cached_ground_truth(in.sets[i], in.base, gt))
      say("computed exact ground truth of query file '" + file + "' (cached in " + gt.string() + ")");
  }
}

// Cross query sets: a base without the held-out clips (or the whole database, for queries from another
// one), the cross set's queries, and exact ground truth of every set over that base, cached under
// RESULTS/gt/<dataset>-<hash of the cross definition and the database's features>/.
void make_cross_inputs(const PlannedRun& r, const std::string& out_dir, RunInputs& in, json& dataset, const Say& say) {
  const CrossConfig& x = r.cross;
  Queries* cross = nullptr;
  for (auto& q : in.sets)
    if (q.name == x.set) cross = &q;
  json info = x.to_json();
  if (!x.hold_out_field.empty()) {
    CrossSplit split = hold_out_clips(in.db, x.hold_out_field, x.hold_out_value, x.queries);
    in.scaled = std::move(split.base);
    in.base = {in.scaled.data.data(), in.scaled.rows, in.scaled.cols};
    cross->queries = take_rows(split.queries, query_rows(split.queries.rows, r.max_queries));
    info["held_out_rows"] = split.held_out_rows;
    info["held_out_clips"] = split.held_out_clips;
  } else {
    if (r.cross_from_folder.empty()) throw std::runtime_error("cross set '" + x.set + "': the database '" + x.from + "' was not located");
    const data::PoseDatabase from = data::load_database(r.cross_from_folder, /*with_queries=*/false);
    const std::array<double, 15> lengths = median_bone_lengths(in.db.features);
    const auto rows = query_rows(from.size(), x.queries);
    const data::Array2D<float> picked = take_rows(from.features, rows);
    const data::Array2D<float> scaled = rescale_bones(picked, lengths);
    cross->queries = take_rows(scaled, query_rows(scaled.rows, r.max_queries));
    in.base = in.db.view();
    info["from_path"] = from.path;
    info["from_n_base"] = from.size();
    info["bone_lengths_m"] = lengths;
  }
  dataset["n_base"] = in.base.rows;
  dataset["cross"] = info;
  const std::string key = data::sha256_hex(x.to_json().dump() + dataset.value("features_sha256", "")).substr(0, 16);
  const fs::path gt = fs::path(out_dir) / "gt" / sanitize(r.dataset + "-" + key);
  for (auto& q : in.sets) {
    if (x.from.size() && &q != cross) continue;  // the whole database is the base: its stored truth holds
    if (cached_ground_truth(q, in.base, gt / (sanitize(q.name) + "-" + std::to_string(q.queries.rows))))
      say("computed exact ground truth of '" + q.name + "' over " + std::to_string(in.base.rows) + " rows (cached in " +
          gt.string() + ")");
  }
}

}  // namespace

void load_inputs(const PlannedRun& r, const Config& c, const std::string& db_folder, const std::string& out_dir,
                 RunInputs& in, json& dataset, const std::function<void(const std::string&)>& phase, const Say& say) {
  phase("loading database");
  in.db = data::load_database(db_folder, /*with_queries=*/true);
  dataset = dataset_fingerprint(in.db, r.dataset);
  std::vector<bool> from_file;
  load_query_sets(r, in.db, in, from_file);
  if (r.scale_size > 0) {
    phase("making the scaling database");
    make_scaling_base(r, out_dir, in, dataset, say);
  } else if (r.cross.enabled) {
    phase("making the cross query set");
    make_cross_inputs(r, out_dir, in, dataset, say);
  } else {
    in.base = in.db.view();
    file_ground_truth(r, out_dir, from_file, in, say);
  }
  for (const auto& q : in.sets)
    if (c.k > q.gt_ids.cols)
      throw std::runtime_error("k = " + std::to_string(c.k) + " exceeds the " + std::to_string(q.gt_ids.cols) +
                               " stored true neighbours of query set '" + q.name + "'");
}

double timed_with_memory(const std::function<void()>& step, BuildMeasurement& out) {
  omp_set_num_threads(1);  // builds (and loads) are single-threaded for every method, so their times compare
  const std::int64_t rss0 = rss_bytes();
  const bool hwm_reset = reset_peak_rss();
  const auto t0 = Clock::now();
  step();
  const double s = seconds_since(t0);
  out.rss_growth = rss_bytes() - rss0;
  out.peak_growth = hwm_reset ? peak_rss_bytes() - rss0 : -1;
  return s;
}

void build_index(const PlannedRun& r, const search::MatrixView& base, BuildMeasurement& out) {
  out.index = search::make_index(r.method.canonical_build_spec());
  out.loaded = false;
  out.build_s = timed_with_memory([&] { out.index->build(base); }, out);
}

}  // namespace posebench::bench::detail

namespace posebench::bench {

PointMeasurement measure_point(const search::Index& index, const search::MatrixView& qv, int k,
                               const search::QueryParams* qp, const std::vector<int>& threads,
                               const search::Index* brute) {
  using namespace detail;
  PointMeasurement pm;
  const std::size_t mk = result_buffer_bytes(qv.rows, k) / (sizeof(std::int64_t) + sizeof(float));
  pm.ids.resize(mk);
  pm.dists.resize(mk);
  // 1. one batch on one thread: the raw results and the per-query statistics.
  const BatchTime first_batch = timed_batch(index, qv, k, qp, 1, pm.ids.data(), pm.dists.data(), &pm.stats);
  // 2. single-query calls on one thread: latency per query.
  pm.latency_us.resize(static_cast<std::size_t>(qv.rows));
  std::vector<std::int64_t> one_ids(k);
  std::vector<float> one_d(k);
  omp_set_num_threads(1);
  const double cpu0 = thread_cpu_s();
  const auto wall0 = Clock::now();
  for (std::int64_t i = 0; i < qv.rows; ++i) {
    const auto t0 = Clock::now();
    index.search({qv.row(i), 1, qv.cols}, k, one_ids.data(), one_d.data(), qp, nullptr);
    pm.latency_us[static_cast<std::size_t>(i)] = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
    if (!std::equal(one_ids.begin(), one_ids.end(), pm.ids.begin() + i * k)) ++pm.mismatches;
  }
  // CPU time of the whole single-query pass: unlike wall-clock latency it excludes time the process
  // spent descheduled, which on a shared machine can dominate the mean.
  pm.single_cpu_s = thread_cpu_s() - cpu0;
  pm.single_wall_s = seconds_since(wall0);
  // 3. throughput: best of repeated batches at every configured thread count.
  for (int t : threads) {
    const BatchTime b = best_batch(index, qv, k, qp, t, 0.25, 20, t == 1 ? first_batch : BatchTime{});
    const double qps = static_cast<double>(qv.rows) / b.wall_s;
    pm.qps_by_threads[std::to_string(t)] = qps;
    if (t == 1) {
      pm.qps1 = qps;
      pm.qps_cpu = b.cpu_s > 0 ? static_cast<double>(qv.rows) / b.cpu_s : qps;
    }
    pm.qps_all = qps;  // threads are sorted: the last is the largest
  }
  if (brute) {
    const Interleaved iv = interleaved_speedup(index, *brute, qv, k, qp);
    pm.interleaved_speedup = iv.median;
    pm.interleaved_min = iv.min;
    pm.interleaved_max = iv.max;
    pm.interleaved_rounds = iv.rounds;
  }
  return pm;
}

}  // namespace posebench::bench
