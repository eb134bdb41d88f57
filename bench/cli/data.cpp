// `posebench data list` and `posebench data build NAME ...`: what mocap is there, and turning it into
// pose databases (datasets_tools/database.h describes the folder format).
#include <cctype>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "bench/cli/command.h"
#include "datasets_tools/data_dir.h"
#include "datasets_tools/database.h"
#include "search/brute.h"

namespace fs = std::filesystem;
using namespace posebench;

namespace {

struct Counts {
  int clips = 0;
  long long frames = 0;
  std::uintmax_t bytes = 0;
};

// Frames of a BVH: its data rows (non-blank lines after "Frame Time:"), which is what the reader uses
// even when the "Frames:" header disagrees (misc/Boxing_Toes.bvh says 3,069 and has 3,070 rows).
long long bvh_frames(const fs::path& p) {
  std::ifstream in(p);
  std::string line;
  bool motion = false;
  long long n = 0;
  while (std::getline(in, line)) {
    if (!motion) {
      motion = line.find("Frame Time:") != std::string::npos;
      continue;
    }
    if (line.find_first_not_of(" \t\r") != std::string::npos) ++n;
  }
  return n;
}

// DeepMimic motion files hold one frame per line: "[dt, ...]," lines.
long long deepmimic_frames(const fs::path& p) {
  std::ifstream in(p);
  std::string line;
  long long n = 0;
  while (std::getline(in, line)) {
    std::size_t i = line.find_first_not_of(" \t");
    if (i == std::string::npos || line[i] != '[') continue;
    i = line.find_first_not_of(" \t", i + 1);
    if (i != std::string::npos && (std::isdigit(static_cast<unsigned char>(line[i])) || line[i] == '-' || line[i] == '.')) ++n;
  }
  return n;
}

// As the build reads them (database.cpp): .bvh in any case.
bool is_bvh(const fs::path& p) {
  std::string e = p.extension().string();
  for (char& c : e) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return e == ".bvh";
}

Counts scan_folder(const fs::path& dir) {
  Counts c;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (!e.is_regular_file()) continue;
    c.bytes += e.file_size();
    const std::string name = e.path().filename().string();
    if (is_bvh(e.path())) {
      ++c.clips;
      c.frames += bvh_frames(e.path());
    } else if (e.path().extension() == ".txt" && name.find("humanoid3d_") != std::string::npos &&
               name.rfind("character_", 0) != 0 && name.find("_ctrl") == std::string::npos) {
      ++c.clips;
      c.frames += deepmimic_frames(e.path());
    }
  }
  return c;
}

std::uintmax_t folder_bytes(const fs::path& dir) {
  std::uintmax_t b = 0;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) b += e.file_size();
  return b;
}

std::string mb(std::uintmax_t bytes) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f MB", bytes / 1e6);
  return buf;
}

// Databases built with --out are listed here (one absolute path a line) so `data list` can show them;
// a convenience index, not a record: paths that are gone are left out when listed.
std::string elsewhere_list() { return (fs::path(data::cache_dir()) / "databases-built-with-out.txt").string(); }

std::vector<std::string> databases_built_elsewhere() {
  std::vector<std::string> out;
  std::ifstream in(elsewhere_list());
  std::string line;
  while (std::getline(in, line))
    if (!line.empty() && fs::exists(fs::path(line) / "manifest.json") &&
        std::find(out.begin(), out.end(), line) == out.end())
      out.push_back(line);
  return out;
}

void remember_built_elsewhere(const std::string& path) {
  const std::string abs = fs::absolute(path).lexically_normal().string();
  std::vector<std::string> all = databases_built_elsewhere();
  if (std::find(all.begin(), all.end(), abs) != all.end()) return;
  all.push_back(abs);
  std::error_code ec;
  fs::create_directories(data::cache_dir(), ec);
  const std::string tmp = elsewhere_list() + ".tmp-" + std::to_string(::getpid());
  {
    std::ofstream out(tmp);
    for (const auto& p : all) out << p << "\n";
    if (!out) return;  // best effort: the database itself is built
  }
  fs::rename(tmp, elsewhere_list(), ec);
}

