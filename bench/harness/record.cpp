// Record: a run's measurements and the metrics computed from its raw results become JSON — one record
// per sweep point (with the method's traits), the raw .npy files and their checksums, the run file, and
// the .partial progress file a supervisor reads when a child dies.
#include <cmath>
#include <filesystem>

#include "bench/harness/environment.h"
#include "bench/harness/metrics.h"
#include "bench/harness/results.h"
#include "bench/harness/run_steps.h"
#include "datasets_tools/durable.h"
#include "datasets_tools/npy.h"
#include "datasets_tools/sha256.h"
#include "search/registry.h"

namespace fs = std::filesystem;
using nlohmann::json;

namespace posebench::bench::detail {
namespace {

// sha256 of each raw file of one sweep point: resume checks them, so a raw folder that was deleted
// or damaged makes its run count as not done.
constexpr const char* kRawFiles[] = {"ids.npy", "dists.npy", "latency_us.npy"};

json raw_checksums(const fs::path& raw) {
  json sums = json::object();
  for (const char* f : kRawFiles) sums[f] = data::sha256_file((raw / f).string());
  return sums;
}


// The spec of one sweep point: build params and query params together, e.g. "bbd(eps=0.2,leaf=8)".
std::string full_spec(const MethodConfig& m, const search::ParamMap& query) {
  search::ParamMap all = m.build;
  for (const auto& [k, v] : query) all[k] = v;
  return search::canonical_spec(m.method, all);
}

}  // namespace

fs::path write_raw_results(const fs::path& raw, const std::vector<std::int64_t>& ids, const std::vector<float>& dists,
                           const std::vector<double>& latency_us, std::int64_t m, int k) {
  fs::create_directories(raw);
  data::remove_stale_temporaries(raw);
  data::write_npy((raw / "ids.npy").string(), ids.data(), m, k);
  data::write_npy((raw / "dists.npy").string(), dists.data(), m, k);
  const std::vector<float> lat(latency_us.begin(), latency_us.end());
  data::write_npy((raw / "latency_us.npy").string(), lat.data(), m, 1);
  return raw;
}

namespace {

fs::path write_raw(const PlannedRun& r, const Queries& q, const search::ParamMap& qp_map, int k,
                   const PointMeasurement& pm, const std::string& out_dir) {
  return write_raw_results(fs::path(out_dir) / "raw" / r.stem / sanitize(q.name) / sanitize(query_label(qp_map)),
                           pm.ids, pm.dists, pm.latency_us, q.queries.rows, k);
}

void record_accuracy(json& rec, const RunInputs& in, const Queries& q, int k, const PointMeasurement& pm) {
  const AccuracyMetrics a = accuracy_metrics(in.base, q.view(), pm.ids.data(), pm.dists.data(), k,
                                             q.gt_ids.data.data(), q.gt_dists.data.data(),
                                             static_cast<int>(q.gt_ids.cols));
  rec["recall_at_1"] = a.recall_at_1;
  rec["recall_at_k"] = a.recall_at_k;
  rec["exact_nn_rate"] = a.exact_nn_rate;
  rec["mean_dist_ratio"] = a.mean_dist_ratio;
  rec["max_dist_ratio"] = a.max_dist_ratio;
  rec["zero_true_distance_pairs"] = a.zero_true_pairs;
  rec["missing_results"] = a.missing_results;
  rec["max_reported_dist_error"] = a.max_reported_dist_error;
}

void record_timing(json& rec, const search::MatrixView& base, std::int64_t rows, const PointMeasurement& pm) {
  const auto& lat = pm.latency_us;
  rec["latency_us_mean"] = mean(lat);
  rec["latency_us_p50"] = percentile(lat, 50);
  rec["latency_us_p99"] = percentile(lat, 99);
  rec["latency_us_max"] = percentile(lat, 100);
  const double m = static_cast<double>(std::max<std::int64_t>(1, rows));
  rec["latency_cpu_us_mean"] = pm.single_cpu_s * 1e6 / m;
  rec["single_pass_cpu_share"] = pm.single_wall_s > 0 ? pm.single_cpu_s / pm.single_wall_s : 1.0;
  rec["qps"] = pm.qps1;
  rec["qps_cpu"] = pm.qps_cpu;
  rec["qps_all_threads"] = pm.qps_all;
  rec["qps_by_threads"] = pm.qps_by_threads;
  if (pm.interleaved_rounds > 0) {
    rec["speedup_vs_brute_interleaved"] = pm.interleaved_speedup;
    rec["speedup_vs_brute_interleaved_range"] = {pm.interleaved_min, pm.interleaved_max};
    rec["speedup_vs_brute_interleaved_rounds"] = pm.interleaved_rounds;
  }
  // A method that found neighbours evaluated distances; zero means it does not count them
  // (some peer libraries): null, not a misleading 0.
  rec["dist_evals_mean"] = pm.stats.dist_evals > 0 || base.rows == 0
                               ? json(static_cast<double>(pm.stats.dist_evals) / m)
                               : json(nullptr);
  rec["nodes_visited_mean"] = static_cast<double>(pm.stats.nodes_visited) / m;
  rec["candidates_mean"] = static_cast<double>(pm.stats.candidates) / m;
  rec["combine_us_mean"] = pm.stats.combine_seconds * 1e6 / m;
  rec["single_vs_batch_mismatches"] = pm.mismatches;
}

// Any method whose traits promise a distance bound has it checked on every query.
void record_guarantee(json& rec, const PlannedRun& r, const RunInputs& in, const Queries& q,
                      const search::ParamMap& qp_map, int k, const PointMeasurement& pm) {
  const search::ParsedSpec point_spec{r.method.method, r.method.build, qp_map};
  const double bound = search::distance_bound(point_spec);
  if (bound <= 0) return;
  double worst = 0;
  const std::int64_t bad = guarantee_violations(in.base, q.view(), pm.ids.data(), k, q.gt_dists.data.data(),
                                                static_cast<int>(q.gt_ids.cols), bound - 1.0, &worst);
  rec["guarantee_bound"] = bound;
  rec["guarantee_held"] = bad == 0;
  rec["guarantee_violations"] = bad;
  rec["guarantee_worst_ratio"] = worst;
}

}  // namespace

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

void Partial::update(const std::string& phase, const json& records) {
  write_json_atomic(path_, {{"phase", phase}, {"records", records}, {"dataset", *dataset_}});
}

void record_build(json& rec, const RunInputs& in, const Queries& q, const BuildMeasurement& b) {
  rec["n_base"] = in.base.rows;
  rec["n_query"] = q.queries.rows;
  rec["dim"] = in.base.cols;
  rec["index_bytes"] = b.index->memory_bytes();
  // Build figures only for a build; a loaded index has load figures instead (index_cache.cpp).
  const auto number_or_null = [](double v) { return std::isfinite(v) ? json(v) : json(nullptr); };
  rec["index_source"] = b.loaded ? "loaded" : "built";
  rec["build_s"] = b.loaded ? json(nullptr) : json(b.build_s);
  rec["build_rss_growth_bytes"] = b.loaded ? json(nullptr) : json(b.rss_growth);
  rec["build_peak_rss_growth_bytes"] = b.loaded ? json(nullptr) : json(b.peak_growth);
  if (b.loaded) {
    rec["load_s"] = b.load_s;
    rec["load_rss_growth_bytes"] = b.rss_growth;
    rec["cached_build_s"] = number_or_null(b.cached_build_s);
  }
  if (!b.cache_file.empty()) {
    rec["index_file"] = b.cache_file;
    rec["index_file_bytes"] = b.file_bytes >= 0 ? json(b.file_bytes) : json(nullptr);
    if (!b.loaded) rec["save_s"] = number_or_null(b.save_s);
  }
  if (!b.cache_note.empty()) rec["index_cache_note"] = b.cache_note;
}

void record_point(json& rec, const PlannedRun& r, const RunInputs& in, const Queries& q, const search::ParamMap& qp_map,
                  int k, const PointMeasurement& pm, const std::string& out_dir) {
  const fs::path raw = write_raw(r, q, qp_map, k, pm, out_dir);
  rec["raw"] = fs::relative(raw, out_dir).string();
  rec["raw_sha256"] = raw_checksums(raw);
  record_accuracy(rec, in, q, k, pm);
  record_timing(rec, in.base, q.queries.rows, pm);
  record_guarantee(rec, r, in, q, qp_map, k, pm);
  rec["status"] = "ok";
}

}  // namespace posebench::bench::detail
