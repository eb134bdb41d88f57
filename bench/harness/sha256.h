// SHA-256 (FIPS 180-4) of a byte string, as lowercase hex. Used for the result files' dataset
// fingerprint (sources_sha256 = SHA-256 over the manifest's per-source sha256 lines), so a reader can
// tell two runs on different data apart. Pure function; thread-safe.
#pragma once

#include <string>
#include <string_view>

namespace posebench::bench {

std::string sha256_hex(std::string_view bytes);

}  // namespace posebench::bench
