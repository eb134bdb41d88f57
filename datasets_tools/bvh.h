// BVH reader: hierarchy (ROOT/JOINT/End Site, OFFSET, CHANNELS in any order and count per joint) and
// MOTION block, into a data::Clip (skeleton.h) in metres.
//
// Semantics: a joint's rotation channels compose in the order listed, intrinsically:
//   "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation" -> R = Rz * Rx * Ry
//   (angles in degrees in the file, stored as quaternions). Position channels REPLACE the OFFSET
//   component they name (Xposition replaces offset.x); axes without a position channel keep the OFFSET.
//   An End Site becomes a joint named "<parent>_end" with end_site = true, its OFFSET, no channels.
// Units: file units times `metres_per_unit`: BvhOptions::metres_per_unit when > 0, else the detected
//   skeleton family's factor (joint_map.h; an unknown skeleton is then an error naming the joints that
//   could not be mapped).
// Tolerated, with a warning: a "Frames:" count that disagrees with the number of data rows (the rows
//   win), trailing blank lines, CRLF line ends, tabs.
// Errors (DataError "<file>:<line>: <what>"): missing or empty file; truncated hierarchy (EOF inside a
//   joint, missing MOTION); truncated motion block (missing "Frames:" / "Frame Time:", no data rows);
//   a row with the wrong number of values; a value that is not a number, NaN or inf; a frame time <= 0
//   or not finite; an unknown channel name; a CHANNELS count that disagrees with the names listed.
// Threads: pure functions; parse different files from different threads freely.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "datasets_tools/errors.h"
#include "datasets_tools/skeleton.h"

namespace posebench::data {

struct BvhOptions {
  double metres_per_unit = 0.0;  ///< > 0: this scale, family left "" unless detected; 0: from the family
};

/// Reads `path`. Warnings (see above) are appended to `warnings` when given, prefixed with the file.
Clip read_bvh(const std::string& path, const BvhOptions& options = {}, std::vector<std::string>* warnings = nullptr);

/// Parses BVH text; `source` names it in messages and in Clip::source.
Clip parse_bvh(std::string_view text, const std::string& source, const BvhOptions& options = {},
               std::vector<std::string>* warnings = nullptr);

/// Reads a whole file into memory (DataError naming it if missing/unreadable).
std::string read_file_bytes(const std::string& path);

}  // namespace posebench::data
