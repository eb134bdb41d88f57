#include "bench/harness/runner.h"

#include <omp.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <regex>
#include <set>
#include <sstream>
#include <thread>

#include "bench/harness/data_access.h"
#include "bench/harness/environment.h"
#include "bench/harness/metrics.h"
#include "bench/harness/results.h"
#include "datasets_tools/database.h"
#include "datasets_tools/durable.h"
#include "datasets_tools/npy.h"
#include "datasets_tools/sha256.h"
#include "search/registry.h"

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

namespace posebench::bench {
namespace {

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

std::string hms(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  const long t = std::lround(s);
  char buf[32];
  if (t >= 3600)
    std::snprintf(buf, sizeof buf, "%ldh%02ldm", t / 3600, (t / 60) % 60);
  else if (t >= 60)
    std::snprintf(buf, sizeof buf, "%ldm%02lds", t / 60, t % 60);
  else
    std::snprintf(buf, sizeof buf, "%lds", t);
  return buf;
}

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

// The spec of one sweep point: build params and query params together, e.g. "bbd(eps=0.2,leaf=8)".
std::string full_spec(const MethodConfig& m, const search::ParamMap& query) {
  search::ParamMap all = m.build;
  for (const auto& [k, v] : query) all[k] = v;
  if (all.empty()) return m.method;
  std::string out = m.method + "(";
  bool first = true;
  for (const auto& [k, v] : all) {
    out += (first ? "" : ",") + k + "=" + v;
    first = false;
  }
  return out + ")";
}

json signature_json(const PlannedRun& r, const Config& c) {
  json sweep = json::array();
  for (const auto& q : r.method.query_sweep) sweep.push_back(params_json(q));
  return {{"dataset", r.dataset},     {"build", r.build},           {"path", r.path}, {"query_files", r.query_files},
          {"spec", r.method.canonical_build_spec()}, {"query_sets", r.query_sets},
          {"max_queries", r.max_queries}, {"sweep", sweep},         {"k", c.k},
          {"threads", c.threads},     {"scale_size", r.scale_size}, {"scale_seed", r.scale_seed}};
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

struct Queries {
  std::string name;
  data::Array2D<float> queries;
  data::Array2D<std::int64_t> gt_ids;
  data::Array2D<float> gt_dists;
  search::MatrixView view() const { return {queries.data.data(), queries.rows, queries.cols}; }
};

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

json base_record(const PlannedRun& r, const Config& c, const std::string& query_set, const search::ParamMap& q) {
  json rec;
  rec["dataset"] = r.dataset;
  rec["query_set"] = query_set;
  rec["method"] = r.method.method;
  rec["library"] = r.method.library;
  rec["spec"] = full_spec(r.method, q);
  rec["config_spec"] = r.method.spec;
  rec["build_spec"] = r.method.canonical_build_spec();
  rec["build_params"] = params_json(r.method.build);
  rec["query_params"] = params_json(q);
  rec["query_label"] = query_label(q);
  // The method's traits travel with the record, so the report needs no list of methods.
  const search::MethodTraits& traits = search::method_info(r.method.method).traits;
  rec["exact"] = search::is_exact(search::ParsedSpec{r.method.method, r.method.build, q});
  rec["guarantee"] = traits.guarantee.empty() ? json(nullptr) : json(traits.guarantee);
  rec["k"] = c.k;
  rec["threads"] = c.threads.back();
  if (!r.scale_of.empty()) {
    rec["scale_of"] = r.scale_of;
    rec["scale_size"] = r.scale_size;
  }
  rec["status"] = "failed";
  rec["error"] = nullptr;
  return rec;
}

json failed_records(const PlannedRun& r, const Config& c, const std::string& error, const json& done) {
  json records = json::array();
  std::set<std::pair<std::string, std::string>> have;
  for (const auto& rec : done) {
    records.push_back(rec);
    have.insert({rec.value("query_set", ""), rec.value("query_label", "")});
  }
  for (const auto& qs : r.query_sets)
    for (const auto& q : r.method.query_sweep) {
      if (have.count({qs, query_label(q)})) continue;
      json rec = base_record(r, c, qs, q);
      rec["error"] = error;
      records.push_back(rec);
    }
  return records;
}

// sha256 of each raw file of one sweep point: resume checks them, so a raw folder that was deleted
// or damaged makes its run count as not done.
constexpr const char* kRawFiles[] = {"ids.npy", "dists.npy", "latency_us.npy"};

json raw_checksums(const fs::path& raw) {
  json sums = json::object();
  for (const char* f : kRawFiles) sums[f] = data::sha256_file((raw / f).string());
  return sums;
}

// The (query set, query label) pairs a run's records must cover, from its signature.
std::set<std::pair<std::string, std::string>> expected_points(const json& signature) {
  std::set<std::pair<std::string, std::string>> out;
  for (const auto& qs : signature.at("query_sets"))
    for (const auto& q : signature.at("sweep")) {
      search::ParamMap m;
      for (const auto& [k, v] : q.items()) m[k] = v.get<std::string>();
      out.insert({qs.get<std::string>(), query_label(m)});
    }
  return out;
}

json run_file(const PlannedRun& r, const Config& c, const json& dataset, const json& records, double wall_s) {
  bool ok = !records.empty();
  for (const auto& rec : records) ok = ok && rec.value("status", "") == "ok";
  json f;
  f["schema_version"] = kResultSchemaVersion;
  f["kind"] = "search-run";
  f["complete"] = true;
  f["status"] = ok ? "ok" : "failed";
  f["signature"] = signature_json(r, c).dump();
  f["run"] = {{"stem", r.stem},
              {"index", r.index},
              {"dataset", r.dataset},
              {"method", r.method.method},
              {"library", r.method.library},
              {"build_spec", r.method.canonical_build_spec()},
              {"config_spec", r.method.spec},
              {"config", c.file},
              {"config_name", c.name},
              {"time_budget_s", c.time_budget_s},
              {"wall_s", wall_s}};
  f["environment"] = environment_json();
  f["dataset"] = dataset;
  f["n_records"] = records.size();
  f["records"] = records;
  return f;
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

// The child's progress on disk, so the parent can keep finished records and name the phase a
// crashed or killed run died in.
class Partial {
 public:
  Partial(std::string path, const json* dataset) : path_(std::move(path)), dataset_(dataset) {}
  void update(const std::string& phase, const json& records) {
    write_json_atomic(path_, {{"phase", phase}, {"records", records}, {"dataset", *dataset_}});
  }
 private:
  std::string path_;
  const json* dataset_;
};

}  // namespace

std::pair<int, int> parse_shard(const std::string& text) {
  const auto slash = text.find('/');
  int i = -1, n = 0;
  try {
    if (slash == std::string::npos) throw std::invalid_argument("");
    std::size_t u1 = 0, u2 = 0;
    i = std::stoi(text.substr(0, slash), &u1);
    n = std::stoi(text.substr(slash + 1), &u2);
    if (u1 != slash || u2 != text.size() - slash - 1) throw std::invalid_argument("");
  } catch (const std::exception&) {
    throw std::invalid_argument("--shard '" + text + "': expected I/N with 0 <= I < N, e.g. 0/4");
  }
  if (n < 1 || i < 0 || i >= n)
    throw std::invalid_argument("--shard '" + text + "': expected I/N with 0 <= I < N, e.g. 0/4");
  return {i, n};
}

std::vector<PlannedRun> plan_runs(const Config& c) {
  std::vector<PlannedRun> runs;
  for (const auto& d : c.datasets)
    for (const auto& m : c.methods) {
      if (!m.only_datasets.empty() &&
          std::find(m.only_datasets.begin(), m.only_datasets.end(), d.name) == m.only_datasets.end())
        continue;
      PlannedRun r;
      r.dataset = r.source_dataset = d.name;
      r.build = d.build;
      r.path = d.path;
      r.query_sets = d.query_sets;
      r.query_files = d.query_files;
      r.max_queries = d.max_queries;
      if (const std::int64_t cap = m.query_cap(d.name); cap > 0)
        r.max_queries = r.max_queries > 0 ? std::min(r.max_queries, cap) : cap;
      r.method = m;
      runs.push_back(std::move(r));
    }
  if (c.scaling.enabled) {
    std::vector<std::int64_t> sizes = c.scaling.sizes;
    std::sort(sizes.begin(), sizes.end());
    sizes.erase(std::unique(sizes.begin(), sizes.end()), sizes.end());
    for (std::int64_t n : sizes)
      for (const auto& m : c.scaling.methods) {
        PlannedRun r;
        r.dataset = c.scaling.dataset + "@" + std::to_string(n);
        r.source_dataset = c.scaling.dataset;
        r.scale_of = c.scaling.dataset;
        r.scale_size = n;
        r.scale_seed = c.scaling.seed;
        r.build = c.scaling.build;
        r.path = c.scaling.path;
        r.query_sets = {c.scaling.query_set};
        r.max_queries = c.scaling.max_queries;
        if (const std::int64_t cap = m.query_cap(r.dataset); cap > 0) r.max_queries = std::min(r.max_queries, cap);
        r.method = m;
        runs.push_back(std::move(r));
      }
  }
  std::map<std::string, std::string> stems;
  for (std::size_t i = 0; i < runs.size(); ++i) {
    auto& r = runs[i];
    r.index = static_cast<int>(i);
    r.stem = run_stem(r.dataset, r.method.canonical_build_spec());
    const std::string id = r.dataset + " " + r.method.canonical_build_spec();
    auto [it, fresh] = stems.emplace(r.stem, id);
    if (!fresh)
      throw ConfigError(c.file + ": runs '" + it->second + "' and '" + id + "' would share the result file '" +
                        r.stem + ".json'");
    r.signature = signature_json(r, c).dump();
  }
  return runs;
}

std::vector<PlannedRun> select_shard(const std::vector<PlannedRun>& runs, int shard, int count) {
  if (count < 1 || shard < 0 || shard >= count)
    throw std::invalid_argument("shard " + std::to_string(shard) + "/" + std::to_string(count) +
                                ": expected 0 <= I < N");
  std::vector<PlannedRun> out;
  for (const auto& r : runs)
    if (r.index % count == shard) out.push_back(r);
  return out;
}

std::string run_file_incomplete(const std::string& file, const std::string& signature, bool allow_failed) {
  if (!fs::exists(file)) return "no result file";
  try {
    const json j = read_json(file);
    if (j.value("schema_version", -1) != kResultSchemaVersion || j.value("kind", "") != "search-run")
      return "not a search-run file of schema_version 1";
    if (!j.value("complete", false)) return "not marked complete";
    if (j.value("signature", "") != signature) return "the config changed";
    if (!allow_failed && j.value("status", "") != "ok") return "failed (--retry-failed)";
    // Every planned sweep point once, and every ok record's raw files as they were written.
    const json& records = j.at("records");
    if (!j.contains("n_records") || j["n_records"] != records.size())
      return "holds " + std::to_string(records.size()) + " records, the file says " + j.value("n_records", json()).dump();
    std::set<std::pair<std::string, std::string>> want = expected_points(json::parse(signature)), have;
    for (const auto& rec : records) {
      const std::pair<std::string, std::string> point{rec.value("query_set", ""), rec.value("query_label", "")};
      if (!want.count(point)) return "unexpected record " + point.first + " " + point.second;
      if (!have.insert(point).second) return "duplicate record " + point.first + " " + point.second;
      if (rec.value("status", "") != "ok") continue;
      if (!rec.contains("raw") || !rec.contains("raw_sha256")) return "record " + point.first + " " + point.second + " has no raw checksums";
      const fs::path raw = fs::path(file).parent_path().parent_path() / rec["raw"].get<std::string>();
      for (const char* f : kRawFiles) {
        const fs::path p = raw / f;
        if (!fs::exists(p)) return "raw file " + p.string() + " is missing";
        if (data::sha256_file(p.string()) != rec["raw_sha256"].value(f, "")) return "raw file " + p.string() + " changed";
      }
    }
    if (have.size() != want.size())
      return std::to_string(want.size() - have.size()) + " of " + std::to_string(want.size()) + " records missing";
    return "";
  } catch (const std::exception& e) {
    return std::string("unreadable: ") + e.what();
  }
}

bool run_file_complete(const std::string& file, const std::string& signature, bool allow_failed) {
  return run_file_incomplete(file, signature, allow_failed).empty();
}

void execute_run(const PlannedRun& r, const Config& c, const std::string& db_folder, const std::string& out_dir,
                 const std::string& prefix, bool quiet) {
  const auto t_run = Clock::now();
  const std::string result_path = (fs::path(out_dir) / "runs" / (r.stem + ".json")).string();
  json records = json::array();
  json dataset = {{"name", r.dataset}};
  Partial partial(result_path + ".partial", &dataset);
  auto say = [&](const std::string& what) {
    if (!quiet) std::cerr << prefix << " " << r.dataset << " " << r.method.canonical_build_spec() << ": " << what << "\n";
  };

  std::unique_ptr<search::Index> index;
  data::PoseDatabase db;
  data::Array2D<float> scaled;
  search::MatrixView base;
  std::vector<Queries> sets;
  double build_s = 0;
  std::int64_t rss_growth = 0, peak_growth = -1;
  try {
    partial.update("loading database", records);
    db = data::load_database(db_folder, /*with_queries=*/true);
    dataset = dataset_fingerprint(db, r.dataset);
    std::vector<bool> from_file;
    for (const auto& name : r.query_sets) {
      auto file = r.query_files.find(name);
      if (file != r.query_files.end()) {
        const auto all = data::read_npy<float>(file->second);
        if (all.cols != db.dim())
          throw std::runtime_error("query file '" + file->second + "' has " + std::to_string(all.cols) +
                                   " columns, the database has " + std::to_string(db.dim()));
        sets.push_back({name, take_rows(all, query_rows(all.rows, r.max_queries)), {}, {}});
        from_file.push_back(true);
        continue;
      }
      const data::QuerySet& qs = db.query_set(name);
      const auto rows = query_rows(qs.queries.rows, r.max_queries);
      Queries q{name, take_rows(qs.queries, rows), take_rows(qs.gt_ids, rows), take_rows(qs.gt_dists, rows)};
      sets.push_back(std::move(q));
      from_file.push_back(false);
    }
    if (r.scale_size > 0) {
      partial.update("making the scaling database", records);
      scaled = scaling_base(db.features, r.scale_size, r.scale_seed);
      base = {scaled.data.data(), scaled.rows, scaled.cols};
      dataset["scale_of"] = r.scale_of;
      dataset["source_n_base"] = db.size();
      dataset["n_base"] = scaled.rows;
      dataset["mirrored_rows"] = std::max<std::int64_t>(0, scaled.rows - db.size());
      dataset["scale_seed"] = r.scale_seed;
      const fs::path gt = fs::path(out_dir) / "gt" / sanitize(r.dataset + "-seed" + std::to_string(r.scale_seed));
      for (auto& q : sets)
        if (cached_ground_truth(q, base, gt / q.name))
          say("computed exact ground truth of '" + q.name + "' over " + std::to_string(scaled.rows) + " rows (cached in " +
              out_dir + "/gt)");
    } else {
      base = db.view();
      for (std::size_t i = 0; i < sets.size(); ++i) {
        if (!from_file[i]) continue;
        const std::string file = r.query_files.at(sets[i].name);
        const fs::path gt = fs::path(out_dir) / "gt" / sanitize(r.dataset) /
                            (sanitize(sets[i].name) + "-" + data::sha256_file(file).substr(0, 16) + "-" +
                             std::to_string(sets[i].queries.rows));
        if (cached_ground_truth(sets[i], base, gt))
          say("computed exact ground truth of query file '" + file + "' (cached in " + gt.string() + ")");
      }
    }
    for (const auto& q : sets)
      if (c.k > q.gt_ids.cols)
        throw std::runtime_error("k = " + std::to_string(c.k) + " exceeds the " + std::to_string(q.gt_ids.cols) +
                                 " stored true neighbours of query set '" + q.name + "'");

    partial.update("building", records);
    say("building over " + std::to_string(base.rows) + " x " + std::to_string(base.cols));
    omp_set_num_threads(1);  // builds are single-threaded for every method, so build_s compares
    index = search::make_index(r.method.canonical_build_spec());
    const std::int64_t rss0 = rss_bytes();
    const bool hwm_reset = reset_peak_rss();
    const auto t0 = Clock::now();
    index->build(base);
    build_s = seconds_since(t0);
    rss_growth = rss_bytes() - rss0;
    if (hwm_reset) peak_growth = peak_rss_bytes() - rss0;
  } catch (const std::exception& e) {
    const std::string phase = index ? "build" : "setup";
    say(std::string("FAILED during ") + phase + ": " + e.what());
    write_json_atomic(result_path, run_file(r, c, dataset, failed_records(r, c, phase + " failed: " + e.what(), records),
                                            seconds_since(t_run)));
    fs::remove(result_path + ".partial");
    return;
  }

  const int total_points = static_cast<int>(sets.size() * r.method.query_sweep.size());
  int point = 0;
  for (const auto& q : sets) {
    const search::MatrixView qv = q.view();
    const int k = c.k;
    for (const auto& qp_map : r.method.query_sweep) {
      ++point;
      json rec = base_record(r, c, q.name, qp_map);
      const std::string label = q.name + " " + query_label(qp_map);
      say("query " + std::to_string(point) + "/" + std::to_string(total_points) + " (" + label + "), run elapsed " +
          hms(seconds_since(t_run)));
      partial.update("query " + label, records);
      try {
        rec["n_base"] = base.rows;
        rec["n_query"] = qv.rows;
        rec["dim"] = base.cols;
        rec["build_s"] = build_s;
        rec["index_bytes"] = index->memory_bytes();
        rec["build_rss_growth_bytes"] = rss_growth;
        rec["build_peak_rss_growth_bytes"] = peak_growth;
        const auto qp = index->make_query_params(qp_map);
        const std::size_t mk = result_buffer_bytes(qv.rows, k) / (sizeof(std::int64_t) + sizeof(float));
        std::vector<std::int64_t> ids(mk);
        std::vector<float> dists(mk);
        search::SearchStats stats;
        // 1. one batch on one thread: the raw results and the per-query statistics.
        const BatchTime first_batch = timed_batch(*index, qv, k, qp.get(), 1, ids.data(), dists.data(), &stats);
        // 2. single-query calls on one thread: latency per query.
        std::vector<double> lat(static_cast<std::size_t>(qv.rows));
        std::vector<std::int64_t> one_ids(k);
        std::vector<float> one_d(k);
        std::int64_t mismatches = 0;
        omp_set_num_threads(1);
        const double cpu0 = thread_cpu_s();
        const auto wall0 = Clock::now();
        for (std::int64_t i = 0; i < qv.rows; ++i) {
          const auto t0 = Clock::now();
          index->search({qv.row(i), 1, qv.cols}, k, one_ids.data(), one_d.data(), qp.get(), nullptr);
          lat[static_cast<std::size_t>(i)] = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
          if (!std::equal(one_ids.begin(), one_ids.end(), ids.begin() + i * k)) ++mismatches;
        }
        // CPU time of the whole single-query pass: unlike wall-clock latency it excludes time the
        // process spent descheduled, which on a shared machine can dominate the mean.
        const double single_cpu_s = thread_cpu_s() - cpu0;
        const double single_wall_s = seconds_since(wall0);
        // 3. throughput: best of repeated batches at every configured thread count.
        json qps_by = json::object();
        double qps1 = 0, qps_all = 0, qps_cpu = 0;
        for (int t : c.threads) {
          const BatchTime b = best_batch(*index, qv, k, qp.get(), t, 0.25, 20, t == 1 ? first_batch : BatchTime{});
          const double qps = static_cast<double>(qv.rows) / b.wall_s;
          qps_by[std::to_string(t)] = qps;
          if (t == 1) {
            qps1 = qps;
            qps_cpu = b.cpu_s > 0 ? static_cast<double>(qv.rows) / b.cpu_s : qps;
          }
          qps_all = qps;  // threads are sorted: the last is the largest
        }
        // 4. raw results, then metrics from them.
        const fs::path raw = fs::path(out_dir) / "raw" / r.stem / sanitize(q.name) / sanitize(query_label(qp_map));
        fs::create_directories(raw);
        data::remove_stale_temporaries(raw);
        data::write_npy((raw / "ids.npy").string(), ids.data(), qv.rows, k);
        data::write_npy((raw / "dists.npy").string(), dists.data(), qv.rows, k);
        std::vector<float> lat_f(lat.begin(), lat.end());
        data::write_npy((raw / "latency_us.npy").string(), lat_f.data(), qv.rows, 1);
        rec["raw"] = fs::relative(raw, out_dir).string();
        rec["raw_sha256"] = raw_checksums(raw);

        const AccuracyMetrics a = accuracy_metrics(base, qv, ids.data(), dists.data(), k, q.gt_ids.data.data(),
                                                   q.gt_dists.data.data(), static_cast<int>(q.gt_ids.cols));
        rec["recall_at_1"] = a.recall_at_1;
        rec["recall_at_k"] = a.recall_at_k;
        rec["exact_nn_rate"] = a.exact_nn_rate;
        rec["mean_dist_ratio"] = a.mean_dist_ratio;
        rec["max_dist_ratio"] = a.max_dist_ratio;
        rec["zero_true_distance_pairs"] = a.zero_true_pairs;
        rec["missing_results"] = a.missing_results;
        rec["max_reported_dist_error"] = a.max_reported_dist_error;
        rec["latency_us_mean"] = mean(lat);
        rec["latency_us_p50"] = percentile(lat, 50);
        rec["latency_us_p99"] = percentile(lat, 99);
        rec["latency_us_max"] = percentile(lat, 100);
        rec["latency_cpu_us_mean"] = single_cpu_s * 1e6 / static_cast<double>(std::max<std::int64_t>(1, qv.rows));
        rec["single_pass_cpu_share"] = single_wall_s > 0 ? single_cpu_s / single_wall_s : 1.0;
        rec["qps"] = qps1;
        rec["qps_cpu"] = qps_cpu;
        rec["qps_all_threads"] = qps_all;
        rec["qps_by_threads"] = qps_by;
        const double m = static_cast<double>(std::max<std::int64_t>(1, qv.rows));
        // A method that found neighbours evaluated distances; zero means it does not count them
        // (some peer libraries): null, not a misleading 0.
        rec["dist_evals_mean"] = stats.dist_evals > 0 || base.rows == 0
                                     ? json(static_cast<double>(stats.dist_evals) / m)
                                     : json(nullptr);
        rec["nodes_visited_mean"] = static_cast<double>(stats.nodes_visited) / m;
        rec["candidates_mean"] = static_cast<double>(stats.candidates) / m;
        rec["combine_us_mean"] = stats.combine_seconds * 1e6 / m;
        rec["single_vs_batch_mismatches"] = mismatches;
        // Any method whose traits promise a distance bound has it checked on every query.
        const search::ParsedSpec point_spec{r.method.method, r.method.build, qp_map};
        if (const double bound = search::distance_bound(point_spec); bound > 0) {
          double worst = 0;
          const std::int64_t bad = guarantee_violations(base, qv, ids.data(), k, q.gt_dists.data.data(),
                                                        static_cast<int>(q.gt_ids.cols), bound - 1.0, &worst);
          rec["guarantee_bound"] = bound;
          rec["guarantee_held"] = bad == 0;
          rec["guarantee_violations"] = bad;
          rec["guarantee_worst_ratio"] = worst;
        }
        rec["status"] = "ok";
        say("  recall@" + std::to_string(k) + " " + std::to_string(a.recall_at_k).substr(0, 6) + ", " +
            std::to_string(static_cast<long>(std::lround(mean(lat)))) + " us/query, " +
            std::to_string(static_cast<long>(std::lround(qps1))) + " qps");
      } catch (const std::exception& e) {
        rec["error"] = std::string("query ") + label + " failed: " + e.what();
        say(std::string("  FAILED: ") + e.what());
      }
      records.push_back(rec);
    }
  }
  write_json_atomic(result_path, run_file(r, c, dataset, records, seconds_since(t_run)));
  fs::remove(result_path + ".partial");
}

namespace {

// A child of `posebench run` dies with it: when the command is killed, an orphaned run must not go
// on writing into the results folder beside the run a --resume starts.
void die_with_parent(pid_t parent) {
  prctl(PR_SET_PDEATHSIG, SIGKILL);
  if (getppid() != parent) _exit(1);  // the parent died before prctl took effect
}

// Locates (building if needed) a database in a forked child; the path comes back through a pipe.
std::string locate_in_child(const PlannedRun& r, const RunOptions& o) {
  const pid_t parent = getpid();
  int fds[2];
  if (pipe(fds) != 0) throw std::runtime_error("pipe() failed");
  std::cout.flush();
  std::cerr.flush();
  const pid_t pid = fork();
  if (pid < 0) throw std::runtime_error("fork() failed: " + std::string(std::strerror(errno)));
  if (pid == 0) {
    die_with_parent(parent);
    close(fds[0]);
    std::string msg;
    int code = 0;
    try {
      msg = "ok " + locate_database(r.source_dataset, r.build, r.path, o.data_dir, o.quiet);
    } catch (const std::exception& e) {
      msg = std::string("error ") + e.what();
      code = 1;
    }
    const char* p = msg.data();
    std::size_t left = msg.size();
    while (left > 0) {
      const ssize_t w = write(fds[1], p, left);
      if (w <= 0) break;
      p += w;
      left -= static_cast<std::size_t>(w);
    }
    close(fds[1]);
    std::cerr.flush();
    _exit(code);
  }
  close(fds[1]);
  std::string msg;
  char buf[4096];
  ssize_t n;
  while ((n = read(fds[0], buf, sizeof buf)) > 0) msg.append(buf, static_cast<std::size_t>(n));
  close(fds[0]);
  int status = 0;
  waitpid(pid, &status, 0);
  if (msg.rfind("ok ", 0) == 0) return msg.substr(3);
  if (msg.rfind("error ", 0) == 0) throw std::runtime_error(msg.substr(6));
  throw std::runtime_error("preparing dataset '" + r.source_dataset + "' crashed (status " + std::to_string(status) + ")");
}

std::string describe_status(int status) {
  if (WIFSIGNALED(status)) {
    const int sig = WTERMSIG(status);
    return "crashed with signal " + std::to_string(sig) + " (" + strsignal(sig) + ")";
  }
  if (WIFEXITED(status)) return "exited with code " + std::to_string(WEXITSTATUS(status));
  return "ended with status " + std::to_string(status);
}

}  // namespace

RunSummary run_benchmarks(const Config& c, const RunOptions& o) {
  const auto t_start = Clock::now();
  RunSummary sum;
  // Every check that can fail happens before the first run.
  std::regex only;
  if (!o.only.empty()) {
    try {
      only = std::regex(o.only);
    } catch (const std::regex_error& e) {
      throw std::invalid_argument("--only '" + o.only + "' is not a valid regular expression: " + e.what());
    }
  }
  const std::vector<PlannedRun> all = plan_runs(c);
  sum.planned = static_cast<int>(all.size());
  std::vector<PlannedRun> runs;
  for (const auto& r : select_shard(all, o.shard_index, o.shard_count))
    if (o.only.empty() || std::regex_search(r.stem, only)) runs.push_back(r);
  sum.selected = static_cast<int>(runs.size());
  if (o.list_only) {
    for (const auto& r : runs) std::cout << r.index << "\t" << r.stem << "\n";
    return sum;
  }
  prepare_results_folder(o.out_dir);
  (void)environment_json();  // computed once here (git, dpkg queries) and inherited by every child

  std::vector<PlannedRun> todo;
  for (const auto& r : runs) {
    const std::string file = (fs::path(o.out_dir) / "runs" / (r.stem + ".json")).string();
    if (o.resume) {
      const std::string why = run_file_incomplete(file, r.signature, !o.retry_failed);
      if (why.empty()) {
        ++sum.skipped;
        continue;
      }
      if (fs::exists(file)) std::cerr << "posebench run: --resume: redoing " << r.stem << ": " << why << "\n";
    }
    todo.push_back(r);
  }
  if (!o.quiet)
    std::cerr << "posebench run: " << c.name << ": " << sum.planned << " runs planned, " << sum.selected
              << " in shard " << o.shard_index << "/" << o.shard_count << (o.only.empty() ? "" : " matching --only")
              << ", " << sum.skipped << " already done (--resume), " << todo.size() << " to run -> " << o.out_dir
              << "\n";

  // Locate or build every database the selected runs need, and check their query sets exist.
  std::map<std::string, std::string> folders;  // key: dataset + build + path
  auto key_of = [](const PlannedRun& r) { return r.source_dataset + "|" + r.build.dump() + "|" + r.path; };
  for (const auto& r : todo) {
    const std::string key = key_of(r);
    if (folders.count(key)) continue;
    if (!o.quiet) std::cerr << "preparing dataset '" << r.source_dataset << "'\n";
    const std::string folder = locate_in_child(r, o);
    for (const auto& [name, file] : r.query_files)
      if (!fs::exists(file))
        throw std::runtime_error("dataset '" + r.source_dataset + "': query file '" + file + "' of set '" + name +
                                 "' does not exist");
    for (const auto& qs : r.query_sets)
      if (!r.query_files.count(qs) && !fs::exists(fs::path(folder) / "queries" / qs / "queries.npy"))
        throw std::runtime_error("dataset '" + r.source_dataset + "' (" + folder + ") has no query set '" + qs +
                                 "' (queries/" + qs + "/queries.npy)");
    if (r.scale_size > 0) {
      const json manifest = read_json((fs::path(folder) / "manifest.json").string());
      const std::int64_t n = manifest.value("n", static_cast<std::int64_t>(-1));
      if (n > 0 && r.scale_size > 2 * n)
        throw ConfigError(c.file + ": scaling size " + std::to_string(r.scale_size) + " exceeds twice '" +
                          r.source_dataset + "' (" + std::to_string(n) + " rows, with mirrored copies at most " +
                          std::to_string(2 * n) + ")");
    }
    // Hashed once here: the run children fork from this process and inherit the result.
    data::verify_database_features(folder);
    folders[key] = folder;
  }

  double done_s = 0;
  for (std::size_t i = 0; i < todo.size(); ++i) {
    const PlannedRun& r = todo[i];
    const double elapsed = seconds_since(t_start);
    const double eta = i ? done_s / static_cast<double>(i) * static_cast<double>(todo.size() - i) : NAN;
    const std::string prefix = "[run " + std::to_string(i + 1) + "/" + std::to_string(todo.size()) + " | " +
                               hms(elapsed) + " elapsed, ETA " + hms(eta) + "]";
    const std::string folder = folders.at(key_of(r));
    const std::string result_path = (fs::path(o.out_dir) / "runs" / (r.stem + ".json")).string();
    const std::string partial_path = result_path + ".partial";
    fs::remove(partial_path);
    const auto t_run = Clock::now();
    std::cout.flush();
    std::cerr.flush();
    const pid_t parent = getpid();
    const pid_t pid = fork();
    if (pid < 0) throw std::runtime_error("fork() failed: " + std::string(std::strerror(errno)));
    if (pid == 0) {
      die_with_parent(parent);
      int code = 0;
      try {
        execute_run(r, c, folder, o.out_dir, prefix, o.quiet);
      } catch (const std::exception& e) {
        std::cerr << prefix << " " << r.stem << ": " << e.what() << "\n";
        code = 3;
      }
      std::cerr.flush();
      _exit(code);  // no atexit handlers or static destructors of the parent in the child
    }
    int status = 0;
    bool timed_out = false;
    while (true) {
      const pid_t w = waitpid(pid, &status, WNOHANG);
      if (w == pid) break;
      if (w < 0 && errno != EINTR) break;
      if (seconds_since(t_run) > c.time_budget_s) {
        kill(pid, SIGKILL);
        waitpid(pid, &status, 0);
        timed_out = true;
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    const double run_s = seconds_since(t_run);
    done_s += run_s;
    const bool child_ok = !timed_out && WIFEXITED(status) && WEXITSTATUS(status) == 0 && fs::exists(result_path);
    if (!child_ok) {
      json done = json::array();
      json dataset = {{"name", r.dataset}, {"path", folder}};
      std::string phase = "start";
      try {
        if (fs::exists(partial_path)) {
          const json p = read_json(partial_path);
          done = p.value("records", json::array());
          phase = p.value("phase", phase);
          if (p.contains("dataset") && p["dataset"].is_object()) dataset = p["dataset"];
        }
      } catch (const std::exception&) {
      }
      std::ostringstream err;
      char budget[32];
      std::snprintf(budget, sizeof budget, "%g", c.time_budget_s);
      if (timed_out)
        err << "exceeded the time budget of " << budget << " s (killed during: " << phase << ")";
      else
        err << "the run's process " << describe_status(status) << " during: " << phase;
      fs::remove(result_path);
      write_json_atomic(result_path, run_file(r, c, dataset, failed_records(r, c, err.str(), done), run_s));
      fs::remove(partial_path);
      if (!o.quiet) std::cerr << prefix << " " << r.stem << ": FAILED: " << err.str() << "\n";
    }
    bool ok = false;
    try {
      ok = read_json(result_path).value("status", "") == "ok";
    } catch (const std::exception&) {
    }
    if (ok) {
      ++sum.ok;
    } else {
      ++sum.failed;
      sum.failed_stems.push_back(r.stem);
    }
    if (!o.quiet)
      std::cerr << prefix << " " << r.stem << ": " << (ok ? "ok" : "failed") << " in " << hms(run_s) << "\n";
  }
  sum.wall_s = seconds_since(t_start);
  if (!o.quiet)
    std::cerr << "posebench run: " << sum.ok << " ok, " << sum.failed << " failed, " << sum.skipped
              << " skipped in " << hms(sum.wall_s) << " -> " << o.out_dir << "/runs\n";
  return sum;
}

}  // namespace posebench::bench
