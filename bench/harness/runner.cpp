// The two drivers of `posebench run` (runner.h): execute_run, what one child does, and run_benchmarks,
// the parent's loop. Each is a short sequence of named steps from bench/harness/run_steps.h:
// plan.cpp (configs to runs), measure.cpp (timings), record.cpp (JSON), supervisor.cpp (forks).
#include "bench/harness/runner.h"

#include <cctype>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <regex>

#include "bench/harness/cost.h"
#include "bench/harness/environment.h"
#include "bench/harness/results.h"
#include "bench/harness/run_steps.h"
#include "datasets_tools/database.h"
#include "datasets_tools/durable.h"
#include "search/registry.h"

namespace fs = std::filesystem;
using nlohmann::json;

namespace posebench::bench {

namespace detail {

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

}  // namespace detail

using detail::Clock;
using detail::hms;
using detail::seconds_since;

void execute_run(const PlannedRun& r, const Config& c, const std::string& db_folder, const std::string& out_dir,
                 const std::string& prefix, bool quiet) {
  if (r.stream) {
    detail::execute_stream_run(r, c, db_folder, out_dir, prefix, quiet);
    return;
  }
  const auto t_run = Clock::now();
  const std::string result_path = (fs::path(out_dir) / "runs" / (r.stem + ".json")).string();
  json records = json::array();
  json dataset = {{"name", r.dataset}};
  detail::Partial partial(result_path + ".partial", &dataset);
  const detail::Say say = [&](const std::string& what) {
    if (!quiet) std::cerr << prefix << " " << r.dataset << " " << r.method.canonical_build_spec() << ": " << what << "\n";
  };
  const auto finish = [&](const json& recs) {
    write_json_atomic(result_path, detail::run_file(r, c, dataset, recs, seconds_since(t_run)));
    fs::remove(result_path + ".partial");
  };

  detail::RunInputs in;
  detail::BuildMeasurement built;
  std::unique_ptr<search::Index> brute;  // c.interleave_brute: the reference every point is timed beside
  std::unique_ptr<search::CostOracle> oracle;  // the cost pass's minimum (bench/harness/cost.h)
  try {
    detail::load_inputs(r, c, db_folder, out_dir, in, dataset,
                        [&](const std::string& phase) { partial.update(phase, records); }, say);
    partial.update("building", records);
    say("building over " + std::to_string(in.base.rows) + " x " + std::to_string(in.base.cols));
    detail::obtain_index(r, c, in.base, built, say);
    if (c.interleave_brute) {
      brute = search::make_index("brute");
      brute->build(in.base);
    }
    partial.update("building the cost oracle", records);
    try {  // the minimum is a figure beside the results, never a reason to lose them
      oracle = std::make_unique<search::CostOracle>(in.base);
    } catch (const std::exception& e) {
      say(std::string("no cost oracle (oracle_* fields null): ") + e.what());
    }
  } catch (const std::exception& e) {
    const std::string phase = built.index ? "build" : "setup";
    say(std::string("FAILED during ") + phase + ": " + e.what());
    finish(detail::failed_records(r, c, phase + " failed: " + e.what(), records));
    return;
  }

  const int total_points = static_cast<int>(in.sets.size() * r.method.query_sweep.size());
  int point = 0;
  for (const auto& q : in.sets)
    for (const auto& qp_map : r.method.query_sweep) {
      json rec = detail::base_record(r, c, q.name, qp_map);
      if (dataset.contains("rows_made")) rec["rows_made"] = dataset["rows_made"];  // scaling: subset/resampled/mirrored
      const std::string label = q.name + " " + query_label(qp_map);
      say("query " + std::to_string(++point) + "/" + std::to_string(total_points) + " (" + label +
          "), run elapsed " + hms(seconds_since(t_run)));
      partial.update("query " + label, records);
      try {
        detail::record_build(rec, in, q, built);
        const auto qp = built.index->make_query_params(qp_map);
        const PointMeasurement pm = measure_point(*built.index, q.view(), c.k, qp.get(), c.threads, brute.get());
        detail::record_point(rec, r, in, q, qp_map, c.k, pm, out_dir);
        // The cost pass, after every timed pass of the point: counters, lines read, cycles, the minimum.
        std::vector<float> kth(static_cast<std::size_t>(q.queries.rows));
        for (std::int64_t i = 0; i < q.queries.rows; ++i) kth[i] = q.gt_dists.data[i * q.gt_dists.cols + (c.k - 1)];
        rec.update(cost_json(measure_cost(*built.index, q.view(), c.k, qp.get(), in.base, kth.data(), oracle.get())));
        say("  recall@" + std::to_string(c.k) + " " + std::to_string(rec["recall_at_k"].get<double>()).substr(0, 6) +
            ", " + std::to_string(static_cast<long>(std::lround(rec["latency_us_mean"].get<double>()))) +
            " us/query, " + std::to_string(static_cast<long>(std::lround(pm.qps1))) + " qps");
      } catch (const std::exception& e) {
        rec["error"] = std::string("query ") + label + " failed: " + e.what();
        say(std::string("  FAILED: ") + e.what());
      }
      records.push_back(rec);
    }
  finish(records);
}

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
  std::vector<PlannedRun> all = plan_runs(c);
  // A query file may start with "{out}/", the results folder, where an earlier step of the same job
  // wrote it (the transitions' simulated poses), so one config serves any --out. Signatures keep the
  // placeholder, so moving a results folder does not invalidate it.
  for (auto& r : all)
    for (auto& [name, file] : r.query_files)
      if (file.rfind("{out}/", 0) == 0) file = (fs::path(o.out_dir) / file.substr(6)).string();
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
  if (o.shard_count > 1) {
    // Which shard of which config this folder holds, so that `results merge` can tell a missing shard
    // (run files alone cannot: a shard may hold no run at all). Not copied into a merged folder.
    std::string name;
    for (char ch : c.name.empty() ? std::string("config") : c.name)
      name += std::isalnum(static_cast<unsigned char>(ch)) || ch == '-' || ch == '_' ? ch : '_';
    fs::create_directories(fs::path(o.out_dir) / "shards");
    write_json_atomic((fs::path(o.out_dir) / "shards" / (name + ".json")).string(),
                      {{"kind", "run-shard"}, {"config", c.name}, {"index", o.shard_index}, {"count", o.shard_count},
                       {"planned", sum.planned}});
  }

