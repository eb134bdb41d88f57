// libFuzzer target: Index::load of every saveable peer adapter (hnswlib's graph in our payload; FAISS's
// own write_index bytes with POSEBENCH_FUZZ_FAISS=1), its payload sealed with valid checksums or the
// whole file as it is (saved_index_target.h). A crash inside the peer library's own reader is a finding
// to report upstream, not a bug of the adapter: the log's stack says which.
#include "tests/fuzz/saved_index_target.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  posebench::fuzz::saved::initialise([](const std::string& library) { return library != "posebench"; });
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  posebench::fuzz::saved::one_input(data, size);
  return 0;
}
