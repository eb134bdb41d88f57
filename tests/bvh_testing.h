// Shared by the BVH tests: a minimal valid file whose parts a bad-input test breaks one at a time, and
// helpers that edit it and catch the reader's error text.
#pragma once

#include <gtest/gtest.h>

#include <string>

#include "datasets_tools/bvh.h"
#include "datasets_tools/errors.h"

namespace posebench::data::testing {

// Lines 13 and 14 are "Frames:" and "Frame Time:"; 9 channels; two rows of 18 bytes each.
inline const std::string kGoodBvh =
    "HIERARCHY\n"                                                                 // 1
    "ROOT hip\n"                                                                  // 2
    "{\n"                                                                         // 3
    "  OFFSET 0 0 0\n"                                                            // 4
    "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"  // 5
    "  JOINT a\n"                                                                 // 6
    "  {\n"                                                                       // 7
    "    OFFSET 0 10 0\n"                                                         // 8
    "    CHANNELS 3 Zrotation Xrotation Yrotation\n"                              // 9
    "  }\n"                                                                       // 10
    "}\n"                                                                         // 11
    "MOTION\n"                                                                    // 12
    "Frames: 2\n"                                                                 // 13
    "Frame Time: 0.1\n"                                                           // 14
    "1 2 3 0 0 0 0 0 0\n"                                                         // 15
    "1 2 3 0 0 0 0 0 0\n";                                                        // 16

/// `s` with the first `from` replaced by `to` (a test failure if `from` is missing).
inline std::string replace(std::string s, const std::string& from, const std::string& to) {
  const auto p = s.find(from);
  EXPECT_NE(p, std::string::npos) << from;
  return s.replace(p, from.size(), to);
}

/// The DataError text `f` throws, or "(no error)".
template <class F>
std::string error_of(F&& f) {
  try { f(); } catch (const DataError& e) { return e.what(); }
  return "(no error)";
}

/// The error of parsing `text` as "bad.bvh" in centimetres.
inline std::string bvh_error(const std::string& text) {
  return error_of([&] { parse_bvh(text, "bad.bvh", BvhOptions{0.01}); });
}

}  // namespace posebench::data::testing
