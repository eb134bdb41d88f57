// The ann-benchmarks HDF5 reader of `posebench data import` (ann_file.h).
#include "bench/cli/ann_file.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <new>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "bench/cli/hdf5.h"
#include "datasets_tools/limits.h"

namespace posebench::cli {
namespace {

namespace fs = std::filesystem;
namespace pd = posebench::data;

std::string shape_text(const hsize_t dims[2]) {
  return "(" + std::to_string(dims[0]) + ", " + std::to_string(dims[1]) + ")";
}

// Refuses a shape before anything is allocated for it: each dimension within the ids' int32 range, the
// product (in memory, `mem_size` bytes per value, and in the file) without overflow and under the cap,
// and no more than the file stores (an unwritten dataset or a hostile header claims terabytes in a few
// kilobytes; HDF5 would hand back fill values after we allocated them all).
void check_shape(hid_t set, hid_t file_type, const hsize_t dims[2], std::size_t mem_size, const std::string& name,
                 const std::string& path, std::uint64_t path_bytes) {
  namespace lim = pd::limits;
  const std::string what = path + ": dataset '" + name + "' has shape " + shape_text(dims);
  for (int i = 0; i < 2; ++i)
    if (dims[i] > static_cast<hsize_t>(lim::kMaxNpyDim))
      throw H5Error(what + ": dimension " + std::to_string(dims[i]) + " exceeds the limit of " +
                    std::to_string(lim::kMaxNpyDim));
  // Both dimensions are < 2^31, so their product (< 2^62) does not wrap; the byte counts are checked.
  const std::uint64_t count = std::uint64_t(dims[0]) * dims[1];
  const std::size_t file_size = H5Tget_size(file_type);
  const std::uint64_t widest = std::max<std::uint64_t>(mem_size, file_size);
  if (widest != 0 && count > lim::kMaxImportBytes / widest)
    throw H5Error(what + ": it needs more than the limit of " + std::to_string(lim::kMaxImportBytes) +
                  " bytes in memory (corrupt header, or a dataset too large to import)");
  const std::uint64_t file_bytes = count * file_size, stored = H5Dget_storage_size(set);
  // The storage size is what the dataset's header claims: a damaged header can claim more than the file.
  if (stored > path_bytes)
    throw H5Error(what + ": its header claims " + std::to_string(stored) + " bytes of storage, the file has " +
                  std::to_string(path_bytes) + " (corrupt or truncated file)");
  H5Id plist(H5Dget_create_plist(set), H5Pclose, "read the layout of '" + name + "' in " + path);
  const bool filtered = H5Pget_nfilters(plist.id) > 0;
  if (file_bytes > 0 && file_bytes / (filtered ? lim::kMaxFilterExpansion : 1) > stored)
    throw H5Error(what + " (" + std::to_string(file_bytes) + " bytes) but the file stores " + std::to_string(stored) +
                  " bytes of it (corrupt header, or a dataset that was never written)");
}

// Rows of dataset `name` (2-D) read into T through HDF5's type conversion; `classes` are the storage
// type classes accepted (a conversion HDF5 cannot do well, e.g. string to float, is refused by name).
template <class T>
pd::Array2D<T> read_2d(hid_t file, const std::string& name, hid_t mem_type, std::vector<H5T_class_t> classes,
                       const std::string& path, std::uint64_t path_bytes) {
  if (H5Lexists(file, name.c_str(), H5P_DEFAULT) <= 0)
    throw H5Error(path + ": no dataset '" + name + "' (an ann-benchmarks file has train, test, neighbors, distances)");
  H5Id set(H5Dopen2(file, name.c_str(), H5P_DEFAULT), H5Dclose, "open dataset '" + name + "' in " + path);
  H5Id type(H5Dget_type(set.id), H5Tclose, "read the type of '" + name + "' in " + path);
  const H5T_class_t cls = H5Tget_class(type.id);
  if (std::find(classes.begin(), classes.end(), cls) == classes.end())
    throw H5Error(path + ": dataset '" + name + "' has an unsupported element type (HDF5 class " + std::to_string(cls) +
                  "; expected " + (classes.front() == H5T_INTEGER ? "integers" : "numbers") + ")");
  H5Id space(H5Dget_space(set.id), H5Sclose, "read the shape of '" + name + "' in " + path);
  const int rank = H5Sget_simple_extent_ndims(space.id);
  if (rank != 2) throw H5Error(path + ": dataset '" + name + "' has " + std::to_string(rank) + " dimensions, expected 2");
  hsize_t dims[2] = {0, 0};
  H5Sget_simple_extent_dims(space.id, dims, nullptr);
  check_shape(set.id, type.id, dims, sizeof(T), name, path, path_bytes);
  pd::Array2D<T> out;
  try {
    out = pd::Array2D<T>(static_cast<std::int64_t>(dims[0]), static_cast<std::int64_t>(dims[1]));
  } catch (const std::bad_alloc&) {
    throw H5Error(path + ": dataset '" + name + "' of shape " + shape_text(dims) + ": cannot allocate " +
                  std::to_string(dims[0] * dims[1] * sizeof(T)) + " bytes to read it");
  }
  if (dims[0] * dims[1] > 0)
    h5_check(H5Dread(set.id, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data.data()), "read '" + name + "' of " + path);
  return out;
}

// A string attribute of the file (variable or fixed length), if present.
std::optional<std::string> string_attr(hid_t file, const std::string& name) {
  if (H5Aexists(file, name.c_str()) <= 0) return std::nullopt;
  H5Id attr(H5Aopen(file, name.c_str(), H5P_DEFAULT), H5Aclose, "open attribute '" + name + "'");
  H5Id type(H5Aget_type(attr.id), H5Tclose, "read the type of attribute '" + name + "'");
  if (H5Tget_class(type.id) != H5T_STRING) return std::nullopt;
  if (H5Tis_variable_str(type.id) > 0) {
    H5Id mem(H5Tcopy(H5T_C_S1), H5Tclose, "copy the string type");
    h5_check(H5Tset_size(mem.id, H5T_VARIABLE), "make a variable-length string type");
    h5_check(H5Tset_cset(mem.id, H5Tget_cset(type.id)), "set the string encoding");
    char* p = nullptr;
    h5_check(H5Aread(attr.id, mem.id, &p), "read attribute '" + name + "'");
    std::string s = p ? p : "";
    H5free_memory(p);
    return s;
  }
  const std::size_t size = H5Tget_size(type.id);
  std::string s(size, '\0');
  h5_check(H5Aread(attr.id, type.id, s.data()), "read attribute '" + name + "'");
  s.resize(std::strlen(s.c_str()));
  return s;
}

std::optional<double> number_attr(hid_t file, const std::string& name) {
  if (H5Aexists(file, name.c_str()) <= 0) return std::nullopt;
  H5Id attr(H5Aopen(file, name.c_str(), H5P_DEFAULT), H5Aclose, "open attribute '" + name + "'");
  H5Id type(H5Aget_type(attr.id), H5Tclose, "read the type of attribute '" + name + "'");
  const H5T_class_t c = H5Tget_class(type.id);
  if (c != H5T_INTEGER && c != H5T_FLOAT) return std::nullopt;
  double v = 0;
  h5_check(H5Aread(attr.id, H5T_NATIVE_DOUBLE, &v), "read attribute '" + name + "'");
  return v;
}

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// The checks listed at the top; throws naming the file, dataset and row.
void check_contents(const pd::Array2D<float>& train, const pd::Array2D<float>& test,
                    const pd::Array2D<std::int64_t>& ids, const pd::Array2D<float>& dists, const std::string& path) {
  auto fail = [&](const std::string& what) { throw std::runtime_error("data import: " + path + ": " + what); };
  if (train.rows == 0 || train.cols == 0) fail("'train' is empty");
  if (test.rows == 0) fail("'test' has no rows (a query set needs at least one query)");
  if (test.cols != train.cols)
    fail("'test' has " + std::to_string(test.cols) + " columns, 'train' " + std::to_string(train.cols));
  if (ids.rows != test.rows || dists.rows != test.rows)
    fail("'neighbors' has " + std::to_string(ids.rows) + " rows and 'distances' " + std::to_string(dists.rows) +
         "; both must match 'test' (" + std::to_string(test.rows) + ")");
  if (ids.cols != dists.cols || ids.cols == 0)
    fail("'neighbors' (" + std::to_string(ids.cols) + " columns) and 'distances' (" + std::to_string(dists.cols) +
         ") must have the same, non-zero, number of neighbours per query");
  for (const auto* a : {&train, &test}) {
    const char* nm = a == &train ? "train" : "test";
    for (std::size_t i = 0; i < a->data.size(); ++i)
      if (!std::isfinite(a->data[i]))
        fail(std::string("'") + nm + "' row " + std::to_string(i / a->cols) + " column " + std::to_string(i % a->cols) +
             " is not finite");
  }
  const std::int64_t n = train.rows, d = train.cols, k = ids.cols;
  for (std::int64_t q = 0; q < ids.rows; ++q) {
    bool padding = false;
    for (std::int64_t j = 0; j < k; ++j) {
      const std::int64_t id = ids(q, j);
      const float dist = dists(q, j);
      const std::string at = "query " + std::to_string(q) + " neighbour " + std::to_string(j);
      if (id < -1 || id >= n) fail("'neighbors' " + at + " is " + std::to_string(id) + ", outside train [0, " + std::to_string(n) + ")");
      if (id == -1) {
        padding = true;
        if (!(std::isinf(dist) && dist > 0)) fail("'neighbors' " + at + " is -1 (padding) but its distance is not +inf");
        continue;
      }
      if (padding) fail("'neighbors' " + at + " is a real id after -1 padding");
      if (!std::isfinite(dist) || dist < 0) fail("'distances' " + at + " is " + std::to_string(dist));
      if (j > 0 && ids(q, j - 1) >= 0 && dist < dists(q, j - 1) * (1 - 1e-5f) - 1e-6f)
        fail("'distances' of query " + std::to_string(q) + " are not ascending at neighbour " + std::to_string(j));
    }
  }
  // Spot check: listed distances are the true Euclidean distances to the listed rows.
  for (std::int64_t q = 0; q < std::min<std::int64_t>(ids.rows, 20); ++q)
    for (std::int64_t j = 0; j < k; ++j) {
      const std::int64_t id = ids(q, j);
      if (id < 0) break;
      double s = 0;
      for (std::int64_t c = 0; c < d; ++c) {
        const double diff = double(test(q, c)) - double(train(id, c));
        s += diff * diff;
      }
      const double want = std::sqrt(s), got = dists(q, j);
      if (std::abs(want - got) > 1e-4 * std::max(1.0, want))
        fail("'distances' query " + std::to_string(q) + " neighbour " + std::to_string(j) + " (train row " +
             std::to_string(id) + ") is " + std::to_string(got) + " but the Euclidean distance is " + std::to_string(want) +
             (std::abs(want * want - got) <= 1e-4 * std::max(1.0, want * want) ? " (the file holds squared distances)" : ""));
    }
}

}  // namespace

AnnFile read_ann_file(const std::string& path) {
  if (!fs::is_regular_file(path)) throw std::runtime_error("data import: " + path + ": no such file");
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  if (H5Fis_hdf5(path.c_str()) <= 0) throw std::runtime_error("data import: " + path + " is not an HDF5 file");
  H5Id file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose, "open " + path);
  const std::string distance = string_attr(file.id, "distance").value_or("");
  if (lower(distance) != "euclidean")
    throw std::runtime_error("data import: " + path + ": distance is '" + (distance.empty() ? "(no attribute)" : distance) +
                             "'; posebench measures Euclidean distance, so only distance=euclidean files can be imported "
                             "(the ground truth would not match otherwise)");
  const std::vector<H5T_class_t> numbers = {H5T_FLOAT, H5T_INTEGER}, integers = {H5T_INTEGER}, floats = {H5T_FLOAT};
  AnnFile f;
  const std::uint64_t bytes = fs::file_size(path);
  f.train = read_2d<float>(file.id, "train", H5T_NATIVE_FLOAT, numbers, path, bytes);
  f.test = read_2d<float>(file.id, "test", H5T_NATIVE_FLOAT, numbers, path, bytes);
  f.ids = read_2d<std::int64_t>(file.id, "neighbors", H5T_NATIVE_INT64, integers, path, bytes);
  f.dists = read_2d<float>(file.id, "distances", H5T_NATIVE_FLOAT, floats, path, bytes);
  check_contents(f.train, f.test, f.ids, f.dists, path);
  for (const char* k : {"distance", "point_type", "posebench_dataset", "posebench_query_set", "posebench_features_sha256"})
    if (auto v = string_attr(file.id, k)) f.attrs[k] = *v;
  for (const char* k : {"dimension", "posebench_rate_hz"})
    if (auto v = number_attr(file.id, k)) f.attrs[k] = *v;
  return f;
}


}  // namespace posebench::cli