// One database's facts from its manifest; "error" holds why when the manifest cannot be read.
nlohmann::json database_entry(const fs::path& p, const std::string& label) {
  nlohmann::json e = {{"label", label}, {"path", fs::absolute(p).lexically_normal().string()}};
  try {
    std::ifstream in(p / "manifest.json");
    const auto m = nlohmann::json::parse(in);
    const auto& o = m.at("options");
    e["n"] = m.at("n").get<long long>();
    e["dim"] = m.at("dim").get<long long>();
    e["rate_hz"] = m.value("rate_hz", 0.0);
    e["velocity_weight"] = o.value("velocity_weight", 0.0);
    e["keyframe_tau"] = o.value("keyframe_tau", 0.0);
    e["bytes"] = folder_bytes(p);
    e["clips"] = m.value("sources", nlohmann::json::array()).size();
    e["skipped"] = m.value("skipped", nlohmann::json::array()).size();
    if (o.contains("source_dir")) {
      e["source_dir"] = o.at("source_dir").get<std::string>();
      if (m.contains("joint_map")) e["joint_map"] = m.at("joint_map").at("path").get<std::string>();
    } else if (m.contains("source_format")) {
      e["source_format"] = m.at("source_format").get<std::string>();
      e["source_file"] = m.value("source_file", "");
    }
  } catch (const std::exception& ex) {
    e["error"] = std::string("unreadable manifest: ") + ex.what();
  }
  return e;
}

// One line per database: name, size, rate, options, and where its clips came from.
void print_database(const nlohmann::json& e) {
  const std::string label = e["label"].get<std::string>();
  if (e.contains("error")) {
    std::printf("  %-28s %s\n", label.c_str(), e["error"].get<std::string>().c_str());
    return;
  }
  std::string from;
  if (e.contains("source_dir"))
    from = "  from " + e["source_dir"].get<std::string>() +
           (e.contains("joint_map") ? " with joint map " + e["joint_map"].get<std::string>() : " (built-in families)");
  else if (e.contains("source_format"))
    from = "  imported from " + e["source_format"].get<std::string>() + " " + e["source_file"].get<std::string>();
  std::printf("  %-28s n=%-8lld d=%-3lld %4.0f Hz vel=%g tau=%g %9s  (%d clips, %d skipped)%s\n", label.c_str(),
              e["n"].get<long long>(), e["dim"].get<long long>(), e["rate_hz"].get<double>(),
              e["velocity_weight"].get<double>(), e["keyframe_tau"].get<double>(),
              mb(e["bytes"].get<std::uintmax_t>()).c_str(), e["clips"].get<int>(), e["skipped"].get<int>(), from.c_str());
}

// Everything `data list` shows, gathered once; the text and --json forms both print this.
nlohmann::json collect_listing() {
  const std::string data_dir = data::resolve_data_dir(cli::global_options().data_dir);
  nlohmann::json datasets = nlohmann::json::array();
  for (const auto& d : data::dataset_catalogue()) {
    const fs::path p = fs::path(data_dir) / d.paths.front();
    nlohmann::json e = {{"name", d.name}, {"path", p.string()}, {"status", "missing"}, {"clips", nullptr},
                        {"frames", nullptr}, {"bytes", nullptr}, {"description", d.description},
                        {"source", d.source}, {"licence", d.licence}};
    if (fs::exists(p)) {
      e["status"] = "found";
      if (fs::is_directory(p)) {
        const Counts c = scan_folder(p);
        e["clips"] = c.clips;
        e["frames"] = c.frames;
        e["bytes"] = c.bytes;
      } else if (is_bvh(p)) {
        e["clips"] = 1;
        e["frames"] = bvh_frames(p);
        e["bytes"] = fs::file_size(p);
      } else {  // the Bandai archive: count what the one-time unpack in the cache holds
        e["bytes"] = fs::file_size(p);
        e["compressed"] = true;
        const fs::path unpacked = fs::path(data::cache_dir()) / "bandai_namco_2";
        if (fs::exists(unpacked / ".unpacked.json")) {
          const Counts c = scan_folder(unpacked);
          e["clips"] = c.clips;
          e["frames"] = c.frames;
          e["status"] = "unpacked";
        } else {
          e["status"] = "packed";  // unpacked on the first `data build bandai`
        }
      }
    }
    datasets.push_back(std::move(e));
  }
  const fs::path db_dir = fs::path(data::cache_dir()) / "db";
  nlohmann::json cached = nlohmann::json::array(), elsewhere = nlohmann::json::array();
  if (fs::is_directory(db_dir)) {
    std::vector<fs::path> dirs;
    for (const auto& e : fs::directory_iterator(db_dir))
      if (e.is_directory() && fs::exists(e.path() / "manifest.json")) dirs.push_back(e.path());
    std::sort(dirs.begin(), dirs.end());
    for (const auto& p : dirs) cached.push_back(database_entry(p, p.filename().string()));
  }
  for (const auto& p : databases_built_elsewhere()) elsewhere.push_back(database_entry(p, p));
  return {{"data_directory", data_dir}, {"datasets", datasets}, {"cache_databases_dir", db_dir.string()},
          {"databases", cached}, {"databases_built_with_out", elsewhere},
          {"built_with_out_list", elsewhere_list()}};
}

