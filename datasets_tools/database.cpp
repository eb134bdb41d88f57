#include "datasets_tools/database.h"

#include <fcntl.h>
#include <omp.h>
#include <stdio.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <map>
#include <atomic>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <optional>
#include <set>
#include <sstream>

#include "datasets_tools/bvh.h"
#include "datasets_tools/data_dir.h"
#include "datasets_tools/deepmimic.h"
#include "datasets_tools/durable.h"
#include "datasets_tools/joint_map.h"
#include "datasets_tools/json_input.h"
#include "datasets_tools/limits.h"
#include "datasets_tools/motion_matching.h"
#include "datasets_tools/retarget.h"
#include "datasets_tools/pose_track.h"
#include "datasets_tools/sha256.h"
#include "search/random.h"

namespace posebench::data {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// Bump when the rows a spec produces change (feature formula, resampling, maps): it is part of the
// cache key, so stale caches are rebuilt rather than silently reused.
// 2: held-out clips are chosen among the usable clips only (a bad clip no longer shifts the split).
constexpr int kFeatureVersion = 2;
// 2: a limb the limits would clamp turns its free twist to the least clamped pose (retarget.cpp).
constexpr int kRetargetVersion = 2;

// ---- deterministic random numbers (search/random.h), identical on every platform ----
struct Rng {
  search::random::SplitMix64 g;
  explicit Rng(std::uint64_t seed) : g(seed) {}
  // floor(u * n) rather than random::uniform_below: the held-out samples and perturbed sources of
  // existing databases were drawn this way (the bias, below 2^-53 * n, is immaterial here).
  std::uint64_t below(std::uint64_t n) { return static_cast<std::uint64_t>(search::random::uniform01(g) * n); }
  double normal() { return search::random::normal(g); }
};

// ragdoll-cmu, ragdoll-bandai, ragdoll-all, ragdoll-tiny (collect_inputs): BVH clips retargeted onto the character.
bool is_ragdoll_database(const std::string& name) { return name.rfind("ragdoll-", 0) == 0; }

// k distinct indices of [0, n) (all of them if k >= n), ascending.
std::vector<std::int64_t> sample_without_replacement(std::int64_t n, std::int64_t k, Rng& rng) {
  std::vector<std::int64_t> idx(static_cast<std::size_t>(n));
  for (std::int64_t i = 0; i < n; ++i) idx[i] = i;
  k = std::min(k, n);
  for (std::int64_t i = 0; i < k; ++i) std::swap(idx[i], idx[i + rng.below(static_cast<std::uint64_t>(n - i))]);
  idx.resize(static_cast<std::size_t>(k));
  std::sort(idx.begin(), idx.end());
  return idx;
}

std::int64_t mtime_ns(const fs::path& p) {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(fs::last_write_time(p).time_since_epoch()).count();
}

void write_text(const fs::path& p, const std::string& text) { write_file_atomic(p.string(), text); }

json read_json(const fs::path& p) {
  std::ifstream in(p);
  if (!in) throw DataError(p.string() + ": cannot open");
  try {
    return json::parse(in);
  } catch (const json::exception& e) {
    throw DataError(p.string() + ": malformed JSON: " + e.what());
  }
}

std::string shell_quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += (c == '\'') ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

// ---- sources ----
struct SourceClip {
  std::string rel;         // shown and stored in the manifest
  std::string file;        // absolute path read
  bool deepmimic = false;
  const deepmimic::Character* character = nullptr;
  const JointMapFile* joint_map = nullptr;  // your own rig: this map instead of family detection
  bool retarget = false;   // a ragdoll database's BVH clip: retargeted onto `character` (retarget.h)
};

// A path discovery could not use (not a file, a symlink that does not resolve, an unusable DeepMimic
// character), reported and stored in the manifest's "skipped" list like a clip that failed to parse.
struct Dropped {
  std::string rel;
  std::string error;
  bool clip = true;  // false for the character file: not counted among the clips
};

struct Inputs {
  std::vector<SourceClip> clips;
  std::vector<Dropped> dropped;
  json inputs = json::array();  // files whose change means a rebuild: data-dir relative, bytes, mtime, sha256
  std::vector<std::unique_ptr<deepmimic::Character>> characters;
  std::unique_ptr<JointMapFile> joint_map;
};

json input_entry(const std::string& rel, const fs::path& file) {
  return json{{"path", rel}, {"bytes", fs::file_size(file)}, {"mtime_ns", mtime_ns(file)}, {"sha256", sha256_file(file.string())}};
}

// Path shown in the manifest: relative to `base` without resolving symlinks (a loop cannot be resolved).
std::string rel_of(const fs::path& p, const fs::path& base) {
  const fs::path r = p.lexically_relative(base);
  return (r.empty() ? p : r).generic_string();
}

// Every regular file named *<ext> under `dir`, sorted. A path with that name that is not one (a folder,
// a dangling symlink, a loop) and a folder that cannot be listed go to `dropped` instead of aborting
// the build or vanishing silently. Symlinked folders are not followed (and are reported).
// Extensions compare case-insensitively: a clip named WALK.BVH (as Windows tools and some archives write
// them) is a clip, not something to skip without a word.
bool has_extension(const fs::path& p, const std::string& ext) {
  const std::string e = p.extension().string();
  return e.size() == ext.size() && std::equal(e.begin(), e.end(), ext.begin(), [](char a, char b) {
           return std::tolower(static_cast<unsigned char>(a)) == std::tolower(static_cast<unsigned char>(b));
         });
}

std::vector<fs::path> files_with_extension(const fs::path& dir, const std::string& ext, const fs::path& rel_base,
                                           const std::string& rel_prefix, std::vector<Dropped>& dropped) {
  std::vector<fs::path> out;
  // clip = false for folders: reported, but not counted among the clips.
  auto drop = [&](const fs::path& p, const std::string& why, bool clip = true) {
    dropped.push_back({rel_prefix + rel_of(p, rel_base), why, clip});
  };
  std::error_code ec;
  fs::recursive_directory_iterator it(dir, ec);
  if (ec) {
    drop(dir, "cannot list folder: " + ec.message(), false);
    return out;
  }
  for (; it != fs::recursive_directory_iterator(); it.increment(ec)) {
    if (ec) {
      drop(dir, "stopped listing: " + ec.message(), false);
      break;
    }
    const fs::path p = it->path();
    std::error_code lec;
    const bool link = it->is_symlink(lec);
    const std::string why = why_not_a_file(p.string());
    if (why.empty()) {
      if (has_extension(p, ext)) out.push_back(p);
      continue;
    }
    if (why == "a folder, not a file") {
      if (link) {
        drop(p, "symlink to a folder (not followed)", false);
      } else {
        std::error_code pec;
        fs::directory_iterator probe(p, pec);  // descend only into folders that can be listed
        if (pec) {
          drop(p, "cannot list folder: " + pec.message(), false);
          it.disable_recursion_pending();
        } else if (has_extension(p, ext)) {
          drop(p, "a folder, not a " + ext + " file");
        }
      }
      continue;
    }
    // A symlink that does not resolve may have been a clip or a folder of clips: report it whatever
    // its name. Other odd entries matter only when they carry the clip extension.
    if (has_extension(p, ext) || link) drop(p, why);
  }
  std::sort(out.begin(), out.end());
  return out;
}

void add_bvh_folder(Inputs& in, const std::string& data_dir, const std::string& dataset, const std::string& rel_dir) {
  const fs::path dir = require_dataset_path(data_dir, dataset, rel_dir);
  for (const auto& p : files_with_extension(dir, ".bvh", data_dir, "", in.dropped))
    in.clips.push_back({rel_of(p, data_dir), p.string(), false, nullptr});
}

// An unusable character (missing, malformed) drops this folder's clips, reported one by one, and
// leaves the other datasets of the build alone.
void add_deepmimic_folder(Inputs& in, const std::string& data_dir, const std::string& dataset, const std::string& rel_dir) {
  const fs::path dir = require_dataset_path(data_dir, dataset, rel_dir);
  std::vector<std::pair<std::string, std::string>> dropped;
  const std::vector<std::string> motions = deepmimic::motion_files(dir.string(), &dropped);
  for (const auto& [p, why] : dropped) in.dropped.push_back({rel_of(p, data_dir), why});
  const fs::path cpath = dir / "character_humanoid3d.txt";
  try {
    in.characters.push_back(std::make_unique<deepmimic::Character>(
        deepmimic::read_character(deepmimic::character_path(dir.string()))));
  } catch (const DataError& e) {
    in.dropped.push_back({rel_of(cpath, data_dir), e.what(), false});
    // A character that is there but broken is an input: fixing it must trigger a rebuild.
    if (why_not_a_file(cpath.string()).empty()) in.inputs.push_back(input_entry(rel_of(cpath, data_dir), cpath));
    for (const auto& p : motions)
      in.dropped.push_back({rel_of(p, data_dir), "skipped: the DeepMimic character " + rel_of(cpath, data_dir) +
                                                     " is unusable (" + e.what() + ")"});
    return;
  }
  in.inputs.push_back(input_entry(rel_of(cpath, data_dir), cpath));
  for (const auto& p : motions) in.clips.push_back({rel_of(p, data_dir), p, true, in.characters.back().get()});
}

// Unpacks the Bandai archive once into cache_dir()/bandai_namco_2 (through a temporary folder renamed
// into place, so an interrupted unpack leaves nothing that looks complete). Returns the folder.
fs::path unpack_bandai(const fs::path& archive, const Progress& progress) {
  const fs::path target = fs::path(cache_dir()) / "bandai_namco_2";
  const fs::path marker = target / ".unpacked.json";
  const auto bytes = fs::file_size(archive);
  const auto mtime = mtime_ns(archive);
  if (fs::exists(marker)) {
    try {
      const json m = read_json(marker);
      if (m.at("bytes").get<std::uintmax_t>() == bytes && m.at("mtime_ns").get<std::int64_t>() == mtime) return target;
    } catch (const std::exception&) {
    }
  }
  fs::create_directories(target.parent_path());
  remove_stale_temporaries(target.parent_path(), target.filename().string());
  const fs::path tmp = target.string() + ".tmp-" + std::to_string(::getpid());
  fs::remove_all(tmp);
  fs::create_directories(tmp);
  if (progress) progress("unpacking " + archive.string() + " into " + target.string() + " (one time, ~550 MB)");
  const auto t0 = std::chrono::steady_clock::now();
  const std::string cmd = "tar -xJf " + shell_quote(archive.string()) + " -C " + shell_quote(tmp.string());
  const int rc = std::system(cmd.c_str());
  if (rc != 0) {
    fs::remove_all(tmp);
    throw DataError("unpacking " + archive.string() + " failed (`" + cmd + "` exited with status " + std::to_string(rc) +
                    "; needs tar and xz-utils, and ~550 MB free in " + target.parent_path().string() + ")");
  }
  write_text(tmp / ".unpacked.json", json{{"archive", archive.string()}, {"bytes", bytes}, {"mtime_ns", mtime}}.dump(2));
  fs::remove_all(target);
  fs::rename(tmp, target);
  if (progress) {
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    char buf[64];
    std::snprintf(buf, sizeof buf, "unpacked in %.1f s", s);
    progress(buf);
  }
  return target;
}

void add_bandai(Inputs& in, const std::string& data_dir, const Progress& progress) {
  const std::string rel = "bandai_namco_2.tar.xz";
  const fs::path archive = require_dataset_path(data_dir, "bandai", rel);
  in.inputs.push_back(input_entry(rel, archive));
  const fs::path root = unpack_bandai(archive, progress);
  for (const auto& p : files_with_extension(root, ".bvh", root, rel + "/", in.dropped))
    in.clips.push_back({rel + "/" + rel_of(p, root), p.string(), false, nullptr});
}

// Your own mocap: every *.bvh under spec.source_dir (paths relative to it), with the joint map if given.
Inputs collect_own_inputs(const DatabaseSpec& spec) {
  Inputs in;
  const fs::path dir(spec.source_dir);
  if (!fs::is_directory(dir)) throw MissingDataError("database '" + spec.name + "': --from folder " + spec.source_dir + " does not exist");
  if (!spec.joint_map.empty()) in.joint_map = std::make_unique<JointMapFile>(read_joint_map_file(spec.joint_map));
  for (const auto& p : files_with_extension(dir, ".bvh", dir, "", in.dropped))
    in.clips.push_back({rel_of(p, dir), p.string(), false, nullptr, in.joint_map.get()});
  if (in.clips.empty() && in.dropped.empty())
    throw MissingDataError("database '" + spec.name + "': no .bvh files under " + spec.source_dir + " (searched recursively)");
  return in;
}

Inputs collect_inputs(const DatabaseSpec& spec, const std::string& data_dir, const Progress& progress) {
  if (!spec.source_dir.empty()) return collect_own_inputs(spec);
  Inputs in;
  const std::string& n = spec.name;
  // A ragdoll database (ragdoll-cmu, -bandai, -all, -tiny) holds the DeepMimic motions and its BVH clips
  // retargeted onto the DeepMimic character, so that every row is a pose the ragdoll can take.
  const bool ragdoll = is_ragdoll_database(n);
  const std::string base = ragdoll ? n.substr(8) : n;
  if (base == "cmu" || base == "all") add_bvh_folder(in, data_dir, "cmu", "cmu");
  if (base == "deepmimic" || base == "all" || (ragdoll && base != "tiny"))
    add_deepmimic_folder(in, data_dir, "deepmimic", "deepmimic");
  if (base == "bandai" || base == "all") add_bandai(in, data_dir, progress);
  if (base == "tiny") {
    add_bvh_folder(in, data_dir, "tiny", "tiny/cmu");
    add_bvh_folder(in, data_dir, "tiny", "tiny/bandai_namco");
    add_deepmimic_folder(in, data_dir, "tiny", "tiny/deepmimic");
  }
  if (spec.with_misc) add_bvh_folder(in, data_dir, "misc", "misc");  // ragdoll databases only (check_spec)
  if (ragdoll) {
    if (in.characters.empty())
      throw DataError("database '" + n + "' retargets its clips onto the DeepMimic character, which is unusable here (" +
                      (in.dropped.empty() ? std::string("not found") : in.dropped.back().error) + ")");
    for (auto& c : in.clips)
      if (!c.deepmimic) {
        c.retarget = true;
        c.character = in.characters.front().get();
      }
  }
  if (in.clips.empty() && in.dropped.empty()) {
    std::string valid;
    for (const auto& v : database_names()) valid += (valid.empty() ? "" : ", ") + v;
    if (std::find(database_names().begin(), database_names().end(), n) == database_names().end())
      throw DataError("unknown database '" + n + "' (known: " + valid +
                      "; for your own mocap give its folder: `posebench data build " + n + " --from DIR`)");
    throw MissingDataError("database '" + n + "': no clips found in " + data_dir);
  }
  return in;
}

// ---- one clip -> rows ----
struct ClipResult {
  bool ok = false;
  std::string error;
  std::vector<std::string> warnings;
  std::string sha256;
  std::uint64_t bytes = 0;
  std::int64_t mtime = 0;
  std::string family;
  int source_frames = 0;
  double source_rate = 0.0;
  int skipped_lead_in = 0;
  Array2D<float> features;            // resampled rows (all)
  std::vector<int> source_frame;      // per resampled row
  std::vector<int> kept;              // keyframes (base clips); all rows (heldout clips)
  double max_error = 0.0;
  bool retargeted = false;            // onto the DeepMimic character (a ragdoll database's BVH clip)
};

// Reads, maps, resamples and computes the features of one clip; keyframes come later (finish_clip),
// once the clip's role is known.
ClipResult process_clip(const SourceClip& src, const DatabaseSpec& spec) {
  ClipResult r;
  try {
    const std::string text = read_file_bytes(src.file);
    r.sha256 = sha256_hex(text);
    r.bytes = text.size();
    r.mtime = mtime_ns(src.file);
    BvhOptions bvh;
    if (src.joint_map) bvh.metres_per_unit = src.joint_map->family.metres_per_unit;
    Clip clip = src.deepmimic ? deepmimic::parse_motion(text, src.file, *src.character)
                              : parse_bvh(text, src.file, bvh, &r.warnings);
    if (src.joint_map) rotate_up_axis_to_y(clip, src.joint_map->up_axis);
    const JointMap map = src.joint_map ? make_joint_map(clip.skeleton, src.joint_map->family, src.file + " (joint map " + src.joint_map->path + ")")
                                       : make_joint_map(clip.skeleton, "", src.file);
    const SkeletonFamily& family = src.joint_map ? src.joint_map->family : skeleton_family(map.family);
    r.family = map.family;
    r.source_frames = clip.frames;
    r.source_rate = clip.rate_hz();
    r.skipped_lead_in = std::min(family.tpose_frames, clip.frames);
    PoseTrack track = resample_track(clip, map, spec.rate_hz, r.skipped_lead_in);
    if (src.retarget) track = retarget_track(track, *src.character, src.file);
    r.retargeted = src.retarget;
    r.features = spec.motion_matching() ? motion_matching_raw(track) : track_features(track, spec.features());
    for (float v : r.features.data)
      if (!std::isfinite(v)) throw DataError(src.file + ": non-finite feature value after forward kinematics");
    r.source_frame = track.source_frame;
    r.ok = true;
  } catch (const std::exception& e) {
    r.ok = false;
    r.error = e.what();
  }
  return r;
}

// Held-out clips keep every row; base clips keep their keyframes.
void finish_clip(ClipResult& r, const DatabaseSpec& spec, bool heldout) {
  const KeyframeResult k = extract_keyframes(r.features.data.data(), r.features.rows, r.features.cols,
                                             heldout ? 0.0 : spec.keyframe_tau);
  r.kept = k.kept;
  r.max_error = k.max_error;
}

std::string fmt(const char* f, double a, double b = 0, double c = 0, double d = 0) {
  char buf[256];
  std::snprintf(buf, sizeof buf, f, a, b, c, d);
  return buf;
}

QuerySet make_query_set(const std::string& name, Array2D<float> queries, Array2D<std::int32_t> frames,
                        search::MatrixView base, const ExactKnn& knn, json meta) {
  QuerySet q;
  q.name = name;
  q.queries = std::move(queries);
  q.frames = std::move(frames);
  const std::int64_t m = q.queries.rows;
  q.gt_ids = Array2D<std::int64_t>(m, kGroundTruthK);
  q.gt_dists = Array2D<float>(m, kGroundTruthK);
  if (m > 0) knn(base, q.view(), kGroundTruthK, q.gt_ids.data.data(), q.gt_dists.data.data());
  meta["set"] = name;
  meta["m"] = m;
  meta["k"] = kGroundTruthK;
  meta["ground_truth"] = "exact: search core 'brute', true Euclidean distances, ascending; padded -1/inf when n < k";
  q.meta = std::move(meta);
  return q;
}

}  // namespace

