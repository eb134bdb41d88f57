#include "bench/harness/data_access.h"

#include <algorithm>
#include <cmath>
#include <set>
#include <filesystem>
#include <iostream>
#include <numeric>
#include <stdexcept>

#include "bench/harness/config_error.h"
#include "datasets_tools/sha256.h"
#include "datasets_tools/data_dir.h"
#include "search/brute.h"
#include "search/random.h"

namespace posebench::bench {

std::vector<std::string> known_datasets() { return data::database_names(); }

data::DatabaseSpec database_spec(const std::string& name, const nlohmann::json& build, const std::string& where) {
  data::DatabaseSpec s;
  s.name = name;
  const std::vector<std::string> keys = {"rate_hz",      "position_weight", "velocity_weight",   "keyframe_tau",
                                         "holdout_every", "perturb_sigma",  "heldout_queries", "perturbed_queries",
                                         "seed"};
  for (const auto& [key, v] : build.items()) {
    if (key == "features") {  // "pose" or "motion-matching" (datasets_tools/motion_matching.h)
      if (!v.is_string()) throw ConfigError(where + ".features: expected \"pose\" or \"motion-matching\", got " + v.dump());
      s.feature_kind = v.get<std::string>();
      continue;
    }
    if (key == "with_misc") {  // ragdoll databases: also misc/Boxing_Toes.bvh
      if (!v.is_boolean()) throw ConfigError(where + ".with_misc: expected true or false, got " + v.dump());
      s.with_misc = v.get<bool>();
      continue;
    }
    if (key == "mm_weights") {  // {"block": weight}, over Holden's defaults
      if (!v.is_object()) throw ConfigError(where + ".mm_weights: expected an object of block weights, got " + v.dump());
      for (const auto& [block, w] : v.items()) {
        if (!w.is_number()) throw ConfigError(where + ".mm_weights." + block + ": expected a number, got " + w.dump());
        s.mm_weights[block] = w.get<double>();
      }
      continue;
    }
    if (std::find(keys.begin(), keys.end(), key) == keys.end()) {
      std::string list;
      for (const auto& k : keys) list += (list.empty() ? "" : ", ") + k;
      list += ", features, mm_weights, with_misc";
      throw ConfigError(where + ": unknown database build option '" + key + "'; valid options: " + list);
    }
    const bool integer_key = key == "holdout_every" || key == "heldout_queries" || key == "perturbed_queries" ||
                             key == "seed";
    if (integer_key ? !v.is_number_integer() : !v.is_number())
      throw ConfigError(where + "." + key + ": expected " + (integer_key ? "an integer" : "a number") + ", got " +
                        v.dump());
  }
  auto num = [&](const char* k, double fallback) { return build.contains(k) ? build[k].get<double>() : fallback; };
  auto integer = [&](const char* k, std::int64_t fallback) {
    return build.contains(k) ? build[k].get<std::int64_t>() : fallback;
  };
  s.rate_hz = num("rate_hz", s.rate_hz);
  s.position_weight = num("position_weight", s.position_weight);
  s.velocity_weight = num("velocity_weight", s.velocity_weight);
  s.keyframe_tau = num("keyframe_tau", s.keyframe_tau);
  s.holdout_every = static_cast<int>(integer("holdout_every", s.holdout_every));
  s.perturb_sigma = num("perturb_sigma", s.perturb_sigma);
  s.heldout_queries = static_cast<int>(integer("heldout_queries", s.heldout_queries));
  s.perturbed_queries = static_cast<int>(integer("perturbed_queries", s.perturbed_queries));
  s.seed = static_cast<std::uint64_t>(integer("seed", static_cast<std::int64_t>(s.seed)));
  if (!(s.rate_hz > 0)) throw ConfigError(where + ".rate_hz: must be positive");
  if (s.velocity_weight < 0 || s.position_weight <= 0 || s.keyframe_tau < 0 || s.perturb_sigma < 0)
    throw ConfigError(where + ": weights, keyframe_tau and perturb_sigma must be non-negative (position_weight > 0)");
  return s;
}

std::string locate_database(const std::string& name, const nlohmann::json& build, const std::string& path,
                            const std::string& data_dir, bool quiet) {
  if (!path.empty()) {
    if (!std::filesystem::exists(std::filesystem::path(path) / "manifest.json"))
      throw data::MissingDataError("dataset '" + name + "': no manifest.json in the database folder '" + path + "'");
    return path;
  }
  const data::DatabaseSpec spec = database_spec(name, build, "dataset '" + name + "' build");
  data::Progress progress;
  if (!quiet) progress = [name](const std::string& line) { std::cerr << "  [" << name << "] " << line << "\n"; };
  return data::ensure_database(spec, data::resolve_data_dir(data_dir), search::exact_knn, progress);
}

nlohmann::json dataset_fingerprint(const data::PoseDatabase& db, const std::string& name) {
  nlohmann::json f;
  f["name"] = name;
  f["path"] = db.path;
  f["n_base"] = db.size();
  f["dim"] = db.dim();
  f["rate_hz"] = db.manifest.value("rate_hz", 0.0);
  f["features_sha256"] = db.manifest.value("features_sha256", "");
  // Only when not the seed's pose features, so the fingerprints of pose results stay as they were.
  if (const std::string kind = db.manifest.value("feature_kind", "pose"); kind != "pose") f["feature_kind"] = kind;
  std::string lines;
  std::int64_t n_sources = 0;
  if (db.manifest.contains("sources") && db.manifest["sources"].is_array()) {
    for (const auto& s : db.manifest["sources"]) {
      lines += s.value("sha256", "") + "  " + s.value("path", "") + "\n";
      ++n_sources;
    }
  }
  f["sources_sha256"] = data::sha256_hex(lines);
  f["n_sources"] = n_sources;
  return f;
}

data::Array2D<float> mirror_features(const data::Array2D<float>& features) {
  constexpr int kBlock = 48;
  if (features.cols % kBlock != 0)
    throw std::invalid_argument("mirroring needs 16-joint xyz blocks (d % 48 == 0), got d = " +
                                std::to_string(features.cols));
  // Canonical order: root chest neck head | l_shoulder l_elbow l_wrist | r_shoulder r_elbow r_wrist |
  // l_hip l_knee l_ankle | r_hip r_knee r_ankle.
  constexpr std::array<int, 16> partner = {0, 1, 2, 3, 7, 8, 9, 4, 5, 6, 13, 14, 15, 10, 11, 12};
  data::Array2D<float> out(features.rows, features.cols);
  for (std::int64_t i = 0; i < features.rows; ++i) {
    const float* src = features.row(i);
    float* dst = out.row(i);
    for (std::int64_t b = 0; b < features.cols; b += kBlock)
      for (int j = 0; j < 16; ++j) {
        const float* p = src + b + 3 * partner[j];
        dst[b + 3 * j + 0] = -p[0];
        dst[b + 3 * j + 1] = p[1];
        dst[b + 3 * j + 2] = p[2];
      }
  }
  return out;
}

data::Array2D<float> scaling_base(const data::Array2D<float>& features, std::int64_t n, std::uint64_t seed) {
  const std::int64_t N = features.rows;
  if (n < 1) throw std::invalid_argument("scaling size must be positive");
  if (n > 2 * N)
    throw std::invalid_argument("scaling size " + std::to_string(n) + " exceeds twice the database (" +
                                std::to_string(N) + " rows + " + std::to_string(N) +
                                " mirrored): the largest size possible is " + std::to_string(2 * N));
  auto sample = [&](std::int64_t count) {  // `count` of N rows, seeded, in original order
    std::vector<std::int64_t> idx(static_cast<std::size_t>(N));
    std::iota(idx.begin(), idx.end(), 0);
    search::random::Engine rng(seed);  // portable draws: the same subset on every toolchain
    for (std::int64_t i = 0; i < count; ++i)  // partial Fisher-Yates
      std::swap(idx[i], idx[search::random::uniform_int(rng, i, N - 1)]);
    idx.resize(static_cast<std::size_t>(count));
    std::sort(idx.begin(), idx.end());
    return idx;
  };
  data::Array2D<float> out(n, features.cols);
  if (n <= N) {
    const auto idx = sample(n);
    for (std::int64_t i = 0; i < n; ++i) std::copy_n(features.row(idx[i]), features.cols, out.row(i));
    return out;
  }
  std::copy(features.data.begin(), features.data.end(), out.data.begin());
  const data::Array2D<float> mirrored = mirror_features(features);
  const auto idx = sample(n - N);
  for (std::int64_t i = 0; i < n - N; ++i) std::copy_n(mirrored.row(idx[i]), features.cols, out.row(N + i));
  return out;
}

bool bandai_clip_labels(const std::string& path, std::string* content, std::string* style) {
  std::string name = std::filesystem::path(path).stem().string();
  std::vector<std::string> parts;
  for (std::size_t b = 0;;) {
    const std::size_t e = name.find('_', b);
    parts.push_back(name.substr(b, e == std::string::npos ? std::string::npos : e - b));
    if (e == std::string::npos) break;
    b = e + 1;
  }
  if (parts.size() != 4 || parts[0].rfind("dataset-", 0) != 0 || parts[1].empty() || parts[2].empty()) return false;
  if (content) *content = parts[1];
  if (style) *style = parts[2];
  return true;
}

CrossSplit hold_out_clips(const data::PoseDatabase& db, const std::string& field, const std::string& value,
                          std::int64_t max_queries) {
  if (field != "style" && field != "content")
    throw std::invalid_argument("hold out: field must be 'style' or 'content', got '" + field + "'");
  const auto& sources = db.manifest.at("sources");
  std::vector<char> held(sources.size(), 0);
  std::set<std::string> present;
  std::string unlabelled;  // first clip without Bandai labels: such clips stay in the base (e.g. `all`'s CMU clips)
  for (std::size_t c = 0; c < sources.size(); ++c) {
    std::string content, style;
    const std::string path = sources[c].value("path", "");
    if (!bandai_clip_labels(path, &content, &style)) {
      if (unlabelled.empty()) unlabelled = path;
      continue;
    }
    const std::string& v = field == "style" ? style : content;
    present.insert(v);
    held[c] = v == value;
  }
  if (present.empty())
    throw std::invalid_argument("hold out " + field + ": no clip carries Bandai labels (dataset-2_<content>_<style>_<NNN>), "
                                "e.g. '" + unlabelled + "'");
  std::string values;
  for (const auto& v : present) values += (values.empty() ? "" : ", ") + v;
  CrossSplit out;
  std::vector<std::int64_t> base_rows, held_rows;
  std::set<std::int32_t> held_clips;
  for (std::int64_t i = 0; i < db.size(); ++i) {
    const std::int32_t clip = db.frames(i, 0);
    if (clip < 0 || static_cast<std::size_t>(clip) >= held.size())
      throw std::invalid_argument("hold out: frames.npy row " + std::to_string(i) + " names clip " +
                                  std::to_string(clip) + ", the manifest has " + std::to_string(held.size()));
    if (held[static_cast<std::size_t>(clip)]) {
      held_rows.push_back(i);
      held_clips.insert(clip);
    } else {
      base_rows.push_back(i);
    }
  }
  if (held_rows.empty())
    throw std::invalid_argument("hold out " + field + " '" + value + "': no base clip has it; values present: " + values);
  if (base_rows.empty())
    throw std::invalid_argument("hold out " + field + " '" + value + "': every clip has it, nothing left for the base");
  const std::int64_t m = static_cast<std::int64_t>(held_rows.size());
  const std::int64_t take = max_queries > 0 ? std::min(m, max_queries) : m;
  out.base = data::Array2D<float>(static_cast<std::int64_t>(base_rows.size()), db.dim());
  for (std::size_t i = 0; i < base_rows.size(); ++i)
    std::copy_n(db.features.row(base_rows[i]), db.dim(), out.base.row(static_cast<std::int64_t>(i)));
  out.queries = data::Array2D<float>(take, db.dim());
  for (std::int64_t i = 0; i < take; ++i)  // evenly spaced: the rows are in clip order
    std::copy_n(db.features.row(held_rows[static_cast<std::size_t>(i * m / take)]), db.dim(), out.queries.row(i));
  out.held_out_rows = m;
  out.held_out_clips = static_cast<std::int64_t>(held_clips.size());
  return out;
}

const std::array<std::pair<int, int>, 15>& canonical_bones() {
  using namespace data;
  // Parents come before children, so rebuilding the skeleton in this order sees each parent placed.
  static const std::array<std::pair<int, int>, 15> bones = {{{kRoot, kChest},
                                                             {kChest, kNeck},
                                                             {kNeck, kHead},
                                                             {kChest, kLShoulder},
                                                             {kLShoulder, kLElbow},
                                                             {kLElbow, kLWrist},
                                                             {kChest, kRShoulder},
                                                             {kRShoulder, kRElbow},
                                                             {kRElbow, kRWrist},
                                                             {kRoot, kLHip},
                                                             {kLHip, kLKnee},
                                                             {kLKnee, kLAnkle},
                                                             {kRoot, kRHip},
                                                             {kRHip, kRKnee},
                                                             {kRKnee, kRAnkle}}};
  return bones;
}

namespace {
double bone_length(const float* row, int a, int b) {
  const double dx = row[3 * b] - row[3 * a], dy = row[3 * b + 1] - row[3 * a + 1], dz = row[3 * b + 2] - row[3 * a + 2];
  return std::sqrt(dx * dx + dy * dy + dz * dz);
}
}  // namespace

std::array<double, 15> median_bone_lengths(const data::Array2D<float>& features) {
  if (features.cols < data::kPositionDims || features.rows < 1)
    throw std::invalid_argument("bone lengths need rows of 16 joint positions (d >= 48, n >= 1), got " +
                                std::to_string(features.rows) + " x " + std::to_string(features.cols));
  std::array<double, 15> out{};
  std::vector<double> len(static_cast<std::size_t>(features.rows));
  for (std::size_t b = 0; b < 15; ++b) {
    const auto [pa, ch] = canonical_bones()[b];
    for (std::int64_t i = 0; i < features.rows; ++i) len[static_cast<std::size_t>(i)] = bone_length(features.row(i), pa, ch);
    const auto mid = len.begin() + static_cast<std::ptrdiff_t>(len.size() / 2);
    std::nth_element(len.begin(), mid, len.end());
    out[b] = *mid;
  }
  return out;
}

data::Array2D<float> rescale_bones(const data::Array2D<float>& features, const std::array<double, 15>& lengths) {
  if (features.cols != data::kPositionDims)
    throw std::invalid_argument("rescaling bones needs position-only features (d = 48), got d = " +
                                std::to_string(features.cols));
  data::Array2D<float> out(features.rows, features.cols);
  for (std::int64_t i = 0; i < features.rows; ++i) {
    const float* src = features.row(i);
    std::array<double, 48> p{};
    for (int j = 0; j < 3; ++j) p[j] = src[j];  // the root stays where it is
    for (std::size_t b = 0; b < 15; ++b) {
      const auto [pa, ch] = canonical_bones()[b];
      const double len = bone_length(src, pa, ch);
      const double s = len > 0 ? lengths[b] / len : 0.0;
      for (int j = 0; j < 3; ++j) p[3 * ch + j] = p[3 * pa + j] + s * (src[3 * ch + j] - src[3 * pa + j]);
    }
    const double old_floor = std::min(src[3 * data::kLAnkle + 1], src[3 * data::kRAnkle + 1]);
    const double new_floor = std::min(p[3 * data::kLAnkle + 1], p[3 * data::kRAnkle + 1]);
    for (int j = 0; j < 16; ++j) p[3 * j + 1] += old_floor - new_floor;
    float* dst = out.row(i);
    for (int j = 0; j < 48; ++j) dst[j] = static_cast<float>(p[j]);
  }
  return out;
}

}  // namespace posebench::bench
