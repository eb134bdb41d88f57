// Stream runs (config "streams", docs/streams.md): one child per stream method. It builds the method
// and the cold baseline (kdtree unless configured) over the base, then for every stream source times
// cold baseline search() and the method's stream on the same queries, alternately, keeping each one's
// best mean (the least disturbed by other processes on a shared machine), and records the speed-up,
// the warm fraction and whether every stream answer was bit-identical to the cold baseline's.
#include <algorithm>
#include <filesystem>
#include <iostream>
#include <map>

#include "bench/harness/cost.h"
#include "bench/harness/results.h"
#include "bench/harness/run_steps.h"
#include "bench/harness/streams.h"
#include "datasets_tools/durable.h"
#include "datasets_tools/npy.h"
#include "datasets_tools/sha256.h"
#include "search/registry.h"

namespace fs = std::filesystem;
using nlohmann::json;

namespace posebench::bench::detail {
namespace {

// A source name's parts: "heldout@30hz", "cross-style-exhausted@60hz-every5", "folder:ragdoll".
struct SourceName {
  std::string kind;  // heldout | cross | folder
  std::string by, value, folder;
  double rate = 0;
  int interval = 1;
};

SourceName parse_source(const std::string& name) {
  SourceName s;
  if (name.rfind("folder:", 0) == 0) {
    s.kind = "folder";
    s.folder = name.substr(7);
    return s;
  }
  const auto at = name.find('@');
  s.rate = std::stod(name.substr(at + 1));
  if (const auto every = name.find("-every", at); every != std::string::npos) s.interval = std::stoi(name.substr(every + 6));
  const std::string head = name.substr(0, at);
  if (head == "heldout") {
    s.kind = "heldout";
    return s;
  }
  s.kind = "cross";  // cross-<by>-<value>
  const auto dash = head.find('-', 6);
  s.by = head.substr(6, dash - 6);
  s.value = head.substr(dash + 1);
  return s;
}

// The indexes of one base: the method, and the cold baseline (the same object when the specs agree).
struct BuiltBase {
  data::Array2D<float> owned;  // cross bases; the database's own base is viewed in place
  search::MatrixView base;
  BuildMeasurement built;
  std::unique_ptr<search::Index> baseline_owned;
  const search::Index* baseline = nullptr;
  nlohmann::json meta = nlohmann::json::object();
};

void build_base(const PlannedRun& r, const StreamsConfig& sc, BuiltBase& b) {
  build_index(r, b.base, b.built);
  const search::ParsedSpec bp = search::parse_spec(sc.baseline);
  if (search::canonical_spec(bp.method, bp.build) == r.method.canonical_build_spec()) {
    b.baseline = b.built.index.get();
  } else {
    b.baseline_owned = search::make_index(sc.baseline);
    b.baseline_owned->build(b.base);
    b.baseline = b.baseline_owned.get();
  }
}

fs::path write_stream_raw(const PlannedRun& r, const std::string& source, const std::string& label, int k,
                          const StreamPass& p, std::int64_t m, const std::string& out_dir) {
  return write_raw_results(fs::path(out_dir) / "raw" / r.stem / sanitize(source) / sanitize(label), p.ids, p.dists,
                           p.latency_us, m, k);
}

}  // namespace

void execute_stream_run(const PlannedRun& r, const Config& c, const std::string& db_folder, const std::string& out_dir,
                        const std::string& prefix, bool quiet) {
  const auto t_run = Clock::now();
  const StreamsConfig& sc = c.streams.at(static_cast<std::size_t>(r.stream_section));
  const std::string result_path = (fs::path(out_dir) / "runs" / (r.stem + ".json")).string();
  json records = json::array();
  json dataset = {{"name", r.dataset}};
  Partial partial(result_path + ".partial", &dataset);
  const Say say = [&](const std::string& what) {
    if (!quiet) std::cerr << prefix << " stream " << r.dataset << " " << r.method.canonical_build_spec() << ": " << what << "\n";
  };
  const auto finish = [&](const json& recs) {
    write_json_atomic(result_path, run_file(r, c, dataset, recs, seconds_since(t_run)));
    fs::remove(result_path + ".partial");
  };

  data::PoseDatabase db;
  std::map<std::string, std::unique_ptr<BuiltBase>> bases;  // "" = the database's base; "style=exhausted"
  try {
    partial.update("loading", records);
    db = data::load_database(db_folder, /*with_queries=*/false);
    dataset = {{"name", r.dataset}, {"path", db_folder}, {"n", db.size()}, {"dim", db.dim()},
               {"rate_hz", db.manifest.value("rate_hz", 0.0)},
               {"features_sha256", db.manifest.value("features_sha256", "")}};
    if (const std::string kind = db.manifest.value("feature_kind", "pose"); kind != "pose") dataset["feature_kind"] = kind;
  } catch (const std::exception& e) {
    say(std::string("FAILED during setup: ") + e.what());
    finish(failed_records(r, c, std::string("setup failed: ") + e.what(), records));
    return;
  }
  const search::ParsedSpec baseline_spec = search::parse_spec(sc.baseline);

  for (const std::string& source : r.query_sets)
    for (const auto& qp_map : r.method.query_sweep) {
      json rec = base_record(r, c, source, qp_map);
      rec["kind"] = "stream";
      const std::string label = source + " " + query_label(qp_map);
      partial.update("stream " + label, records);
      try {
        const SourceName sn = parse_source(source);
        const std::string key = sn.kind == "cross" ? sn.by + "=" + sn.value : "";
        StreamShape shape;
        shape.interval = sn.interval;
        if (sn.kind != "folder") shape.trajectory_noise = sc.trajectory_noise;
        StreamQueries sq;
        if (!bases.count(key)) {
          auto b = std::make_unique<BuiltBase>();
          if (key.empty()) {
            b->base = db.view();
          } else {
            StreamCrossSplit split = cross_split(db, db_folder, sn.by, sn.value, sn.rate, sc.max_clips, source, true, shape);
            b->owned = std::move(split.base);
            b->meta = split.meta;
            b->base = {b->owned.data.data(), b->owned.rows, b->owned.cols};
            sq = std::move(split.streams);
          }
          partial.update("building " + (key.empty() ? std::string("base") : key), records);
          say("building over " + std::to_string(b->base.rows) + " x " + std::to_string(b->base.cols) +
              (key.empty() ? std::string() : " (cross split " + key + ")"));
          build_base(r, sc, *b);
          bases[key] = std::move(b);
        }
        BuiltBase& bb = *bases.at(key);
        const search::MatrixView base = bb.base;
        if (sq.queries.rows == 0) {
          if (sn.kind == "folder")
            sq = read_stream_folder(sc.folders.at(sn.folder), base.cols, source);
          else if (sn.kind == "heldout")
            sq = heldout_clip_streams(db_folder, sn.rate, sc.max_clips, source, shape);
          else
            sq = cross_split(db, db_folder, sn.by, sn.value, sn.rate, sc.max_clips, source, false, shape).streams;
        }
        if (sq.queries.cols != base.cols)
          throw std::runtime_error(source + ": stream rows have " + std::to_string(sq.queries.cols) +
                                   " columns, the base " + std::to_string(base.cols));
        const BuildMeasurement& built = bb.built;
        const search::Index* baseline = bb.baseline;
        const auto baseline_qp = baseline->make_query_params(baseline_spec.query);
        if (!bb.meta.empty()) rec["cross_split"] = bb.meta;
        const search::MatrixView qv{sq.queries.data.data(), sq.queries.rows, sq.queries.cols};
        const auto qp = built.index->make_query_params(qp_map);
        search::StreamOptions so;
        so.kinetic = sc.kinetic;
        say("source " + label + ": " + std::to_string(qv.rows) + " queries in " + std::to_string(sq.starts.size()) +
            " streams");
        StreamPass best_cold, best_warm;
        std::int64_t mismatches = 0;
        for (int rep = 0; rep < sc.repeats; ++rep) {
          StreamPass cold = time_cold(*baseline, qv, c.k, baseline_qp.get());
          StreamPass warm = time_stream(*built.index, qv, sq.starts, c.k, qp.get(), so);
          mismatches = std::max(mismatches, count_mismatches(warm, cold));
          if (rep == 0 || cold.mean_us() < best_cold.mean_us()) best_cold = std::move(cold);
          if (rep == 0 || warm.mean_us() < best_warm.mean_us()) best_warm = std::move(warm);
        }
        const std::int64_t m = qv.rows;
        const fs::path raw = write_stream_raw(r, source, query_label(qp_map), c.k, best_warm, m, out_dir);
        rec["raw"] = fs::relative(raw, out_dir).string();
        json sums = json::object();
        for (const char* f : kRawFiles) sums[f] = data::sha256_file((raw / f).string());
        rec["raw_sha256"] = sums;
        rec["n_base"] = base.rows;
        rec["dim"] = base.cols;
        rec["n_query"] = m;
        rec["stream_source"] = sq.meta;
        rec["rate_hz"] = sq.meta.contains("rate_hz") ? sq.meta["rate_hz"] : json(nullptr);
        rec["interval"] = sn.interval;
        rec["build_s"] = built.build_s;
        rec["index_bytes"] = built.index->memory_bytes();
        rec["cold_spec"] = sc.baseline;
        rec.update(stream_fields(best_warm, best_cold, mismatches, qv, sq.starts, c.k));
        rec.update(stream_cost_json(*built.index, qv, sq.starts, c.k, qp.get(), so, base));  // after the timing
        rec["kinetic"] = sc.kinetic;
        rec["repeats"] = sc.repeats;
        rec["status"] = "ok";
        char line[256];
        std::snprintf(line, sizeof line, "  %.1f us/query (cold %s %.1f: %.2fx), %.0f%% warm, %s", best_warm.mean_us(),
                      sc.baseline.c_str(), best_cold.mean_us(), rec["speedup_vs_cold"].get<double>(),
                      100 * rec["warm_fraction"].get<double>(), mismatches == 0 ? "identical" : "MISMATCH");
        say(line);
      } catch (const std::exception& e) {
        rec["error"] = std::string("stream ") + label + " failed: " + e.what();
        say(std::string("  FAILED: ") + e.what());
      }
      records.push_back(rec);
    }
  finish(records);
}

}  // namespace posebench::bench::detail