// ---- DatabaseSpec ----
json DatabaseSpec::to_json() const {
  json j = json{{"name", name},
              {"rate_hz", rate_hz},
              {"position_weight", position_weight},
              {"velocity_weight", velocity_weight},
              {"keyframe_tau", keyframe_tau},
              {"holdout_every", holdout_every},
              {"perturb_sigma", perturb_sigma},
              {"heldout_queries", heldout_queries},
              {"perturbed_queries", perturbed_queries},
              {"seed", seed}};
  if (!source_dir.empty()) j["source_dir"] = source_dir;
  if (feature_kind != "pose") j["features"] = feature_kind;
  if (!mm_weights.empty()) j["mm_weights"] = mm_weights;
  if (with_misc) j["with_misc"] = true;
  if (!joint_map.empty()) {
    j["joint_map"] = joint_map;
    j["joint_map_sha256"] = sha256_hex(read_file_capped(joint_map, limits::kMaxJointMapBytes, "joint map"));
  }
  return j;
}

int DatabaseSpec::dim() const { return motion_matching() ? kMotionMatchingDims : feature_dim(features()); }

std::string DatabaseSpec::hash() const {
  json j = to_json();
  j["schema_version"] = kDatabaseSchemaVersion;
  j["feature_version"] = kFeatureVersion;
  // A ragdoll database's rows are the retargeter's output: a retargeter that poses clips differently makes
  // another database (and its cached copies stale), as a feature change does.
  if (is_ragdoll_database(name) && source_dir.empty()) j["retarget_version"] = kRetargetVersion;
  return sha256_hex(j.dump()).substr(0, 16);
}

