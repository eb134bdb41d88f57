// Reads an ann-benchmarks HDF5 file (train n × d, test m × d, neighbors m × K, distances m × K, and the
// distance attribute) for `posebench data import` (import.cpp) and its fuzz target (tests/fuzz).
// Checked before anything is returned, every error naming the file (and the dataset and row):
//   - distance = "euclidean" (posebench measures Euclidean distance);
//   - each shape before it is allocated: dimensions within 2^31 - 1, the bytes within
//     limits::kMaxImportBytes and within what the file stores (docs/limits.md);
//   - shapes agree, train and test are not empty, values are finite, ids lie in [-1, n) with -1 only as
//     +inf padding at a row's end, distances ascend, and for the first queries every listed distance
//     equals the recomputed Euclidean distance to the listed train row (squared distances or shifted
//     ids are refused rather than scored wrongly).
// Errors: std::runtime_error (H5Error for what HDF5 itself refuses), naming the file.
// Threads: HDF5 is used from one thread at a time (the library build is not thread-safe).
#pragma once

#include <cstdint>
#include <string>

#include <nlohmann/json.hpp>

#include "datasets_tools/npy.h"

namespace posebench::cli {

/// The four datasets of an ann-benchmarks file, as float32 / int64, and its known attributes.
struct AnnFile {
  data::Array2D<float> train, test, dists;
  data::Array2D<std::int64_t> ids;
  nlohmann::json attrs = nlohmann::json::object();
};

/// Reads and checks `path` (see the top of this file).
AnnFile read_ann_file(const std::string& path);

}  // namespace posebench::cli