std::string or_dash(const nlohmann::json& v) { return v.is_null() ? "-" : v.dump(); }

void list_command(bool json) {
  const nlohmann::json l = collect_listing();
  if (json) {
    std::printf("%s\n", l.dump(2).c_str());
    return;
  }
  std::printf("data directory: %s\n\n", l["data_directory"].get<std::string>().c_str());
  std::printf("%-10s %-8s %6s %9s %13s  %s\n", "dataset", "status", "clips", "frames", "size", "source / licence");
  for (const auto& d : l["datasets"]) {
    std::string size = "-";
    if (!d["bytes"].is_null()) size = mb(d["bytes"].get<std::uintmax_t>()) + (d.value("compressed", false) ? " xz" : "");
    std::printf("%-10s %-8s %6s %9s %13s  %s; %s\n", d["name"].get<std::string>().c_str(),
                d["status"].get<std::string>().c_str(), or_dash(d["clips"]).c_str(), or_dash(d["frames"]).c_str(),
                size.c_str(), d["source"].get<std::string>().c_str(), d["licence"].get<std::string>().c_str());
  }
  std::printf("\nbuilt databases in %s:\n", l["cache_databases_dir"].get<std::string>().c_str());
  int found = 0;
  for (const auto& e : l["databases"]) {
    print_database(e);
    found += e.contains("error") ? 0 : 1;
  }
  if (!found) std::printf("  (none yet: `posebench data build tiny`)\n");
  if (!l["databases_built_with_out"].empty()) {
    std::printf("\nbuilt with --out (listed in %s):\n", l["built_with_out_list"].get<std::string>().c_str());
    for (const auto& e : l["databases_built_with_out"]) print_database(e);
  }
}

struct BuildArgs {
  std::string name;
  std::string from;
  std::string joint_map;
  std::string out;
  bool force = false;
  std::vector<std::string> mm_weights;  // --mm-weight BLOCK=W
  data::DatabaseSpec spec;
};

void build_command(const BuildArgs& a) {
  data::DatabaseSpec spec = a.spec;
  spec.name = a.name;
  for (const auto& w : a.mm_weights) {
    const auto eq = w.find('=');
    double v = 0;
    try {
      if (eq == std::string::npos) throw std::invalid_argument("");
      std::size_t used = 0;
      v = std::stod(w.substr(eq + 1), &used);
      if (used != w.size() - eq - 1) throw std::invalid_argument("");
    } catch (const std::exception&) {
      throw cli::UsageError("--mm-weight '" + w + "': expected BLOCK=WEIGHT, e.g. trajectory_directions=1.5");
    }
    spec.mm_weights[w.substr(0, eq)] = v;
  }
  if (!a.from.empty()) spec.source_dir = fs::absolute(a.from).lexically_normal().string();
  if (!a.joint_map.empty()) spec.joint_map = fs::absolute(a.joint_map).lexically_normal().string();
  // Your own mocap needs no data directory.
  const std::string data_dir = a.from.empty() ? data::resolve_data_dir(cli::global_options().data_dir) : std::string();
  const bool quiet = cli::global_options().quiet;
  data::Progress progress = nullptr;
  if (!quiet) progress = [](const std::string& line) { std::fprintf(stderr, "[data] %s\n", line.c_str()); };
  const auto t0 = std::chrono::steady_clock::now();
  std::string path;
  if (!a.out.empty()) {
    data::build_database(spec, data_dir, a.out, search::exact_knn, progress);
    path = a.out;
    remember_built_elsewhere(a.out);
  } else if (a.force) {
    path = data::database_cache_path(spec);
    data::build_database(spec, data_dir, path, search::exact_knn, progress);
  } else {
    path = data::ensure_database(spec, data_dir, search::exact_knn, progress);
  }
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const data::PoseDatabase db = data::load_database(path, false);
  const auto& m = db.manifest;
  const auto& st = m.at("stats");
  std::printf("%s: %lld rows x %lld (rate %g Hz) from %d clips (%d base, %d heldout, %d skipped); %lld source frames, "
              "%lld resampled; keyframes tau=%g kept %lld of %lld, max error %.4g; %.2f s\n",
              path.c_str(), static_cast<long long>(db.size()), static_cast<long long>(db.dim()), m.at("rate_hz").get<double>(),
              st.at("clips_total").get<int>(), st.at("clips_base").get<int>(), st.at("clips_heldout").get<int>(),
              st.at("clips_skipped").get<int>(), st.at("source_frames").get<long long>(),
              st.at("resampled_frames").get<long long>(), m.at("keyframes").at("tau").get<double>(),
              m.at("keyframes").at("kept").get<long long>(), m.at("keyframes").at("total_base_resampled").get<long long>(),
              m.at("keyframes").at("max_error").get<double>(), s);
  for (const auto& k : m.at("skipped"))
    std::printf("  skipped %s: %s\n", k.at("path").get<std::string>().c_str(), k.at("error").get<std::string>().c_str());
}

}  // namespace