// ---- PoseDatabase ----
const QuerySet& PoseDatabase::query_set(const std::string& name) const {
  const auto it = query_sets.find(name);
  if (it != query_sets.end()) return it->second;
  std::string have;
  for (const auto& [k, v] : query_sets) have += (have.empty() ? "" : ", ") + k;
  throw DataError((path.empty() ? std::string("database") : path) + ": no query set '" + name + "' (has: " +
                  (have.empty() ? "none" : have) + ")");
}

std::string PoseDatabase::clip_path(int clip) const {
  const auto& s = manifest.at("sources");
  if (clip < 0 || clip >= static_cast<int>(s.size()))
    throw DataError(path + ": clip index " + std::to_string(clip) + " out of range (" + std::to_string(s.size()) + " sources)");
  return s[clip].at("path").get<std::string>();
}

namespace {

// Databases whose features.npy was hashed in this process (or in the parent before fork), keyed by
// file identity and change time, so a file rewritten since is hashed again.
struct VerifiedKey {
  dev_t dev;
  ino_t ino;
  off_t size;
  std::int64_t mtime_ns, ctime_ns;
  auto operator<=>(const VerifiedKey&) const = default;
};
std::mutex verified_mutex;
std::set<VerifiedKey> verified;

}  // namespace

void verify_database_features(const std::string& path, const json& manifest) {
  const std::string file = (fs::path(path) / "features.npy").string();
  const std::string want = manifest.value("features_sha256", "");
  if (want.empty()) throw DataError("database " + path + ": manifest.json has no features_sha256 (rebuild with `posebench data build`)");
  struct stat st{};
  if (::stat(file.c_str(), &st) != 0) throw DataError("database " + path + ": cannot stat " + file + ": " + std::strerror(errno));
  const VerifiedKey key{st.st_dev, st.st_ino, st.st_size,
                        std::int64_t(st.st_mtim.tv_sec) * 1000000000 + st.st_mtim.tv_nsec,
                        std::int64_t(st.st_ctim.tv_sec) * 1000000000 + st.st_ctim.tv_nsec};
  {
    std::lock_guard<std::mutex> lock(verified_mutex);
    if (verified.count(key)) return;
  }
  const std::string got = sha256_file(file);
  if (got != want)
    throw DataError("database " + path + ": features.npy does not match the manifest's features_sha256 (file " + got.substr(0, 16) +
                    "..., manifest.json says " + want.substr(0, 16) + "...): the file was changed or damaged after the "
                    "build; rebuild it with `posebench data build --force`");
  std::lock_guard<std::mutex> lock(verified_mutex);
  verified.insert(key);
}

void verify_database_features(const std::string& path) {
  verify_database_features(path, read_json(fs::path(path) / "manifest.json"));
}

