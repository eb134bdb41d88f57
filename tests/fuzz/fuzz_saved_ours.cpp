// libFuzzer target: Index::load (search/saved.h) of every saveable method of ours (kdtree, bbd, lsh, the
// composites...), its payload sealed with valid checksums or the whole file as it is (saved_index_target.h).
#include "tests/fuzz/saved_index_target.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  posebench::fuzz::saved::initialise([](const std::string& library) { return library == "posebench"; });
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  posebench::fuzz::saved::one_input(data, size);
  return 0;
}
