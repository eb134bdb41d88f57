// Query streams: starts, sources and timed passes (streams.h).
#include "bench/harness/streams.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include "bench/harness/data_access.h"
#include "bench/harness/metrics.h"
#include "datasets_tools/bvh.h"
#include "datasets_tools/data_dir.h"
#include "datasets_tools/joint_map.h"
#include "datasets_tools/pose_track.h"
#include "search/simd.h"

namespace fs = std::filesystem;
using nlohmann::json;

namespace posebench::bench {

void check_stream_starts(const std::vector<std::int64_t>& starts, std::int64_t rows, const std::string& what) {
  if (rows <= 0) throw std::runtime_error(what + ": no query rows to stream");
  if (starts.empty()) throw std::runtime_error(what + ": no stream starts (expected at least [0])");
  if (starts[0] != 0)
    throw std::runtime_error(what + ": the first stream must start at row 0, got " + std::to_string(starts[0]));
  for (std::size_t i = 1; i < starts.size(); ++i) {
    if (starts[i] <= starts[i - 1])
      throw std::runtime_error(what + ": stream starts must increase strictly; entry " + std::to_string(i) + " is " +
                               std::to_string(starts[i]) + " after " + std::to_string(starts[i - 1]));
    if (starts[i] >= rows)
      throw std::runtime_error(what + ": entry " + std::to_string(i) + " starts a stream at row " +
                               std::to_string(starts[i]) + ", but there are only " + std::to_string(rows) + " rows");
  }
}

std::vector<std::int64_t> read_stream_starts(const std::string& path, std::int64_t rows) {
  const auto a = data::read_npy<std::int64_t>(path);  // dtype other than <i8 is an error naming the file
  if (a.cols != 1) throw std::runtime_error(path + ": stream starts must be a 1-D int64 array, got " +
                                            std::to_string(a.rows) + " x " + std::to_string(a.cols));
  check_stream_starts(a.data, rows, path);
  return a.data;
}

StreamQueries read_stream_folder(const std::string& dir, std::int64_t dim, const std::string& name) {
  fs::path folder = fs::path(dir) / "streams";
  if (!fs::exists(folder / "queries.npy") && fs::exists(fs::path(dir) / "queries.npy")) folder = dir;
  const fs::path q = folder / "queries.npy", s = folder / "starts.npy";
  for (const auto& f : {q, s})
    if (!fs::exists(f)) throw std::runtime_error("stream source '" + name + "': " + f.string() + " does not exist");
  StreamQueries out;
  out.name = name;
  out.queries = data::read_npy<float>(q.string());
  if (out.queries.cols != dim)
    throw std::runtime_error(q.string() + ": stream queries have " + std::to_string(out.queries.cols) +
                             " columns, the base has " + std::to_string(dim));
  out.starts = read_stream_starts(s.string(), out.queries.rows);
  out.meta = {{"source", "folder"}, {"path", folder.string()}};
  return out;
}

namespace {

json read_manifest(const std::string& db_folder) {
  std::ifstream in(fs::path(db_folder) / "manifest.json");
  if (!in) throw std::runtime_error(db_folder + ": no manifest.json");
  return json::parse(in);
}

// One clip of the manifest re-read from the source mocap at rate_hz, with the builder's resampling
// and features (datasets_tools): the rows a database built at that rate would hold for it.
data::Array2D<float> clip_features(const std::string& rel, const json& manifest, double rate_hz) {
  return data::source_clip_features(manifest, rel, rate_hz);  // also your own mocap's joint map
}

// FNV-1a of a clip path: its noise seed, whichever other clips are streamed beside it.
std::uint64_t path_seed(const std::string& rel) {
  std::uint64_t h = 0xcbf29ce484222325ULL;
  for (unsigned char ch : rel) h = (h ^ ch) * 0x100000001b3ULL;
  return h;
}

// Every `interval`-th row of a clip's stream, from its first.
data::Array2D<float> every_nth(data::Array2D<float> f, int interval) {
  if (interval <= 1) return f;
  const std::int64_t kept = (f.rows + interval - 1) / interval;
  for (std::int64_t i = 0; i < kept; ++i)
    std::copy(f.row(i * interval), f.row(i * interval) + f.cols, f.row(i));
  f.data.resize(static_cast<std::size_t>(kept * f.cols));
  f.rows = kept;
  return f;
}

// Streams of the clips `paths` (spread: at most max_clips, chosen independently of the rate).
StreamQueries clip_streams(const std::vector<std::string>& paths, const json& manifest, double rate_hz, int max_clips,
                           const std::string& name, json meta, const StreamShape& shape) {
  if (shape.interval < 1) throw std::runtime_error("stream source '" + name + "': the search interval must be >= 1 frame");
  std::optional<data::Normalisation> z;
  if (shape.trajectory_noise) {
    if (manifest.value("feature_kind", std::string("pose")) != "motion-matching" || !manifest.contains("normalisation"))
      throw std::runtime_error("stream source '" + name + "': trajectory noise applies to motion-matching databases, "
                               "and this one holds " + manifest.value("feature_kind", std::string("pose")) + " features");
    z = data::Normalisation::from_json(manifest["normalisation"], "stream source '" + name + "'");
  }
  std::vector<std::string> picked;
  const std::size_t take = max_clips > 0 ? std::min<std::size_t>(paths.size(), static_cast<std::size_t>(max_clips)) : paths.size();
  for (std::size_t i = 0; i < take; ++i) picked.push_back(paths[i * paths.size() / take]);
  StreamQueries out;
  out.name = name;
  std::vector<float> rows;
  std::int64_t d = 0, n = 0;
  std::vector<std::string> skipped;
  for (const std::string& rel : picked) {
    try {
      data::Array2D<float> f = clip_features(rel, manifest, rate_hz);
      if (f.rows == 0) continue;
      if (z) data::add_trajectory_noise(f, *z, rate_hz, *shape.trajectory_noise, path_seed(rel));
      f = every_nth(std::move(f), shape.interval);
      d = f.cols;
      out.starts.push_back(n);
      rows.insert(rows.end(), f.data.begin(), f.data.end());
      n += f.rows;
    } catch (const std::exception& e) {
      skipped.push_back(rel + ": " + e.what());  // a bad clip is reported and skipped
    }
  }
  if (n == 0)
    throw std::runtime_error("stream source '" + name + "': no clip could be read" +
                             (skipped.empty() ? std::string() : "; first: " + skipped.front()));
  out.queries.rows = n;
  out.queries.cols = d;
  out.queries.data = std::move(rows);
  check_stream_starts(out.starts, n, name);
  meta["rate_hz"] = rate_hz;
  meta["interval"] = shape.interval;
  meta["search_hz"] = rate_hz / shape.interval;
  if (shape.trajectory_noise) meta["trajectory_noise"] = shape.trajectory_noise->to_json();
  meta["clips"] = out.starts.size();
  meta["clips_skipped"] = skipped;
  meta["database_rate_hz"] = manifest.value("rate_hz", 0.0);
  out.meta = std::move(meta);
  return out;
}

}  // namespace

std::string bandai_label(const std::string& path, const std::string& by) {
  std::string content, style;
  if (!bandai_clip_labels(path, &content, &style)) return "";
  return by == "content" ? content : by == "style" ? style : "";
}

StreamCrossSplit cross_split(const data::PoseDatabase& db, const std::string& db_folder, const std::string& by,
                       const std::string& value, double rate_hz, int max_clips, const std::string& name,
                       bool with_base, const StreamShape& shape) {
  if (by != "style" && by != "content")
    throw std::runtime_error("stream source '" + name + "': cross sets are by 'style' or 'content', got '" + by + "'");
  const json manifest = read_manifest(db_folder);
  const json& sources = manifest.at("sources");
  std::vector<std::string> labels;
  std::vector<std::string> stream_paths;
  for (const auto& src : sources) {
    const std::string path = src.at("path").get<std::string>();
    labels.push_back(src.value("family", "") == "bandai" ? bandai_label(path, by) : "");
    if (labels.back() == value) stream_paths.push_back(path);
  }
  if (stream_paths.empty())
    throw std::runtime_error("stream source '" + name + "': no Bandai clip has " + by + " '" + value + "'");
  StreamCrossSplit out;
  out.streams = clip_streams(stream_paths, manifest, rate_hz, max_clips, name,
                             {{"source", "cross-" + by}, {"held_out", value}, {"clips_with_it", stream_paths.size()}}, shape);
  if (!with_base) return out;
  // Base: every base row whose clip lacks the value, plus the held-out clips that lack it too (re-read
  // at the database rate), so the base keeps (nearly) the database's size.
  std::vector<float> rows;
  std::int64_t n = 0, from_heldout = 0;
  for (std::int64_t i = 0; i < db.features.rows; ++i) {
    const int clip = db.frames(i, 0);
    if (clip >= 0 && clip < static_cast<int>(labels.size()) && labels[static_cast<std::size_t>(clip)] == value) continue;
    rows.insert(rows.end(), db.features.row(i), db.features.row(i) + db.features.cols);
    ++n;
  }
  for (std::size_t c = 0; c < labels.size(); ++c) {
    if (sources[c].value("role", "") != "heldout" || labels[c] == value || sources[c].value("family", "") == "deepmimic")
      continue;
    try {
      const data::Array2D<float> f = clip_features(sources[c].at("path").get<std::string>(), manifest,
                                                   manifest.value("rate_hz", 30.0));
      rows.insert(rows.end(), f.data.begin(), f.data.end());
      n += f.rows;
      from_heldout += f.rows;
    } catch (const std::exception&) {
      // a held-out clip that cannot be re-read stays out of the base
    }
  }
  out.base.rows = n;
  out.base.cols = db.features.cols;
  out.base.data = std::move(rows);
  out.meta = {{"by", by}, {"held_out", value}, {"base_rows", n}, {"base_rows_from_heldout_clips", from_heldout}};
  return out;
}

StreamQueries heldout_clip_streams(const std::string& db_folder, double rate_hz, int max_clips, const std::string& name,
                                   const StreamShape& shape) {
  if (!(rate_hz > 0)) throw std::runtime_error("stream source '" + name + "': rate must be > 0 Hz");
  const json manifest = read_manifest(db_folder);
  std::vector<std::string> held;
  int unsupported = 0;
  for (const auto& src : manifest.at("sources")) {
    if (src.value("role", "") != "heldout") continue;
    if (src.value("family", "") == "deepmimic") {
      ++unsupported;  // DeepMimic motions need their character file; not re-read here
      continue;
    }
    held.push_back(src.at("path").get<std::string>());
  }
  if (held.empty())
    throw std::runtime_error("stream source '" + name + "': database " + db_folder +
                             " has no held-out BVH clip to stream (" + std::to_string(unsupported) + " DeepMimic)");
  return clip_streams(held, manifest, rate_hz, max_clips, name,
                      {{"source", "heldout-clips"}, {"clips_heldout", held.size()},
                       {"clips_deepmimic_not_streamed", unsupported}}, shape);
}

double StreamPass::mean_us() const {
  double s = 0;
  for (double v : latency_us) s += v;
  return latency_us.empty() ? 0.0 : s / static_cast<double>(latency_us.size());
}

namespace {
using Clock = std::chrono::steady_clock;
std::size_t cells(search::MatrixView q, int k) { return static_cast<std::size_t>(q.rows) * static_cast<std::size_t>(k); }
}  // namespace

StreamPass time_stream(const search::Index& index, search::MatrixView q, const std::vector<std::int64_t>& starts, int k,
                       const search::QueryParams* params, const search::StreamOptions& options) {
  check_stream_starts(starts, q.rows, "stream starts");
  StreamPass p;
  p.ids.resize(cells(q, k));
  p.dists.resize(cells(q, k));
  p.latency_us.resize(static_cast<std::size_t>(q.rows));
  auto s = index.open_stream(k, params, options);
  const std::int64_t first_end = std::min<std::int64_t>({q.rows, starts.size() > 1 ? starts[1] : q.rows, 100});
  for (std::int64_t i = 0; i < first_end; ++i) s->next(q.row(i), p.ids.data() + i * k, p.dists.data() + i * k);
  std::size_t next = 0;
  for (std::int64_t i = 0; i < q.rows; ++i) {
    if (next < starts.size() && starts[next] == i) {
      s->reset();
      ++next;
    }
    const auto t0 = Clock::now();
    s->next(q.row(i), p.ids.data() + i * k, p.dists.data() + i * k, &p.stats);
    p.latency_us[static_cast<std::size_t>(i)] = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
  }
  return p;
}

StreamPass time_cold(const search::Index& index, search::MatrixView q, int k, const search::QueryParams* params) {
  StreamPass p;
  p.ids.resize(cells(q, k));
  p.dists.resize(cells(q, k));
  p.latency_us.resize(static_cast<std::size_t>(q.rows));
  for (std::int64_t i = 0; i < std::min<std::int64_t>(q.rows, 100); ++i)
    index.search({q.row(i), 1, q.cols}, k, p.ids.data() + i * k, p.dists.data() + i * k, params, nullptr);
  for (std::int64_t i = 0; i < q.rows; ++i) {
    const auto t0 = Clock::now();
    index.search({q.row(i), 1, q.cols}, k, p.ids.data() + i * k, p.dists.data() + i * k, params, &p.stats);
    p.latency_us[static_cast<std::size_t>(i)] = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
  }
  return p;
}

std::int64_t count_mismatches(const StreamPass& a, const StreamPass& b) {
  if (a.ids.size() != b.ids.size()) return static_cast<std::int64_t>(std::max(a.ids.size(), b.ids.size()));
  std::int64_t bad = 0;
  for (std::size_t i = 0; i < a.ids.size(); ++i)
    bad += a.ids[i] != b.ids[i] || std::memcmp(&a.dists[i], &b.dists[i], sizeof(float)) != 0;
  return bad;
}

std::vector<double> stream_steps(search::MatrixView q, const std::vector<std::int64_t>& starts) {
  std::vector<double> out;
  std::size_t next = 0;
  for (std::int64_t i = 0; i < q.rows; ++i) {
    if (next < starts.size() && starts[next] == i) {
      ++next;
      continue;
    }
    out.push_back(std::sqrt(static_cast<double>(search::simd::kernels().l2sq(q.row(i), q.row(i - 1), q.cols))));
  }
  return out;
}

json stream_fields(const StreamPass& warm, const StreamPass& cold, std::int64_t mismatched_cells,
                   search::MatrixView queries, const std::vector<std::int64_t>& starts, int k) {
  check_stream_starts(starts, queries.rows, "stream starts");
  const std::int64_t m = queries.rows;
  const double md = static_cast<double>(m);
  std::vector<double> kth;
  for (std::int64_t i = 0; i < m; ++i) kth.push_back(cold.dists[static_cast<std::size_t>(i * k + k - 1)]);
  const std::vector<double> steps = stream_steps(queries, starts);
  return {{"n_streams", starts.size()},
          {"latency_us_mean", warm.mean_us()},
          {"latency_us_p50", percentile(warm.latency_us, 50)},
          {"latency_us_p99", percentile(warm.latency_us, 99)},
          {"cold_latency_us_mean", cold.mean_us()},
          {"cold_latency_us_p50", percentile(cold.latency_us, 50)},
          {"speedup_vs_cold", warm.mean_us() > 0 ? cold.mean_us() / warm.mean_us() : 0.0},
          {"warm_fraction", static_cast<double>(warm.stats.warm_queries) / md},
          {"identical_to_cold", mismatched_cells == 0},
          {"mismatched_cells", mismatched_cells},
          {"dist_evals_mean", static_cast<double>(warm.stats.dist_evals) / md},
          {"cold_dist_evals_mean", static_cast<double>(cold.stats.dist_evals) / md},
          {"candidates_mean", static_cast<double>(warm.stats.candidates) / md},
          {"nodes_visited_mean", static_cast<double>(warm.stats.nodes_visited) / md},
          {"step_m_median", steps.empty() ? 0.0 : percentile(steps, 50)},
          {"step_m_p90", steps.empty() ? 0.0 : percentile(steps, 90)},
          {"kth_dist_m_median", percentile(kth, 50)}};
}

}  // namespace posebench::bench