PoseDatabase load_database(const std::string& path, bool with_queries) {
  const fs::path dir(path);
  if (!fs::is_directory(dir)) throw MissingDataError(path + ": no pose database here (not a folder)");
  if (!fs::exists(dir / "manifest.json")) throw DataError(path + ": not a pose database (no manifest.json)");
  PoseDatabase db;
  db.path = path;
  db.manifest = read_json(dir / "manifest.json");
  const auto& m = db.manifest;
  if (!m.contains("schema_version") || m["schema_version"] != kDatabaseSchemaVersion)
    throw DataError(path + "/manifest.json: schema_version is " + (m.contains("schema_version") ? m["schema_version"].dump() : "missing") +
                    ", this build reads " + std::to_string(kDatabaseSchemaVersion) + " (rebuild with `posebench data build`)");
  db.features = read_npy<float>((dir / "features.npy").string());
  verify_database_features(path, m);
  db.frames = read_npy<std::int32_t>((dir / "frames.npy").string());
  const std::int64_t n = db.features.rows, d = db.features.cols;
  if (m.value("n", std::int64_t(-1)) != n || m.value("dim", std::int64_t(-1)) != d)
    throw DataError(path + ": features.npy is " + std::to_string(n) + " x " + std::to_string(d) + " but manifest.json says " +
                    m.value("n", json()).dump() + " x " + m.value("dim", json()).dump());
  if (db.frames.rows != n || db.frames.cols != 2)
    throw DataError(path + "/frames.npy: shape " + std::to_string(db.frames.rows) + " x " + std::to_string(db.frames.cols) +
                    ", expected " + std::to_string(n) + " x 2");
  if (!with_queries || !fs::is_directory(dir / "queries")) return db;
  for (const auto& e : fs::directory_iterator(dir / "queries")) {
    if (!e.is_directory()) continue;
    const fs::path q = e.path();
    QuerySet s;
    s.name = q.filename().string();
    s.queries = read_npy<float>((q / "queries.npy").string());
    s.frames = read_npy<std::int32_t>((q / "frames.npy").string());
    s.gt_ids = read_npy<std::int64_t>((q / "gt_ids.npy").string());
    s.gt_dists = read_npy<float>((q / "gt_dists.npy").string());
    s.meta = read_json(q / "meta.json");
    const std::int64_t mq = s.queries.rows;
    auto bad = [&](const std::string& what) { throw DataError(q.string() + ": " + what); };
    if (s.queries.cols != d) bad("queries.npy has " + std::to_string(s.queries.cols) + " columns, the base has " + std::to_string(d));
    if (s.frames.rows != mq || s.frames.cols != 2) bad("frames.npy shape does not match queries.npy (m x 2)");
    if (s.gt_ids.rows != mq || s.gt_dists.rows != mq || s.gt_ids.cols != s.gt_dists.cols)
      bad("gt_ids.npy / gt_dists.npy shapes do not match queries.npy");
    for (std::int64_t id : s.gt_ids.data)
      if (id < -1 || id >= n) bad("gt_ids.npy holds id " + std::to_string(id) + " outside the base (n = " + std::to_string(n) + ")");
    db.query_sets.emplace(s.name, std::move(s));
  }
  return db;
}

void write_database(const std::string& path, const PoseDatabase& db) {
  const fs::path target = fs::absolute(path);
  if (db.frames.rows != db.features.rows || db.frames.cols != 2)
    throw DataError("write_database " + path + ": frames must be n x 2 for n = features rows");
  fs::create_directories(target.parent_path());
  remove_stale_temporaries(target.parent_path(), target.filename().string());  // left by killed writers
  const bool replacing = fs::exists(target);
  // Only a database (or nothing) is ever replaced: a user's folder given as --out keeps its files.
  if (replacing && !(fs::is_directory(target) && (fs::is_empty(target) || fs::exists(target / "manifest.json"))))
    throw DataError("write_database " + path + ": refusing to replace it: it exists and is not a posebench database " +
                    "(no manifest.json); give a new or empty folder");
  const fs::path tmp = target.string() + ".tmp-" + std::to_string(::getpid());
  fs::remove_all(tmp);
  fs::create_directories(tmp);
  try {
    write_npy((tmp / "features.npy").string(), db.features);
    write_npy((tmp / "frames.npy").string(), db.frames);
    for (const auto& [name, q] : db.query_sets) {
      const fs::path qd = tmp / "queries" / name;
      fs::create_directories(qd);
      write_npy((qd / "queries.npy").string(), q.queries);
      write_npy((qd / "frames.npy").string(), q.frames);
      write_npy((qd / "gt_ids.npy").string(), q.gt_ids);
      write_npy((qd / "gt_dists.npy").string(), q.gt_dists);
      write_text(qd / "meta.json", q.meta.dump(2) + "\n");
    }
    json m = db.manifest;
    m["schema_version"] = kDatabaseSchemaVersion;
    m["n"] = db.features.rows;
    m["dim"] = db.features.cols;
    m["features_sha256"] = sha256_file((tmp / "features.npy").string());
    write_text(tmp / "manifest.json", m.dump(2) + "\n");
    durable_point("committing database " + target.string());
    if (!replacing && ::rename(tmp.c_str(), target.c_str()) == 0) {
      sync_folder(target.parent_path());
      return;
    }
    if (!replacing && fs::exists(target / "manifest.json")) {
      // Another writer finished the same folder while we built ours: folders are only renamed in
      // once complete, so theirs is whole. Keep it if it holds the same data, else replace it.
      const json theirs = read_json(target / "manifest.json");
      if (theirs.value("features_sha256", "") == m["features_sha256"].get<std::string>() &&
          theirs.value("options_hash", "") == m.value("options_hash", "")) {
        fs::remove_all(tmp);
        return;
      }
    }
    // Replace: swap the two folders in one step, so `path` is never missing or half there.
    if (::renameat2(AT_FDCWD, tmp.c_str(), AT_FDCWD, target.c_str(), RENAME_EXCHANGE) == 0) {
      sync_folder(target.parent_path());
      fs::remove_all(tmp);  // now holds the old database
    } else {
      // No RENAME_EXCHANGE on this file system: move the old one aside first.
      const fs::path old = target.string() + ".old-" + std::to_string(::getpid());
      fs::remove_all(old);
      if (fs::exists(target)) fs::rename(target, old);
      fs::rename(tmp, target);
      sync_folder(target.parent_path());
      fs::remove_all(old);
    }
  } catch (const fs::filesystem_error& e) {
    fs::remove_all(tmp);
    throw DataError("writing database " + path + ": " + e.what());
  } catch (...) {
    fs::remove_all(tmp);
    throw;
  }
}

namespace {
// The character a ragdoll database retargeted onto: the character file among its inputs.
deepmimic::Character ragdoll_character(const json& manifest) {
  for (const auto& in : manifest.value("inputs", json::array()))
    if (const std::string p = in.value("path", ""); fs::path(p).filename() == "character_humanoid3d.txt")
      return deepmimic::read_character((fs::path(manifest.value("data_dir", std::string())) / p).string());
  throw DataError("database " + manifest.value("dataset", std::string("?")) + ": a ragdoll database without its character among its inputs");
}

PoseTrack source_track(const json& manifest, double rate_hz, const std::string& file, const std::string& text) {
  if (manifest.contains("joint_map")) {
    const JointMapFile m = parse_joint_map_file(manifest["joint_map"].at("map").dump(),
                                                manifest["joint_map"].value("path", std::string("joint map")));
    Clip clip = parse_bvh(text, file, {m.family.metres_per_unit});
    rotate_up_axis_to_y(clip, m.up_axis);
    const JointMap map = make_joint_map(clip.skeleton, m.family, file);
    return resample_track(clip, map, rate_hz, std::min(m.family.tpose_frames, clip.frames));
  }
  const Clip clip = parse_bvh(text, file);
  const JointMap map = make_joint_map(clip.skeleton, "", file);
  return resample_track(clip, map, rate_hz, std::min(skeleton_family(map.family).tpose_frames, clip.frames));
}

// The file a manifest's source path names (Bandai's clips: the unpacked archive in the cache).
std::string source_file(const json& manifest, const std::string& rel) {
  const std::string bandai = "bandai_namco_2.tar.xz/";
  return rel.rfind(bandai, 0) == 0 ? (fs::path(cache_dir()) / "bandai_namco_2" / rel.substr(bandai.size())).string()
                                   : (fs::path(manifest.value("data_dir", std::string())) / rel).string();
}
}  // namespace

