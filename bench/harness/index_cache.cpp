// Index cache: `"index_cache": DIR` in a config or `posebench run --index-cache DIR` (docs/harness.md,
// "Index cache"). A run whose method can be saved (Index::save, search/saved.h) writes its built index
// to DIR, keyed by the canonical build spec (every build parameter, seeds included) and the checksum of
// the base; the next run of the same (spec, base) loads it instead of building. The record says which
// happened (index_source "built" | "loaded") and keeps build_s for builds only, load_s for loads, so
// build-time columns never hold a load time.
// Trust: the file is never trusted blindly. Index::load checks its header (format version, spec, base
// shape and checksum, payload length and checksum) and each method's own structural checks; any failure
// is reported (stderr, the record's index_cache_note), the entry deleted and the index rebuilt.
// Beside each entry, <entry>.json keeps the build time measured when it was written (cached_build_s in
// loaded records, so load time stands against build time in one results folder) and the commit.
// A load that never returns (a crash inside a reader, or the time budget killing a load that hangs)
// cannot report anything, so each load is bracketed by a marker file <entry>.loading-<pid>: a later run
// that finds the marker of a process no longer alive drops the entry and rebuilds, instead of dying on
// the same file run after run.
// Concurrency: entries are written to a temporary and renamed (Index::save), so parallel shards writing
// the same entry leave one whole file; a killed writer's temporaries (the entry's and its sidecar's)
// are removed by the next run that uses the entry.
#include <cinttypes>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include <unistd.h>

#include "bench/harness/environment.h"
#include "bench/harness/results.h"
#include "bench/harness/run_steps.h"
#include "datasets_tools/data_dir.h"
#include "datasets_tools/durable.h"
#include "search/registry.h"
#include "search/saved.h"

namespace fs = std::filesystem;
using nlohmann::json;

