// RAII and error helpers over the HDF5 C API for the ann-benchmarks export and import
// (bench/cli/export.cpp, bench/cli/import.cpp). Every failure throws H5Error with a message naming the
// operation and the file; HDF5's own stack dumps are turned off by the callers (H5Eset_auto2).
// Threads: HDF5 is used from the main thread only.
#pragma once

#include <hdf5.h>

#include <stdexcept>
#include <string>

namespace posebench::cli {

class H5Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Owns one HDF5 identifier; closes it with the matching H5?close.
struct H5Id {
  hid_t id = -1;
  herr_t (*close)(hid_t) = nullptr;
  H5Id(hid_t i, herr_t (*c)(hid_t), const std::string& what) : id(i), close(c) {
    if (id < 0) throw H5Error("HDF5: cannot " + what);
  }
  H5Id(const H5Id&) = delete;
  H5Id& operator=(const H5Id&) = delete;
  ~H5Id() {
    if (id >= 0) close(id);
  }
};

inline void h5_check(herr_t status, const std::string& what) {
  if (status < 0) throw H5Error("HDF5: cannot " + what);
}

}  // namespace posebench::cli