  std::vector<PlannedRun> todo;
  for (const auto& r : runs) {
    const std::string file = (fs::path(o.out_dir) / "runs" / (r.stem + ".json")).string();
    if (o.resume) {
      const std::string why = run_file_incomplete(file, r.signature, !o.retry_failed);
      if (why.empty()) {
        // A kill between committing the run file and removing its progress file leaves a stale .partial
        // beside a complete run; the run is done, so the progress file goes.
        std::error_code ignored;
        fs::remove(file + ".partial", ignored);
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
  for (auto& r : todo) {
    if (r.cross.enabled && !r.cross.from.empty()) {  // the database the cross queries come from
      PlannedRun from;
      from.source_dataset = r.cross.from;
      from.build = r.cross.from_build;
      const std::string fkey = key_of(from);
      if (!folders.count(fkey)) {
        if (!o.quiet) std::cerr << "preparing dataset '" << from.source_dataset << "' (queries of " << r.dataset << ")\n";
        folders[fkey] = detail::locate_in_child(from, o);
        data::verify_database_features(folders[fkey]);
      }
      r.cross_from_folder = folders[fkey];
    }
    const std::string key = key_of(r);
    if (folders.count(key)) continue;
    if (!o.quiet) std::cerr << "preparing dataset '" << r.source_dataset << "'\n";
    const std::string folder = detail::locate_in_child(r, o);
    for (const auto& [name, file] : r.query_files)
      if (!fs::exists(file))
        throw std::runtime_error("dataset '" + r.source_dataset + "': query file '" + file + "' of set '" + name +
                                 "' does not exist");
    if (r.stream)
      for (const auto& [name, dir] : c.streams.at(static_cast<std::size_t>(r.stream_section)).folders)
        for (const char* f : {"queries.npy", "starts.npy"})
          if (!fs::exists(fs::path(dir) / "streams" / f) && !fs::exists(fs::path(dir) / f))
            throw std::runtime_error("stream folder '" + name + "': " + (fs::path(dir) / "streams" / f).string() +
                                     " does not exist (written by `posebench transitions --out " + dir + "`)");
    for (const auto& qs : r.query_sets)
      if (!r.stream && !r.query_files.count(qs) && !(r.cross.enabled && qs == r.cross.set) &&
          !fs::exists(fs::path(folder) / "queries" / qs / "queries.npy"))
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
    double run_s = 0;
    const bool ok = detail::supervise_run(r, c, folder, o, prefix, &run_s);
    done_s += run_s;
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
