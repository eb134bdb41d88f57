// Byte-level access to saved index files (the layout in search/saved.h), for the tests and the fuzz
// targets that craft index state: split a file into its header fields and payload, and seal a payload
// back into a file whose header and payload checksums hold, so crafted state gets past the checksums
// and reaches each method's structural checks in load_state. No test framework: tests/fuzz uses it.
// Threads: free functions without shared state.
#pragma once

#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <string>

#include "search/saved.h"

namespace posebench::testing {

/// The bytes of a file ("" if it cannot be read).
inline std::string file_bytes_of(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

/// The fields of a saved index file, the checksums left out (seal_saved computes them).
struct SavedFile {
  std::uint32_t version = search::kSavedIndexVersion;
  std::string spec;
  std::int64_t rows = 0, cols = 0;
  std::uint64_t base_sum = 0;
  std::string payload;
};

/// Splits `bytes`, a file of the current format; false if it is not one (or is truncated).
inline bool parse_saved(const std::string& bytes, SavedFile& out) {
  std::size_t pos = 8;
  auto take = [&](void* dst, std::size_t n) {
    if (bytes.size() < pos || bytes.size() - pos < n) return false;
    std::memcpy(dst, bytes.data() + pos, n);
    pos += n;
    return true;
  };
  std::uint32_t order = 0;
  std::uint64_t spec_len = 0, payload_len = 0, sums[3];
  if (bytes.compare(0, 8, "PBINDEX\n") != 0 || !take(&out.version, 4) || !take(&order, 4) || !take(&spec_len, 8) ||
      spec_len > bytes.size() - pos)
    return false;
  out.spec = bytes.substr(pos, spec_len);
  pos += spec_len;
  if (!take(&out.rows, 8) || !take(&out.cols, 8) || !take(&out.base_sum, 8) || !take(&payload_len, 8) ||
      !take(&sums[0], 8) || !take(&sums[1], 8) || bytes.size() - pos != payload_len)
    return false;
  out.payload = bytes.substr(pos);
  return true;
}

/// The file of `f` with valid payload and header checksums.
inline std::string seal_saved(const SavedFile& f) {
  search::IndexWriter head;
  head.pod(f.version);
  head.pod<std::uint32_t>(0x01020304u);
  head.str(f.spec);
  head.pod(f.rows);
  head.pod(f.cols);
  head.pod(f.base_sum);
  head.pod<std::uint64_t>(f.payload.size());
  head.pod<std::uint64_t>(search::checksum64(f.payload.data(), f.payload.size()));
  head.pod<std::uint64_t>(search::checksum64(head.bytes().data(), head.bytes().size()));
  return "PBINDEX\n" + head.bytes() + f.payload;
}

/// Walks a payload field by field (the order each method's save_state writes), to find and replace
/// one field of a real file's state.
struct PayloadCursor {
  const std::string& payload;
  std::size_t pos = 0;
  template <class T>
  T pod() {
    T v{};
    std::memcpy(&v, payload.data() + pos, sizeof v);
    pos += sizeof v;
    return v;
  }
  /// Skips a vec of elements of `elem` bytes; returns where it started (its length field).
  std::size_t vec(std::size_t elem) {
    const std::size_t at = pos;
    const auto n = pod<std::uint64_t>();
    pos += n * elem;
    return at;
  }
};

}  // namespace posebench::testing
