// Where the mocap data and the cache live, and the dataset catalogue.
//
// Data directory, first that applies: the --data flag, $POSEBENCH_DATA, POSEBENCH_SOURCE_DIR/../shared/mocap
// (the layout of /work/shared/mocap; see its README). Read-only: nothing is ever written there.
// Cache directory: $POSEBENCH_CACHE, else ~/.cache/posebench (never inside the repository). It holds
// the unpacked Bandai Namco archive (bandai_namco_2/) and built databases (db/<name>-<options hash>/).
// Threads: pure lookups (getenv, stat); safe from any thread.
#pragma once

#include <string>
#include <vector>

#include "datasets_tools/errors.h"

namespace posebench::data {

/// Resolves the data directory (see above). `flag` is the --data value ("" when not given).
/// Throws MissingDataError naming every place tried when none exists.
std::string resolve_data_dir(const std::string& flag = "");

/// $POSEBENCH_CACHE or ~/.cache/posebench (not created here).
std::string cache_dir();

/// One entry of the catalogue of source datasets (not of databases: "all" mixes three of these).
struct DatasetInfo {
  std::string name;                ///< "cmu", "deepmimic", "bandai", "tiny", "misc"
  std::vector<std::string> paths;  ///< relative to the data directory (folders or the archive)
  std::string description;
  std::string source;              ///< public origin, for "where the data comes from"
  std::string licence;
};

/// The source datasets this project knows.
const std::vector<DatasetInfo>& dataset_catalogue();
/// Throws DataError listing the valid names.
const DatasetInfo& dataset_info(const std::string& name);

/// Absolute path of `relative` (one of dataset `name`'s paths) in `data_dir`; throws MissingDataError
/// naming the dataset, the path tried, and its public source and licence when it does not exist.
std::string require_dataset_path(const std::string& data_dir, const std::string& name,
                                 const std::string& relative);

/// Why the directory entry `path` cannot be read as a source file: "" for a regular file (or a symlink
/// to one), else "a folder, not a file", "dangling symlink (target '...' missing)", "symlink loop",
/// "not a regular file" or the system's message. Never throws: discovery reports such paths and goes on.
std::string why_not_a_file(const std::string& path);

/// Database names accepted by `posebench data build`: cmu, deepmimic, bandai, tiny, all.
const std::vector<std::string>& database_names();

}  // namespace posebench::data