bool is_retargeted_source(const json& manifest, const std::string& rel) {
  for (const auto& src : manifest.value("sources", json::array()))
    if (src.value("path", "") == rel) return src.contains("retargeted");
  return false;
}

PoseTrack source_clip_track(const json& manifest, const std::string& rel, double rate_hz) {
  const std::string file = source_file(manifest, rel);
  const std::string text = read_file_bytes(file);
  const PoseTrack track = source_track(manifest, rate_hz, file, text);
  // A clip the builder retargeted (a ragdoll database's), as it retargeted it.
  if (is_retargeted_source(manifest, rel)) return retarget_track(track, ragdoll_character(manifest), file);
  return track;
}

RetargetedSource source_clip_retargeted(const json& manifest, const std::string& rel) {
  if (!is_retargeted_source(manifest, rel))
    throw DataError(rel + ": not a retargeted clip of database " + manifest.value("dataset", std::string("?")));
  const std::string file = source_file(manifest, rel);
  const PoseTrack track = source_track(manifest, manifest.value("rate_hz", 30.0), file, read_file_bytes(file));
  RetargetedSource out;
  out.clip = retarget_to_character(track, ragdoll_character(manifest), file).clip;
  out.source_frame = track.source_frame;
  return out;
}

Array2D<float> source_clip_features(const json& manifest, const std::string& rel, double rate_hz) {
  const json& opt = manifest.at("options");
  const std::string kind = opt.value("features", std::string("pose"));
  if (kind != "pose" && kind != "motion-matching")
    throw DataError(rel + ": the database's feature kind '" + kind + "' is unknown to this build");
  const PoseTrack track = source_clip_track(manifest, rel, rate_hz);
  if (kind == "motion-matching") {
    // The builder's raw features, normalised with the base's statistics, as every query of the database is.
    if (!manifest.contains("normalisation"))
      throw DataError(rel + ": the motion-matching database's manifest has no normalisation");
    const Normalisation z = Normalisation::from_json(manifest["normalisation"], "manifest of " + rel);
    Array2D<float> f = motion_matching_raw(track);
    for (std::int64_t i = 0; i < f.rows; ++i) z.apply(f.row(i));
    return f;
  }
  return track_features(track, FeatureOptions{opt.value("position_weight", 1.0), opt.value("velocity_weight", 0.0)});
}

std::string database_cache_path(const DatabaseSpec& spec) {
  return (fs::path(cache_dir()) / "db" / (spec.name + "-" + spec.hash())).string();
}

namespace {

// ---- the steps of build_database, in the order it runs them ----

struct Stopwatch {
  std::chrono::steady_clock::time_point t0 = std::chrono::steady_clock::now();
  double seconds() const { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); }
};

// The name becomes a cache folder (and its lock file): `/abs`, `../../n` or `a/b` would put them outside
// the cache, so a name is plain whatever it names (every built-in name is).
void check_name(const DatabaseSpec& spec) {
  const bool plain = !spec.name.empty() && spec.name.size() <= 64 && std::isalnum(static_cast<unsigned char>(spec.name[0])) &&
                     std::all_of(spec.name.begin(), spec.name.end(), [](char c) {
                       return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.';
                     });
  if (!plain)
    throw DataError("database name '" + spec.name + "' must be a plain name: a letter or digit, then letters, digits, "
                    "'_', '-' or '.' (at most 64), as it names the cache folder");
}

// Checks everything a spec says before anything touches the file system (ensure_database calls it
// before its lock file, whose path is made from the name).
void check_spec(const DatabaseSpec& spec) {
  check_name(spec);
  if (!(spec.rate_hz > 0.0) || !std::isfinite(spec.rate_hz)) throw DataError("database rate must be positive (got " + std::to_string(spec.rate_hz) + " Hz)");
  const auto at_least_zero = [&](double v, const char* option) {
    if (!(v >= 0.0) || !std::isfinite(v))
      throw DataError("database '" + spec.name + "': " + option + " must be a finite number >= 0, got " + fmt("%g", v));
  };
  at_least_zero(spec.keyframe_tau, "--keyframes (keyframe_tau)");
  at_least_zero(spec.perturb_sigma, "--perturb-sigma (perturb_sigma)");
  at_least_zero(spec.velocity_weight, "--velocity-weight (velocity_weight)");
  // A weight this small rounds the positions to zero in float32: every row would look the same.
  if (!(spec.position_weight > limits::kMinScale) || !std::isfinite(spec.position_weight))
    throw DataError("database '" + spec.name + "': --position-weight (position_weight) must be a finite number above " +
                    fmt("%g", limits::kMinScale) + ", got " + fmt("%g", spec.position_weight));
  if (spec.holdout_every < 0 || spec.holdout_every == 1) throw DataError("holdout_every must be 0 (none) or >= 2");
  if (spec.heldout_queries < 0 || spec.perturbed_queries < 0)
    throw DataError("database options: heldout_queries and perturbed_queries must be >= 0");
  for (const auto& [n, option] : {std::pair{spec.heldout_queries, "--heldout-queries (heldout_queries)"},
                                  std::pair{spec.perturbed_queries, "--perturbed-queries (perturbed_queries)"}})
    if (n > limits::kMaxQuerySetRows)
      throw DataError("database '" + spec.name + "': " + option + " is " + std::to_string(n) + ", over the limit of " +
                      std::to_string(limits::kMaxQuerySetRows) + " queries (each keeps 100 true neighbours; docs/limits.md)");
  if (spec.feature_kind != "pose" && spec.feature_kind != "motion-matching")
    throw DataError("database '" + spec.name + "': unknown feature kind '" + spec.feature_kind +
                    "' (--features): pose or motion-matching");
  if (spec.motion_matching()) {
    motion_matching_layout(spec.mm_weights);  // an unknown block or a bad weight: error now
    if (spec.velocity_weight > 0 || spec.keyframe_tau > 0)
      throw DataError("database '" + spec.name + "': --velocities and --keyframes apply to pose features; "
                      "motion-matching features carry their own velocities and keep every frame");
  } else if (!spec.mm_weights.empty()) {
    throw DataError("database '" + spec.name + "': --mm-weight needs --features motion-matching");
  }
  if (!spec.joint_map.empty() && spec.source_dir.empty())
    throw DataError("database '" + spec.name + "': a joint map (--joint-map " + spec.joint_map +
                    ") is for your own mocap and needs its folder (--from DIR); the built-in datasets map themselves");
  const auto& names = database_names();
  if (is_ragdoll_database(spec.name) && spec.source_dir.empty() &&
      std::find(names.begin(), names.end(), spec.name) == names.end())
    throw DataError("unknown database '" + spec.name + "': the ragdoll databases are ragdoll-cmu, ragdoll-bandai, "
                    "ragdoll-all and ragdoll-tiny");
  if (spec.with_misc && (!is_ragdoll_database(spec.name) || !spec.source_dir.empty()))
    throw DataError("database '" + spec.name + "': --with-misc (with_misc) belongs to the ragdoll databases (ragdoll-cmu, "
                    "ragdoll-bandai, ragdoll-all, ragdoll-tiny)");
  if (!spec.source_dir.empty()) {
    bool builtin = std::find(names.begin(), names.end(), spec.name) != names.end();
    for (const auto& d : dataset_catalogue()) builtin = builtin || d.name == spec.name;
    if (builtin)
      throw DataError("database name '" + spec.name + "' is a built-in dataset; give your own mocap another name "
                      "(e.g. `posebench data build my-" + spec.name + " --from " + spec.source_dir + "`)");
  }
}

// Where a spec's source paths are relative to: your own folder, else the data directory.
std::string source_root(const DatabaseSpec& spec, const std::string& data_dir) {
  return spec.source_dir.empty() ? data_dir : fs::absolute(spec.source_dir).lexically_normal().string();
}

void remove_killed_builds(const std::string& out_path, const Progress& progress) {
  const fs::path target = fs::absolute(out_path);
  for (const auto& p : remove_stale_temporaries(target.parent_path(), target.filename().string()))
    if (progress) progress("removed " + p + " (left by a build that was killed)");
}