POSEBENCH_REGISTER_COMMAND(10, [](CLI::App& app) {
  CLI::App* data_cmd = &posebench::cli::data_command(app);

  auto* list = data_cmd->add_subcommand(
      "list", "datasets found in the data directory (clips, frames, size, source, licence) and databases built in the cache");
  auto list_json = std::make_shared<bool>(false);
  list->add_flag("--json", *list_json, "print the listing as one JSON document (datasets, databases)");
  list->callback([list_json] { list_command(*list_json); });

  auto args = std::make_shared<BuildArgs>();
  std::string names;
  for (const auto& n : data::database_names()) names += (names.empty() ? "" : ", ") + n;
  auto* build = data_cmd->add_subcommand(
      "build",
      "build a pose database from a built-in dataset or, with --from DIR [--joint-map MAP.json], from your own BVH "
      "files: parse every clip, map it to the 16 canonical joints, resample, compute features, "
      "keep keyframes, make the heldout/perturbed query sets with exact k=100 ground truth, write atomically.\n"
      "Without --out it goes to the cache ($POSEBENCH_CACHE or ~/.cache/posebench)/db/<name>-<options hash> and is "
      "only rebuilt when missing or a source changed (use --force to rebuild anyway).");
  build->add_option("name", args->name,
                    "database: " + names + " (all = cmu + deepmimic + bandai); with --from, a name of your own")
      ->required();
  build->add_option("--from", args->from,
                    "your own mocap: every .bvh under this folder (recursively), mapped by a built-in skeleton family "
                    "or by --joint-map")
      ->check(CLI::ExistingDirectory);
  build->add_option("--joint-map", args->joint_map,
                    "with --from: JSON file (format posebench-joint-map/1: units_m, skip_frames, up_axis, joints) "
                    "naming the source joint of each of the 16 canonical joints (docs/data.md)")
      ->check(CLI::ExistingFile);
  build->add_option("--out", args->out, "write the database folder here instead of the cache");
  build->add_option("--rate", args->spec.rate_hz, "database frame rate in Hz; every clip is resampled to it")
      ->capture_default_str()->check(CLI::PositiveNumber);
  build->add_option("--velocities", args->spec.velocity_weight,
                    "weight of the joint-velocity block (m/s); 0 = positions only (d = 48), > 0 adds 48 columns")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  build->add_option("--position-weight", args->spec.position_weight, "weight of the joint-position block")
      ->capture_default_str()->check(CLI::PositiveNumber);
  build->add_option("--keyframes", args->spec.keyframe_tau,
                    "keyframe threshold tau (feature-space metres): keep a frame only when it moved more than tau from the "
                    "last kept one; 0 keeps every frame")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  build->add_option("--seed", args->spec.seed, "seed of the query sets and of which clips are held out")->capture_default_str();
  build->add_option("--perturb-sigma", args->spec.perturb_sigma, "noise of the perturbed query set, metres per coordinate")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  build->add_option("--holdout", args->spec.holdout_every, "hold out one clip in this many (0: no heldout set)")
      ->capture_default_str();
  build->add_option("--heldout-queries", args->spec.heldout_queries, "at most this many heldout queries")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  build->add_option("--perturbed-queries", args->spec.perturbed_queries, "number of perturbed queries")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  build->add_option("--features", args->spec.feature_kind,
                    "pose: the 16 root-aligned joint positions (d = 48); motion-matching: Holden's 27 columns (feet "
                    "positions and velocities, hip velocity, trajectory 1/3, 2/3, 1 s ahead), each block normalised "
                    "over the base and weighted (docs/data.md)")
      ->capture_default_str()
      ->check(CLI::IsMember({"pose", "motion-matching"}));
  build->add_option("--mm-weight", args->mm_weights,
                    "with --features motion-matching: a block's weight (repeatable), e.g. foot_positions=0.75; blocks: "
                    "foot_positions, foot_velocities, hip_velocity, trajectory_positions, trajectory_directions")
      ->type_name("BLOCK=W");
  build->add_flag("--with-misc", args->spec.with_misc,
                  "ragdoll databases: also misc/Boxing_Toes.bvh (boxing, being hit and going down; origin undocumented)");
  build->add_flag("--force", args->force, "rebuild even if an up-to-date database is in the cache");
  build->callback([args] { build_command(*args); });
});
