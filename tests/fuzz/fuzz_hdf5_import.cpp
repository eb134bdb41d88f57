// libFuzzer target: the ann-benchmarks HDF5 reader of `posebench data import` (bench/cli/ann_file.h):
// libhdf5 parses the file, our code checks shapes before allocating and the contents after reading.
// Each input is written to an in-memory file (memfd) that libhdf5 opens by path. libhdf5 itself is not
// instrumented, so coverage comes from our side; a crash whose stack is inside libhdf5 is that
// library's (report it, with its input), not the reader's.
// Seeds: small valid files (contiguous float32; chunked + deflate with integer train rows), written
// at start with libhdf5 (POSEBENCH_FUZZ_SEEDS, fuzz_common.h).
#include <hdf5.h>
#include <unistd.h>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <string>
#include <vector>

#include "bench/cli/ann_file.h"
#include "tests/fuzz/fuzz_common.h"

namespace {

// train: n points on a line (x = i + 1, y = 0: whole numbers, so integer storage holds them too); test: m queries at x = 0.1 q; neighbours by distance.
std::string ann_file(bool chunked) {
  const std::string path = std::filesystem::temp_directory_path() / ("posebench-fuzz-seed-" + std::to_string(getpid()) + ".hdf5");
  const int n = 6, m = 2, k = 3;
  std::vector<float> train, test, dists;
  std::vector<std::int32_t> ids;
  for (int i = 0; i < n; ++i) train.insert(train.end(), {i + 1.f, 0.f});
  for (int q = 0; q < m; ++q) {
    test.insert(test.end(), {0.1f * q, 0.f});
    for (int j = 0; j < k; ++j) {
      ids.push_back(j);
      dists.push_back(std::abs(j + 1.f - 0.1f * q));
    }
  }
  const hid_t f = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  auto put = [&](const char* name, hid_t mem, hid_t file_type, const void* data, hsize_t rows, hsize_t cols) {
    const hsize_t dims[2] = {rows, cols};
    const hid_t sp = H5Screate_simple(2, dims, nullptr);
    const hid_t pl = H5Pcreate(H5P_DATASET_CREATE);
    if (chunked) {
      H5Pset_chunk(pl, 2, dims);
      H5Pset_deflate(pl, 6);
    }
    const hid_t ds = H5Dcreate2(f, name, file_type, sp, H5P_DEFAULT, pl, H5P_DEFAULT);
    H5Dwrite(ds, mem, H5S_ALL, H5S_ALL, H5P_DEFAULT, data);
    H5Dclose(ds);
    H5Pclose(pl);
    H5Sclose(sp);
  };
  put("train", H5T_NATIVE_FLOAT, chunked ? H5T_STD_I32LE : H5T_IEEE_F32LE, train.data(), n, 2);
  put("test", H5T_NATIVE_FLOAT, H5T_IEEE_F32LE, test.data(), m, 2);
  put("neighbors", H5T_NATIVE_INT32, H5T_STD_I32LE, ids.data(), m, k);
  put("distances", H5T_NATIVE_FLOAT, H5T_IEEE_F32LE, dists.data(), m, k);
  const hid_t t = H5Tcopy(H5T_C_S1);
  H5Tset_size(t, H5T_VARIABLE);
  const hid_t sp = H5Screate(H5S_SCALAR);
  const hid_t at = H5Acreate2(f, "distance", t, sp, H5P_DEFAULT, H5P_DEFAULT);
  const char* v = "euclidean";
  H5Awrite(at, t, &v);
  H5Aclose(at);
  H5Sclose(sp);
  H5Tclose(t);
  H5Fclose(f);
  std::ifstream in(path, std::ios::binary);
  std::string bytes{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  std::filesystem::remove(path);
  return bytes;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  if (posebench::fuzz::seed_dir().empty()) return 0;
  posebench::fuzz::write_seed("contiguous.hdf5", ann_file(false));
  posebench::fuzz::write_seed("chunked-deflate.hdf5", ann_file(true));
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string path = posebench::fuzz::as_memory_file(data, size);
  posebench::fuzz::expect_only<std::runtime_error>([&] { posebench::cli::read_ann_file(path); });
  return 0;
}
