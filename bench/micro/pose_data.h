// The real pose database the micro-benchmarks run on, loaded once per process.
//
// Which database: $POSEBENCH_MICRO_DB, either a database folder (holding manifest.json) or NAME@RATE
// (e.g. "cmu@120", "bandai@30"); default "cmu@120". A NAME@RATE database is taken from the cache only
// if it is already built there (`posebench data build NAME --rate RATE`): a micro-benchmark run never
// starts a database build. Without a database every benchmark skips with a message saying how to get
// one; no synthetic figures are ever reported.
// Threads: pose_data() is initialised once (function-local static); the result is immutable.
#pragma once

#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>

#include "datasets_tools/database.h"

namespace posebench::micro {

struct PoseData {
  std::unique_ptr<data::PoseDatabase> db;  ///< null when unavailable
  std::string label;                       ///< "cmu@120 (/path)" or the reason it is missing
  const data::QuerySet* heldout = nullptr;
};

inline const PoseData& pose_data() {
  static const PoseData loaded = [] {
    PoseData out;
    const char* env = std::getenv("POSEBENCH_MICRO_DB");
    const std::string want = env && *env ? env : "cmu@120";
    try {
      std::string path;
      namespace fs = std::filesystem;
      if (fs::exists(fs::path(want) / "manifest.json")) {
        path = want;
      } else {
        data::DatabaseSpec spec;
        const auto at = want.find('@');
        spec.name = want.substr(0, at);
        if (at != std::string::npos) spec.rate_hz = std::stod(want.substr(at + 1));
        path = data::database_cache_path(spec);
        if (!fs::exists(fs::path(path) / "manifest.json")) {
          out.label = "no pose database '" + want + "' at " + path + ": run `posebench data build " + spec.name +
                      " --rate " + std::to_string(static_cast<int>(spec.rate_hz)) +
                      "` or set POSEBENCH_MICRO_DB to a database folder";
          return out;
        }
      }
      out.db = std::make_unique<data::PoseDatabase>(data::load_database(path));
      out.heldout = &out.db->query_set("heldout");
      out.label = want + " (" + path + ")";
    } catch (const std::exception& e) {
      out.db.reset();
      out.heldout = nullptr;
      out.label = "cannot load pose database '" + want + "': " + e.what();
    }
    return out;
  }();
  return loaded;
}

}  // namespace posebench::micro
