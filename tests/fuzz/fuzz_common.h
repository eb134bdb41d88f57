// Shared by the libFuzzer targets in tests/fuzz/ (one target per file, built by the `fuzz` preset).
//
// What counts as a finding: a crash, a sanitizer report (ASan, UBSan), a leak, a timeout. A reader
// rejecting its input with its documented exception (DataError, ConfigError, SearchError) is the
// expected outcome for most fuzz inputs and is swallowed. Any other std::exception is swallowed too
// (the brief for these targets: exceptions are errors, not memory bugs), unless POSEBENCH_FUZZ_STRICT=1
// is set, which aborts on one, to hunt for undocumented exception types leaking out of a reader.
#pragma once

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

}  // namespace posebench::fuzz