void report_start(const DatabaseSpec& spec, const std::string& data_dir, const Inputs& in, const Progress& progress) {
  if (!progress) return;
  progress("building '" + spec.name + "' from " + std::to_string(in.clips.size()) + " clips in " + data_dir);
  for (const Dropped& d : in.dropped) progress("skipping " + d.rel + ": " + d.error);
}

// Every clip through process_clip, in parallel; failures and warnings reported as they come, with a
// count at most once a second.
std::vector<ClipResult> read_clips(const Inputs& in, const DatabaseSpec& spec, const Stopwatch& clock,
                                   const Progress& progress) {
  const int nclips = static_cast<int>(in.clips.size());
  std::vector<ClipResult> results(nclips);
  std::atomic<int> done{0};
  std::atomic<std::int64_t> frames_done{0};
  std::mutex progress_mutex;
  double last_report = 0.0;
#pragma omp parallel for schedule(dynamic, 1)
  for (int i = 0; i < nclips; ++i) {
    results[i] = process_clip(in.clips[i], spec);
    const int nd = ++done;
    frames_done += results[i].source_frames;
    if (progress) {
      std::lock_guard<std::mutex> lock(progress_mutex);
      const double t = clock.seconds();
      if (!results[i].ok) progress("skipping " + in.clips[i].rel + ": " + results[i].error);
      for (const auto& w : results[i].warnings) progress("warning: " + w);
      if (t - last_report > 1.0 || nd == nclips) {
        last_report = t;
        progress(fmt("%.0f/%.0f clips, %.0f source frames, %.1f s", nd, nclips, double(frames_done.load()), t));
      }
    }
  }
  return results;
}

// Held-out clips: one in holdout_every of the USABLE clips in path order, so a clip that failed (or a
// path discovery dropped) does not shift the split nor leave a hole where a held-out clip should be.
struct Holdout {
  std::vector<char> heldout;  // per clip
  int usable = 0;             // clips that were read
  int phase = -1;             // the usable clip at this position (mod holdout_every) is held out
  bool operator()(std::size_t clip) const { return heldout[clip] != 0; }
};

Holdout choose_heldout(const std::vector<ClipResult>& results, const DatabaseSpec& spec) {
  Holdout h;
  h.heldout.assign(results.size(), 0);
  h.phase = spec.holdout_every > 0 ? static_cast<int>(spec.seed % spec.holdout_every) : -1;
  for (std::size_t i = 0; i < results.size(); ++i) {
    if (!results[i].ok) continue;
    h.heldout[i] = spec.holdout_every > 0 && h.usable % spec.holdout_every == h.phase;
    ++h.usable;
  }
  return h;
}

void keep_keyframes(std::vector<ClipResult>& results, const DatabaseSpec& spec, const Holdout& is_heldout) {
  const int nclips = static_cast<int>(results.size());
#pragma omp parallel for schedule(dynamic, 1)
  for (int i = 0; i < nclips; ++i)
    if (results[i].ok) finish_clip(results[i], spec, is_heldout(i));
}

// The base and the held-out pool, in path order, with the manifest's per-clip lists and the summary.
struct Assembly {
  PoseDatabase db;  // features and frames of the base; query sets and manifest come later
  Array2D<float> pool;
  Array2D<std::int32_t> pool_frames;
  json sources = json::array(), skipped = json::array();
  BuildSummary sum;
  std::int64_t base_at = 0, pool_at = 0;  // rows filled so far
  std::optional<Normalisation> normalisation;  // motion matching: fitted over the base, applied to every row
};

void record_skipped(Assembly& a, const std::string& rel, const std::string& error, bool clip) {
  if (clip) {
    a.sum.clips_total++;
    a.sum.clips_skipped++;
  }
  a.sum.skipped.push_back(rel + ": " + error);
  a.skipped.push_back({{"path", rel}, {"error", error}});
}

// A source file whose change must trigger a rebuild (a bad clip that gets fixed too). The Bandai
// clips come from the unpacked archive, which is the input recorded for them.
void record_input(Inputs& in, const std::string& rel, const ClipResult& r) {
  if (!rel.starts_with("bandai_namco_2.tar.xz/"))
    in.inputs.push_back({{"path", rel}, {"bytes", r.bytes}, {"mtime_ns", r.mtime}, {"sha256", r.sha256}});
}

void append_clip(Assembly& a, const std::string& rel, const ClipResult& r, bool held) {
  a.sum.clips_total++;
  (held ? a.sum.clips_heldout : a.sum.clips_base)++;
  const int clip_index = static_cast<int>(a.sources.size());
  a.sources.push_back({{"path", rel}, {"sha256", r.sha256}, {"bytes", r.bytes}, {"family", r.family},
                       {"role", held ? "heldout" : "base"}, {"frames", r.source_frames}, {"rate_hz", r.source_rate},
                       {"lead_in_skipped", r.skipped_lead_in}, {"frames_resampled", r.features.rows},
                       {"frames_kept", r.kept.size()}, {"keyframe_max_error", r.max_error}});
  if (r.retargeted) a.sources.back()["retargeted"] = "onto the DeepMimic humanoid (datasets_tools/retarget.h)";
  if (rel.rfind("misc/", 0) == 0) a.sources.back()["origin"] = "undocumented (misc/: see the data README)";
  a.sum.source_frames += r.source_frames;
  a.sum.resampled_frames += r.features.rows;
  a.sum.keyframe_max_error = std::max(a.sum.keyframe_max_error, r.max_error);
  Array2D<float>& dst = held ? a.pool : a.db.features;
  Array2D<std::int32_t>& dst_frames = held ? a.pool_frames : a.db.frames;
  std::int64_t& at = held ? a.pool_at : a.base_at;
  const std::int64_t d = dst.cols;
  for (int k : r.kept) {
    std::copy(r.features.row(k), r.features.row(k) + d, dst.row(at));
    dst_frames(at, 0) = clip_index;
    dst_frames(at, 1) = r.source_frame[k];
    ++at;
  }
}

Assembly assemble(Inputs& in, const std::vector<ClipResult>& results, const Holdout& is_heldout, int d) {
  Assembly a;
  a.sum.dim = d;
  std::int64_t base_rows = 0, pool_rows = 0;
  for (std::size_t i = 0; i < results.size(); ++i)
    if (results[i].ok) (is_heldout(i) ? pool_rows : base_rows) += static_cast<std::int64_t>(results[i].kept.size());
  a.db.features = Array2D<float>(base_rows, d);
  a.db.frames = Array2D<std::int32_t>(base_rows, 2);
  a.pool = Array2D<float>(pool_rows, d);
  a.pool_frames = Array2D<std::int32_t>(pool_rows, 2);
  for (const Dropped& dr : in.dropped) record_skipped(a, dr.rel, dr.error, dr.clip);
  for (std::size_t i = 0; i < results.size(); ++i) {
    const ClipResult& r = results[i];
    const std::string& rel = in.clips[i].rel;
    if (r.ok) {
      append_clip(a, rel, r, is_heldout(i));
      record_input(in, rel, r);
    } else {
      record_skipped(a, rel, r.error, true);
      if (!r.sha256.empty()) record_input(in, rel, r);
    }
  }
  a.sum.base_rows = base_rows;
  return a;
}

// A build with no base, or whose requested held-out set would be empty, is an error: every later run
// on it would fail.
void check_rows(const Assembly& a, const DatabaseSpec& spec, const Holdout& h) {
  const BuildSummary& sum = a.sum;
  if (sum.base_rows == 0)
    throw DataError("database '" + spec.name + "': no usable base clip (" + std::to_string(sum.clips_skipped) + " of " +
                    std::to_string(sum.clips_total) + " skipped" + (sum.skipped.empty() ? "" : "; first: " + sum.skipped.front()) + ")");
  const bool make_heldout = spec.holdout_every > 0 && spec.heldout_queries > 0;
  if (make_heldout && a.pool.rows == 0)
    throw DataError("database '" + spec.name + "': the held-out query set would be empty: " +
                    (sum.clips_heldout == 0
                         ? "no usable clip is held out (" + std::to_string(h.usable) + " usable clips, one in " +
                               std::to_string(spec.holdout_every) + " held out from position " +
                               std::to_string(h.phase) + " = seed % " + std::to_string(spec.holdout_every) +
                               "); use another seed, a smaller holdout, or holdout 0 for no held-out set"
                         : "the " + std::to_string(sum.clips_heldout) + " held-out clips gave no rows"));
}

