// Shared by the libFuzzer targets in tests/fuzz/ (one target per file, built by the `fuzz` preset).
//
// What counts as a finding: a crash, a sanitizer report (ASan, UBSan), a leak, a timeout. A reader
// rejecting its input with its documented exception (DataError, ConfigError, SearchError) is the
// expected outcome for most fuzz inputs and is swallowed. Any other std::exception is swallowed too
// (the brief for these targets: exceptions are errors, not memory bugs), unless POSEBENCH_FUZZ_STRICT=1
// is set, which aborts on one, to hunt for undocumented exception types leaking out of a reader.
//
// Seeds made at run time: targets whose valid inputs are binary files the project itself writes (saved
// indexes, HDF5 files) make their seeds in LLVMFuzzerInitialize instead of committing binaries:
// tests/fuzz/run.sh sets POSEBENCH_FUZZ_SEEDS to an empty folder and passes it as a corpus folder, and
// the target writes its valid files there (write_seed) before libFuzzer reads the corpus.
#pragma once

#include <sys/mman.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <exception>
#include <new>
#include <string>
#include <typeinfo>

namespace posebench::fuzz {

inline bool strict() {
  static const bool s = [] {
    const char* v = std::getenv("POSEBENCH_FUZZ_STRICT");
    return v != nullptr && std::string(v) == "1";
  }();
  return s;
}

/// Runs f(); the documented exception type Documented is expected. std::bad_alloc is tolerated for now:
/// a header or count field can ask for more memory than exists, and the readers do not yet cap those
/// counts (being fixed in datasets_tools on another branch); drop that catch once they do.
template <class Documented, class F>
void expect_only(F&& f) {
  try {
    f();
  } catch (const Documented&) {
  } catch (const std::bad_alloc&) {
  } catch (const std::exception& e) {
    if (strict()) {
      std::fprintf(stderr, "undocumented exception %s: %s\n", typeid(e).name(), e.what());
      std::abort();
    }
  }
}

/// Where to write generated seeds ("" when POSEBENCH_FUZZ_SEEDS is not set: a reproduction run).
inline std::string seed_dir() {
  const char* v = std::getenv("POSEBENCH_FUZZ_SEEDS");
  return v ? v : "";
}

/// Writes one generated seed into seed_dir() (nothing without one).
inline void write_seed(const std::string& name, const std::string& bytes) {
  const std::string dir = seed_dir();
  if (dir.empty()) return;
  if (FILE* f = std::fopen((dir + "/" + name).c_str(), "wb")) {
    std::fwrite(bytes.data(), 1, bytes.size(), f);
    std::fclose(f);
  }
}

/// A path whose file holds `bytes` now: one in-memory file (memfd) per process, rewritten on every
/// call and read back through /proc/self/fd, for readers that take a path (no disk traffic).
inline std::string as_memory_file(const void* bytes, std::size_t size) {
  static const int fd = [] {
    const int f = memfd_create("posebench-fuzz", 0);
    if (f < 0) {
      std::perror("memfd_create");
      std::abort();
    }
    return f;
  }();
  if (ftruncate(fd, 0) != 0 || (size && pwrite(fd, bytes, size, 0) != static_cast<ssize_t>(size))) std::abort();
  return "/proc/self/fd/" + std::to_string(fd);
}

}  // namespace posebench::fuzz
