// Reading and writing 2-D NumPy .npy files (format versions 1.0-3.0 read, 1.0 written) of float32,
// int32 and int64, little-endian, C (row-major) order: exactly what `numpy.load` returns and
// `numpy.save` writes for such arrays. The pose database and the query sets are stored this way.
//
// Shapes: an Array2D is rows × cols, element (i, j) at data[i * cols + j]. A 1-D file of shape (n,)
//         reads as n × 1 (and is accepted wherever n × 1 is expected).
// Errors: DataError naming the file for a missing or unreadable file, a bad magic string, a
//         truncated or malformed header, a dtype other than the one asked for (the message names both),
//         Fortran order, a shape that is not 1-D/2-D, and data shorter or longer than the shape says.
// Threads: free functions without shared state; safe to call concurrently on different files.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "datasets_tools/errors.h"

namespace posebench::data {

/// An owning row-major rows × cols matrix.
template <class T>
struct Array2D {
  std::int64_t rows = 0;
  std::int64_t cols = 0;
  std::vector<T> data;  ///< rows * cols values

  Array2D() = default;
  /// Throws std::length_error for a negative shape or one whose r * c * sizeof(T) bytes overflow
  /// (r * c would wrap, allocate too little, and every later access would run past the buffer).
  Array2D(std::int64_t r, std::int64_t c, T fill = T{}) : rows(r), cols(c), data(checked_count(r, c), fill) {}
  T* row(std::int64_t i) { return data.data() + i * cols; }
  const T* row(std::int64_t i) const { return data.data() + i * cols; }
  T& operator()(std::int64_t i, std::int64_t j) { return data[static_cast<std::size_t>(i * cols + j)]; }
  const T& operator()(std::int64_t i, std::int64_t j) const {
    return data[static_cast<std::size_t>(i * cols + j)];
  }
  bool empty() const { return rows == 0; }

  static std::size_t checked_count(std::int64_t r, std::int64_t c) {
    if (r < 0 || c < 0 || (c > 0 && static_cast<std::uint64_t>(r) > SIZE_MAX / sizeof(T) / static_cast<std::uint64_t>(c)))
      throw std::length_error("Array2D: shape (" + std::to_string(r) + ", " + std::to_string(c) +
                              ") is negative or its size overflows");
    return static_cast<std::size_t>(r) * static_cast<std::size_t>(c);
  }
};

/// What a .npy header says, without reading the data.
struct NpyHeader {
  std::string descr;           ///< numpy dtype string, e.g. "<f4"
  bool fortran_order = false;
  std::vector<std::int64_t> shape;
  std::size_t data_offset = 0; ///< bytes from the start of the file to the first element
};

/// Parses the header of `path` (validating magic, version, dict syntax). Throws DataError.
NpyHeader read_npy_header(const std::string& path);

/// Reads a 2-D (or 1-D, as n × 1) array whose dtype is exactly T: float -> "<f4",
/// std::int32_t -> "<i4", std::int64_t -> "<i8". Anything else throws DataError naming the file.
template <class T>
Array2D<T> read_npy(const std::string& path);

/// Writes rows × cols values (row-major) as a C-order .npy. Throws DataError if the file cannot be
/// written (naming the path and the errno text). Atomic per file (datasets_tools/durable.h).
template <class T>
void write_npy(const std::string& path, const T* data, std::int64_t rows, std::int64_t cols);

template <class T>
void write_npy(const std::string& path, const Array2D<T>& a) {
  write_npy(path, a.data.data(), a.rows, a.cols);
}

/// A 1-d array (shape (n,)), e.g. row offsets; durable like write_npy. Read back by read_npy as n × 1.
template <class T>
void write_npy_1d(const std::string& path, const std::vector<T>& v);

extern template Array2D<float> read_npy<float>(const std::string&);
extern template Array2D<std::int32_t> read_npy<std::int32_t>(const std::string&);
extern template Array2D<std::int64_t> read_npy<std::int64_t>(const std::string&);
extern template void write_npy<float>(const std::string&, const float*, std::int64_t, std::int64_t);
extern template void write_npy<std::int32_t>(const std::string&, const std::int32_t*, std::int64_t,
                                             std::int64_t);
extern template void write_npy_1d<std::int64_t>(const std::string&, const std::vector<std::int64_t>&);
extern template void write_npy<std::int64_t>(const std::string&, const std::int64_t*, std::int64_t,
                                             std::int64_t);

}  // namespace posebench::data