// Motion matching: every block normalised by its spread over the base (motion_matching.h), base and pool alike.
void normalise_rows(Assembly& a, const DatabaseSpec& spec) {
  a.normalisation = fit_normalisation(a.db.features, motion_matching_layout(spec.mm_weights));
  for (std::int64_t i = 0; i < a.db.features.rows; ++i) a.normalisation->apply(a.db.features.row(i));
  for (std::int64_t i = 0; i < a.pool.rows; ++i) a.normalisation->apply(a.pool.row(i));
}

// Motion matching's perturbed query: a base frame whose desired trajectory a player does not follow exactly,
// each future position moved by N(0, 0.1 m) per axis and each future direction turned by N(0, 10°)
// (in raw units, then normalised again).
void perturb_trajectory(float* row, const Normalisation& z, Rng& rng) {
  constexpr double kPositionSigma = 0.1, kDirectionSigma = 10.0 * 3.14159265358979323846 / 180.0;
  double dpos[6], dangle[3];  // drawn in this order: the perturbed sets of existing databases were
  for (double& v : dpos) v = kPositionSigma * rng.normal();
  for (double& v : dangle) v = kDirectionSigma * rng.normal();
  move_trajectory(row, z, dpos, dangle);
}

// A seeded subsample of the held-out pool.
QuerySet heldout_set(const Assembly& a, const DatabaseSpec& spec, const ExactKnn& knn) {
  const std::int64_t d = a.pool.cols;
  Rng rng(spec.seed ^ 0x68656c646f7574ULL);  // "heldout"
  const auto pick = sample_without_replacement(a.pool.rows, spec.heldout_queries, rng);
  Array2D<float> q(static_cast<std::int64_t>(pick.size()), d);
  Array2D<std::int32_t> f(static_cast<std::int64_t>(pick.size()), 2);
  for (std::size_t i = 0; i < pick.size(); ++i) {
    std::copy(a.pool.row(pick[i]), a.pool.row(pick[i]) + d, q.row(i));
    f(i, 0) = a.pool_frames(pick[i], 0);
    f(i, 1) = a.pool_frames(pick[i], 1);
  }
  return make_query_set("heldout", std::move(q), std::move(f), a.db.view(), knn,
      {{"seed", spec.seed}, {"pool_rows", a.pool.rows}, {"holdout_every", spec.holdout_every},
       {"description", "frames of held-out clips (every " + std::to_string(spec.holdout_every) +
                       "th clip in path order, never in the base), seeded subsample"}});
}

// Seeded base poses with Gaussian noise on the position columns.
QuerySet perturbed_set(const PoseDatabase& db, const DatabaseSpec& spec, const ExactKnn& knn,
                       const std::optional<Normalisation>& z) {
  const std::int64_t d = db.dim();
  Rng rng(spec.seed ^ 0x7065727475726bULL);  // "perturb"
  const std::int64_t m = spec.perturbed_queries;
  Array2D<float> q(m, d);
  Array2D<std::int32_t> f(m, 2);
  const double sigma = spec.perturb_sigma * spec.position_weight;  // metres, in the weighted feature units
  for (std::int64_t i = 0; i < m; ++i) {
    const std::int64_t src = static_cast<std::int64_t>(rng.below(static_cast<std::uint64_t>(db.size())));
    std::copy(db.features.row(src), db.features.row(src) + d, q.row(i));
    if (z) perturb_trajectory(q.row(i), *z, rng);
    else
      for (int c = 0; c < kPositionDims; ++c) q(i, c) += static_cast<float>(sigma * rng.normal());
    f(i, 0) = db.frames(src, 0);
    f(i, 1) = db.frames(src, 1);
  }
  if (z)
    return make_query_set("perturbed", std::move(q), std::move(f), db.view(), knn,
        {{"seed", spec.seed}, {"trajectory_sigma_m", 0.1}, {"direction_sigma_deg", 10.0},
         {"description", "base frames whose desired trajectory is perturbed as a player's: each future position "
                         "by N(0, 0.1 m) per axis, each future direction turned by N(0, 10 deg); frames.npy names "
                         "the base frame"}});
  return make_query_set("perturbed", std::move(q), std::move(f), db.view(), knn,
      {{"seed", spec.seed}, {"sigma", spec.perturb_sigma},
       {"description", "base poses plus Gaussian noise of sigma metres on each position column (velocity columns "
                       "unchanged); frames.npy names the base pose perturbed"}});
}

void add_query_sets(Assembly& a, const DatabaseSpec& spec, const ExactKnn& knn, const Progress& progress) {
  if (progress)
    progress(fmt("base %.0f rows x %.0f; computing exact ground truth (k = 100)", double(a.sum.base_rows), a.sum.dim));
  if (spec.holdout_every > 0 && spec.heldout_queries > 0) a.db.query_sets.emplace("heldout", heldout_set(a, spec, knn));
  if (spec.perturbed_queries > 0) a.db.query_sets.emplace("perturbed", perturbed_set(a.db, spec, knn, a.normalisation));
}

// One CSV record's fields (RFC 4180 quoting: a quoted field may hold commas and doubled quotes).
std::vector<std::string> csv_fields(const std::string& line) {
  std::vector<std::string> out(1);
  bool quoted = false;
  for (std::size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted) {
      if (c == '"' && i + 1 < line.size() && line[i + 1] == '"') out.back() += '"', ++i;
      else if (c == '"') quoted = false;
      else out.back() += c;
    } else if (c == '"') {
      quoted = true;
    } else if (c == ',') {
      out.emplace_back();
    } else if (c != '\r') {
      out.back() += c;
    }
  }
  return out;
}

// The licence of every file the data directory's MANIFEST.csv lists (columns "path" and "license"), by path;
// empty when there is no such file or it has neither column (a user's own folder).
std::map<std::string, std::string> data_licences(const std::string& data_dir) {
  std::map<std::string, std::string> out;
  std::ifstream f(fs::path(data_dir) / "MANIFEST.csv");
  std::string line;
  if (!f || !std::getline(f, line)) return out;
  const std::vector<std::string> head = csv_fields(line);
  const auto col = [&](const char* name) { return std::find(head.begin(), head.end(), name) - head.begin(); };
  const auto path_col = static_cast<std::size_t>(col("path")), licence_col = static_cast<std::size_t>(col("license"));
  if (path_col >= head.size() || licence_col >= head.size()) return out;
  while (std::getline(f, line)) {
    const std::vector<std::string> row = csv_fields(line);
    if (row.size() > std::max(path_col, licence_col)) out[row[path_col]] = row[licence_col];
  }
  return out;
}

// Each source's licence (a Bandai clip's is its archive's), and per licence how many sources carry it.
json record_licences(json& sources, const std::string& data_dir) {
  const std::map<std::string, std::string> known = data_licences(data_dir);
  json count = json::object();
  for (auto& src : sources) {
    std::string rel = src.value("path", ""), licence = "not listed in the data directory's MANIFEST.csv";
    if (const auto slash = rel.find(".tar.xz/"); slash != std::string::npos) rel = rel.substr(0, slash + 7);
    if (const auto it = known.find(rel); it != known.end() && !it->second.empty()) licence = it->second;
    src["licence"] = licence;
    count[licence] = count.value(licence, 0) + 1;
  }
  return count;
}

