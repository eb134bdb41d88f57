// libFuzzer target: the .npy reader (datasets_tools/npy.h), header and data, for every dtype it reads.
// The reader takes a path, so each input is written to an in-memory file (memfd) and read back through
// /proc/self/fd: no disk traffic and nothing left behind.
#include <sys/mman.h>
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "datasets_tools/npy.h"
#include "tests/fuzz/fuzz_common.h"

namespace {

int memory_file() {
  static const int fd = [] {
    const int f = memfd_create("fuzz.npy", 0);
    if (f < 0) {
      std::perror("memfd_create");
      std::abort();
    }
    return f;
  }();
  return fd;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const int fd = memory_file();
  if (ftruncate(fd, 0) != 0 || pwrite(fd, data, size, 0) != static_cast<ssize_t>(size)) std::abort();
  const std::string path = "/proc/self/fd/" + std::to_string(fd);
  using posebench::data::DataError;
  posebench::fuzz::expect_only<DataError>([&] { posebench::data::read_npy_header(path); });
  posebench::fuzz::expect_only<DataError>([&] { posebench::data::read_npy<float>(path); });
  posebench::fuzz::expect_only<DataError>([&] { posebench::data::read_npy<std::int32_t>(path); });
  posebench::fuzz::expect_only<DataError>([&] { posebench::data::read_npy<std::int64_t>(path); });
  return 0;
}