namespace posebench::bench::detail {
namespace {

void remove_entry(const fs::path& file) {
  std::error_code ignored;
  fs::remove(file, ignored);
  fs::remove(file.string() + ".json", ignored);
}

std::int64_t file_size_or(const fs::path& file, std::int64_t fallback) {
  std::error_code ec;
  const auto n = fs::file_size(file, ec);
  return ec ? fallback : static_cast<std::int64_t>(n);
}

constexpr const char* kLoadingTag = ".loading-";

// Removes the loading markers of `file` left by processes no longer alive; returns how many there were.
int remove_dead_load_markers(const fs::path& file) {
  const std::string prefix = file.filename().string() + kLoadingTag;
  int dead = 0;
  std::error_code ec;
  for (fs::directory_iterator it(file.parent_path(), ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.compare(0, prefix.size(), prefix) != 0) continue;
    const std::string digits = name.substr(prefix.size());
    if (digits.empty() || digits.size() > 9 || digits.find_first_not_of("0123456789") != std::string::npos) continue;
    if (data::process_alive(static_cast<pid_t>(std::stol(digits)))) continue;
    std::error_code ignored;
    fs::remove(it->path(), ignored);
    ++dead;
  }
  return dead;
}

// Loads the cache entry into `out`, or says why not and removes it. Returns whether it loaded.
bool load_entry(const PlannedRun& r, const search::MatrixView& base, const fs::path& file, BuildMeasurement& out,
                const Say& say) {
  if (remove_dead_load_markers(file) > 0) {
    out.cache_note = "cached index not used, rebuilt: an earlier run died while loading " + file.string() +
                     " (a crash or the time budget); the entry was removed";
    say("index cache: " + out.cache_note);
    remove_entry(file);
    return false;
  }
  const fs::path marker = file.string() + kLoadingTag + std::to_string(::getpid());
  std::ofstream(marker).put('\n');
  struct RemoveMarker {
    const fs::path& p;
    ~RemoveMarker() {
      std::error_code ignored;
      fs::remove(p, ignored);
    }
  } remove_marker{marker};
  std::unique_ptr<search::Index> loaded;
  try {
    const std::string expected = search::make_index(r.method.canonical_build_spec())->spec();
    out.load_s = timed_with_memory([&] { loaded = search::Index::load(file.string(), base); }, out);
    if (loaded->spec() != expected)
      throw search::SearchError("saved index '" + file.string() + "' holds '" + loaded->spec() + "', not '" +
                                expected + "'");
  } catch (const std::exception& e) {
    out.cache_note = std::string("cached index not used, rebuilt: ") + e.what();
    say("index cache: " + out.cache_note);
    remove_entry(file);
    out.load_s = 0;
    return false;
  }
  out.index = std::move(loaded);
  out.loaded = true;
  out.build_s = NAN;
  out.file_bytes = file_size_or(file, -1);
  try {  // informative only: a missing or damaged sidecar leaves cached_build_s unknown
    const json meta = read_json(file.string() + ".json");
    if (meta.value("spec", "") == out.index->spec() && meta.contains("build_s") && meta["build_s"].is_number())
      out.cached_build_s = meta["build_s"].get<double>();
  } catch (const std::exception&) {
  }
  return true;
}

void save_entry(const search::MatrixView& base, const fs::path& file, BuildMeasurement& out, const Say& say) {
  try {
    fs::create_directories(file.parent_path());
    data::remove_stale_temporaries(file.parent_path(), file.filename().string());
    const auto t0 = Clock::now();
    out.index->save(file.string());
    out.save_s = seconds_since(t0);
    out.file_bytes = file_size_or(file, -1);
    const json env = environment_json();
    write_json_atomic(file.string() + ".json", {{"spec", out.index->spec()},
                                                {"build_s", out.build_s},
                                                {"n_base", base.rows},
                                                {"dim", base.cols},
                                                {"file_bytes", out.file_bytes},
                                                {"git_commit", env.value("git_commit", "")}});
    say("index cache: saved to " + file.string() + " in " + std::to_string(out.save_s).substr(0, 5) + " s");
  } catch (const std::exception& e) {
    out.cache_note = std::string("index not saved to the cache: ") + e.what();
    say("index cache: " + out.cache_note);
    out.save_s = NAN;
    out.file_bytes = -1;
  }
}

}  // namespace

std::string index_cache_folder(const std::string& setting) {
  static const std::string kCache = "{cache}";
  if (setting.rfind(kCache, 0) == 0) return data::cache_dir() + setting.substr(kCache.size());
  return setting;
}

fs::path index_cache_file(const std::string& folder, const PlannedRun& r, const search::MatrixView& base) {
  char sum[17];
  std::snprintf(sum, sizeof sum, "%016" PRIx64, search::base_checksum(base));
  return fs::path(folder) / (sanitize(r.method.canonical_build_spec()) + "-" + sum + ".pbi");
}

void obtain_index(const PlannedRun& r, const Config& c, const search::MatrixView& base, BuildMeasurement& out,
                  const Say& say) {
  const std::string folder = index_cache_folder(c.index_cache);
  if (folder.empty()) {
    build_index(r, base, out);
    return;
  }
  out.cache_file = index_cache_file(folder, r, base).string();
  const fs::path entry(out.cache_file);
  data::remove_stale_temporaries(entry.parent_path(), entry.filename().string());
  data::remove_stale_temporaries(entry.parent_path(), entry.filename().string() + ".json");  // the sidecar's
  if (fs::exists(out.cache_file)) {
    say("index cache: loading " + out.cache_file);
    if (load_entry(r, base, out.cache_file, out, say)) return;
  }
  build_index(r, base, out);
  if (out.index->saved_base().data == nullptr) {  // this method cannot be saved: nothing to cache
    out.cache_file.clear();
    return;
  }
  save_entry(base, out.cache_file, out, say);
}

}  // namespace posebench::bench::detail