json make_manifest(const DatabaseSpec& spec, const std::string& data_dir, const Inputs& in, const Assembly& a) {
  const FeatureLayout layout = spec.motion_matching() ? motion_matching_layout(spec.mm_weights) : feature_layout(spec.features());
  json blocks = json::array();
  for (const auto& b : layout.blocks)
    blocks.push_back({{"name", b.name}, {"offset", b.offset}, {"size", b.size}, {"weight", b.weight}, {"units", b.units}});
  json joints = json::array();
  for (auto j : canonical_joint_names()) joints.push_back(std::string(j));
  std::int64_t base_resampled = 0;
  for (const auto& s : a.sources)
    if (s["role"] == "base") base_resampled += s["frames_resampled"].get<std::int64_t>();
  const BuildSummary& sum = a.sum;
  json sources = a.sources;
  const json licences = record_licences(sources, data_dir);
  json m = {{"schema_version", kDatabaseSchemaVersion},
          {"kind", "pose-database"},
          {"dataset", spec.name},
          {"joints", joints},
          {"feature_layout", blocks},
          {"feature_version", kFeatureVersion},
          {"feature",
           "16 canonical joint positions (then velocities) relative to the root's ground-plane position, rotated "
           "about +y so the body faces +Z (datasets_tools/features.h)"},
          {"rate_hz", spec.rate_hz},
          {"units", {{"positions", "m"}, {"velocities", "m/s"}, {"time", "s"}, {"up", "+y"}}},
          {"options", spec.to_json()},
          {"options_hash", spec.hash()},
          {"resampling", "slerp of local joint rotations, lerp of local translations, then forward kinematics"},
          {"frames_columns", {"clip index into sources", "nearest source frame in that file"}},
          {"data_dir", data_dir},
          {"sources", sources},
          {"licences", licences},
          {"inputs", in.inputs},
          {"skipped", a.skipped},
          {"keyframes",
           {{"tau", spec.keyframe_tau}, {"kept", sum.base_rows}, {"total_base_resampled", base_resampled},
            {"max_error", sum.keyframe_max_error}}},
          {"stats",
           {{"clips_total", sum.clips_total}, {"clips_base", sum.clips_base}, {"clips_heldout", sum.clips_heldout},
            {"clips_skipped", sum.clips_skipped}, {"source_frames", sum.source_frames},
            {"resampled_frames", sum.resampled_frames}}}};
  if (a.normalisation) {
    m["feature_kind"] = "motion-matching";
    m["feature"] = "motion-matching features (Holden's blocks: feet positions and velocities, hip velocity, the "
                   "root's trajectory and facing 1/3, 2/3 and 1 s ahead), in the body-aligned frame, each block "
                   "normalised over the base and weighted (datasets_tools/motion_matching.h)";
    m["normalisation"] = a.normalisation->to_json();
    m["units"] = {{"features", "normalised (block standard deviations x weight)"}, {"time", "s"}, {"up", "+y"}};
  }
  return m;
}

// A base whose rows are all the same (zero variance in every feature) cannot rank anything: every
// query would tie with every row. It comes from a scale that rounds the features to one value, or from
// clips that never move; refused before anything is written.
void check_variance(const Array2D<float>& features, const DatabaseSpec& spec) {
  if (features.rows < 2) return;
  for (std::int64_t i = 1; i < features.rows; ++i)
    if (std::memcmp(features.row(i), features.row(0), sizeof(float) * std::size_t(features.cols)) != 0) return;
  throw DataError("database '" + spec.name + "': all " + std::to_string(features.rows) +
                  " feature rows are identical (zero variance): nothing to search. Check the scale (a joint map's "
                  "units_m, --position-weight) and that the clips move");
}

}  // namespace

// Reads like the build: check, collect, read, split, keyframes, assemble, query sets, manifest, write.
BuildSummary build_database(const DatabaseSpec& spec, const std::string& data_dir, const std::string& out_path,
                            const ExactKnn& exact_knn, const Progress& progress) {
  const Stopwatch clock;
  check_spec(spec);
  if (!exact_knn) throw DataError("build_database: no exact k-NN function given for the ground truth");
  remove_killed_builds(out_path, progress);
  const std::string root = source_root(spec, data_dir);
  Inputs in = collect_inputs(spec, root, progress);
  report_start(spec, root, in, progress);
  std::vector<ClipResult> results = read_clips(in, spec, clock, progress);
  const Holdout is_heldout = choose_heldout(results, spec);
  keep_keyframes(results, spec, is_heldout);
  Assembly a = assemble(in, results, is_heldout, spec.dim());
  a.sum.path = out_path;
  check_rows(a, spec, is_heldout);
  if (spec.motion_matching()) normalise_rows(a, spec);
  check_variance(a.db.features, spec);
  add_query_sets(a, spec, exact_knn, progress);
  a.db.manifest = make_manifest(spec, root, in, a);
  if (in.joint_map)
    a.db.manifest["joint_map"] = {{"path", fs::absolute(in.joint_map->path).lexically_normal().string()},
                                  {"sha256", in.joint_map->sha256}, {"map", in.joint_map->content}};
  a.db.manifest["build_seconds"] = clock.seconds();
  write_database(out_path, a.db);
  a.sum.seconds = clock.seconds();
  if (progress)
    progress(fmt("wrote %.0f x %.0f rows in %.1f s", double(a.sum.base_rows), a.sum.dim, a.sum.seconds) + " to " +
             out_path + (a.sum.clips_skipped ? " (" + std::to_string(a.sum.clips_skipped) + " clips skipped)" : ""));
  return a.sum;
}

namespace {

// "" when the folder at `path` is a complete database of `spec` whose sources are unchanged, else why not.
std::string database_up_to_date(const DatabaseSpec& spec, const std::string& data_dir, const std::string& path) {
  const fs::path dir(path);
  std::string why = "missing";
  if (fs::exists(dir / "manifest.json") && fs::exists(dir / "features.npy")) {
    try {
      const json m = read_json(dir / "manifest.json");
      why.clear();
      if (m.value("schema_version", 0) != kDatabaseSchemaVersion || m.value("options_hash", "") != spec.hash())
        why = "built with other options";
      for (const auto& e : m.at("inputs")) {
        if (!why.empty()) break;
        const fs::path f = fs::path(source_root(spec, data_dir)) / e.at("path").get<std::string>();
        if (!fs::exists(f)) { why = "source " + f.string() + " is gone"; break; }
        if (fs::file_size(f) == e.at("bytes").get<std::uintmax_t>() && mtime_ns(f) == e.at("mtime_ns").get<std::int64_t>())
          continue;
        if (sha256_file(f.string()) != e.at("sha256").get<std::string>()) why = "source " + f.string() + " changed";
      }
    } catch (const std::exception& e) {
      why = std::string("unreadable manifest (") + e.what() + ")";
    }
  }
  return why;
}

}  // namespace

std::string ensure_database(const DatabaseSpec& spec, const std::string& data_dir, const ExactKnn& exact_knn,
                            const Progress& progress) {
  check_spec(spec);  // the name makes the paths below: checked before any of them is touched
  const std::string path = database_cache_path(spec);
  const fs::path dir(path);
  const std::string why = database_up_to_date(spec, data_dir, path);
  if (why.empty()) return path;
  // One builder per cache entry: a second process waits here, then finds the entry complete and uses
  // it. flock is released when its holder dies, so a killed build never blocks the next one.
  fs::create_directories(dir.parent_path());
  const std::string lock_path = path + ".lock";
  const int lock = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (lock >= 0 && ::flock(lock, LOCK_EX | LOCK_NB) != 0) {
    if (progress) progress("database " + path + ": another process is building it; waiting");
    ::flock(lock, LOCK_EX);
  }
  struct Unlock {
    int fd;
    ~Unlock() { if (fd >= 0) ::close(fd); }
  } unlock{lock};
  if (lock >= 0 && database_up_to_date(spec, data_dir, path).empty()) {
    if (progress) progress("database " + path + ": built meanwhile by another process; using it");
    return path;
  }
  if (progress) progress("database " + path + ": " + why + "; building");
  build_database(spec, data_dir, path, exact_knn, progress);
  return path;
}

}  // namespace posebench::data
