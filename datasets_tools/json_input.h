// Small text inputs a user writes by hand (joint maps, benchmark configs): read with a size cap, parsed
// as JSON that refuses duplicate keys. docs/limits.md lists the caps.
// Why a cap: these files are read whole into memory, so `--joint-map /dev/zero` (or a config pointed at
// a huge file by mistake) grew memory until the machine gave out; a cap turns that into an error.
// Why refuse duplicate keys: JSON allows them and nlohmann keeps the last, so a config or map edited by
// hand with a key written twice silently used the other value.
// Errors: DataError naming the file (and for a duplicate, the key and where it is).
// Threads: free functions without shared state.
#pragma once

#include <cstdint>
#include <string>

#include <nlohmann/json.hpp>

namespace posebench::data {

/// The whole of `path`, refusing a folder, a file that cannot be opened, and one of more than
/// `max_bytes` bytes (read at most max_bytes + 1 bytes, so a device or pipe that never ends is refused
/// too). `what` names the kind of file in the message ("joint map", "config").
std::string read_file_capped(const std::string& path, std::uint64_t max_bytes, const std::string& what);

/// Parses `text` (from `source`, for messages) as JSON; a key repeated in one object is an error
/// naming the key and the path to its object (e.g. "joints.hips"). ignore_comments: accept // and /* */.
nlohmann::json parse_json_unique_keys(const std::string& text, const std::string& source, bool ignore_comments = false);

}  // namespace posebench::data
