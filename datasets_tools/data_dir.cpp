#include "datasets_tools/data_dir.h"

#include <cstdlib>
#include <filesystem>

namespace posebench::data {
namespace fs = std::filesystem;

namespace {
std::string default_data_dir() {
#ifdef POSEBENCH_SOURCE_DIR
  return (fs::path(POSEBENCH_SOURCE_DIR) / ".." / "shared" / "mocap").lexically_normal().string();
#else
  return "../shared/mocap";
#endif
}
}  // namespace

std::string resolve_data_dir(const std::string& flag) {
  const std::string where =
      " (the data is real motion capture: CMU Graphics Lab mocap, DeepMimic humanoid3d clips, Bandai Namco "
      "Research Motiondataset-2; see the README's Data section for sources and licences)";
  if (!flag.empty()) {
    if (!fs::is_directory(flag)) throw MissingDataError("data directory given with --data does not exist: " + flag + where);
    return fs::absolute(flag).lexically_normal().string();
  }
  if (const char* env = std::getenv("POSEBENCH_DATA"); env && *env) {
    if (!fs::is_directory(env))
      throw MissingDataError(std::string("data directory from $POSEBENCH_DATA does not exist: ") + env + where);
    return fs::absolute(env).lexically_normal().string();
  }
  const std::string def = default_data_dir();
  if (!fs::is_directory(def))
    throw MissingDataError("no data directory: --data not given, $POSEBENCH_DATA not set, and the default " + def +
                           " does not exist" + where);
  return def;
}

std::string cache_dir() {
  if (const char* env = std::getenv("POSEBENCH_CACHE"); env && *env) return fs::absolute(env).lexically_normal().string();
  const char* home = std::getenv("HOME");
  return (fs::path(home && *home ? home : "/tmp") / ".cache" / "posebench").string();
}

const std::vector<DatasetInfo>& dataset_catalogue() {
  static const std::vector<DatasetInfo> catalogue = {
      {"cmu", {"cmu"},
       "CMU Graphics Lab mocap, subjects 01-16 and 131: walk, uneven ground, run, jump, climb, hop (63 BVH clips)",
       "CMU Graphics Lab Motion Capture Database (mocap.cs.cmu.edu), cgspeed BVH conversions",
       "CMU terms: free to use, do not resell the data itself"},
      {"deepmimic", {"deepmimic"},
       "DeepMimic humanoid3d motions incl. getup face-down/face-up, crawl, roll, kicks; long/ and sie/ clips",
       "the xbpeng/DeepMimic repository (data/motions, data/characters, data/controllers)",
       "MIT (sie/: CC BY-NC 4.0)"},
      {"bandai", {"bandai_namco_2.tar.xz"},
       "Bandai Namco Research Motiondataset-2: 2,902 BVH clips of locomotion and gestures in several styles",
       "the BandaiNamcoResearchInc/Bandai-Namco-Research-Motiondataset repository (dataset 2)",
       "CC BY-NC 4.0, attribution required"},
      {"misc", {"misc/Boxing_Toes.bvh"}, "one boxing clip, includes being hit and going down",
       "unknown (origin undocumented)", "unknown"},
      {"tiny", {"tiny"}, "small copies for unit tests: CMU run/jump/walk, Bandai walk/run, DeepMimic walk + getup",
       "copies of the cmu, bandai and deepmimic sources above", "per subfolder (as the sources)"},
  };
  return catalogue;
}

const DatasetInfo& dataset_info(const std::string& name) {
  std::string valid;
  for (const auto& d : dataset_catalogue()) {
    if (d.name == name) return d;
    valid += (valid.empty() ? "" : ", ") + d.name;
  }
  throw DataError("unknown dataset '" + name + "' (known: " + valid + ")");
}

std::string require_dataset_path(const std::string& data_dir, const std::string& name, const std::string& relative) {
  const DatasetInfo& d = dataset_info(name);
  const fs::path p = fs::path(data_dir) / relative;
  if (!fs::exists(p))
    throw MissingDataError("dataset '" + name + "' not found: tried " + p.string() + "; it comes from " + d.source +
                           " (licence: " + d.licence + "); point --data or $POSEBENCH_DATA at a folder holding " +
                           relative);
  return p.string();
}

std::string why_not_a_file(const std::string& path) {
  const fs::path p(path);
  std::error_code ec;
  const fs::file_status st = fs::status(p, ec);  // follows symlinks
  if (!ec && fs::is_regular_file(st)) return "";
  if (!ec && fs::is_directory(st)) return "a folder, not a file";
  if (!ec) return "not a regular file";
  std::error_code lec;
  if (fs::is_symlink(fs::symlink_status(p, lec))) {
    if (ec == std::errc::too_many_symbolic_link_levels) return "symlink loop";
    std::error_code rec;
    const fs::path target = fs::read_symlink(p, rec);
    if (ec == std::errc::no_such_file_or_directory)
      return "dangling symlink (target '" + target.string() + "' missing)";
  }
  return "cannot read: " + ec.message();
}

const std::vector<std::string>& database_names() {
  static const std::vector<std::string> names = {"cmu",          "deepmimic",   "bandai",        "tiny", "all",
                                                 "ragdoll-cmu",  "ragdoll-bandai", "ragdoll-all", "ragdoll-tiny"};
  return names;
}

}  // namespace posebench::data
