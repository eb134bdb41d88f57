#include "bench/harness/data_access.h"

#include <algorithm>
#include <filesystem>
#include <iostream>
#include <numeric>
#include <stdexcept>

#include "bench/harness/config.h"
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
    if (std::find(keys.begin(), keys.end(), key) == keys.end()) {
      std::string list;
      for (const auto& k : keys) list += (list.empty() ? "" : ", ") + k;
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

}  // namespace posebench::bench
