// libFuzzer target: the BVH reader (datasets_tools/bvh.h parse_bvh), hierarchy and motion block.
// Each input is parsed twice: with the skeleton-family detection (units from the family; an unknown
// skeleton is an error) and with a fixed scale, which accepts any skeleton and so reaches the motion
// block and the clip assembly for hierarchies no family matches.
#include <cstddef>
#include <cstdint>
#include <string_view>
#include <vector>

#include "datasets_tools/bvh.h"
#include "tests/fuzz/fuzz_common.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  std::vector<std::string> warnings;
  posebench::fuzz::expect_only<posebench::data::DataError>(
      [&] { posebench::data::parse_bvh(text, "fuzz.bvh", {}, &warnings); });
  posebench::data::BvhOptions fixed;
  fixed.metres_per_unit = 0.01;
  posebench::fuzz::expect_only<posebench::data::DataError>(
      [&] { posebench::data::parse_bvh(text, "fuzz.bvh", fixed, &warnings); });
  return 0;
}
