// SHA-256 (FIPS 180-4), for the source checksums in a database manifest: computed over the very bytes
// the parser read, so the manifest is true for the data it describes. Self-contained (no OpenSSL
// dependency); about 200-400 MB/s on one core, small next to parsing.
// Threads: Sha256 objects are independent; the free functions are pure.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>

namespace posebench::data {

class Sha256 {
 public:
  Sha256();
  void update(const void* data, std::size_t size);
  void update(std::string_view s) { update(s.data(), s.size()); }
  /// Finishes and returns the lowercase hex digest (64 chars). The object is spent afterwards.
  std::string hex();

 private:
  void block(const unsigned char* p);
  std::array<std::uint32_t, 8> h_;
  unsigned char buf_[64];
  std::size_t buf_len_ = 0;
  std::uint64_t total_ = 0;
};

std::string sha256_hex(std::string_view data);
/// Hash of a file's bytes; DataError naming the file if it cannot be read.
std::string sha256_file(const std::string& path);

}  // namespace posebench::data
