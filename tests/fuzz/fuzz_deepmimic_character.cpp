// libFuzzer target: the DeepMimic character reader (datasets_tools/deepmimic.h parse_character).
#include <cstddef>
#include <cstdint>
#include <string>

#include "datasets_tools/deepmimic.h"
#include "tests/fuzz/fuzz_common.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  posebench::fuzz::expect_only<posebench::data::DataError>(
      [&] { posebench::data::deepmimic::parse_character(text, "fuzz_character.txt"); });
  return 0;
}
