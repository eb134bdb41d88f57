// The body of the saved-index fuzz targets (fuzz_saved_ours.cpp: our methods; fuzz_saved_peers.cpp:
// the peers' adapters, whose payload is the peer library's own format, e.g. FAISS's write_index bytes).
// Input: byte 0 picks the method (low 7 bits, modulo the method count) and the mode (high bit):
//   0: the rest is the method's payload, sealed into a file whose header (spec, base shape and checksum,
//      lengths) and checksums are valid for that method over the target's base, so every mutation
//      reaches the method's load_state and its structural checks;
//   1: the rest is a whole file as it is (the header's own parsing and checksums).
// A file that loads is searched (2 queries, k = 4): what load_state let through must be searchable.
// Seeds: every saveable example spec of the target's methods, built over the base and saved, in both modes
// (written to POSEBENCH_FUZZ_SEEDS, fuzz_common.h). The expected outcome of a bad file is SearchError.
#pragma once

#include <sanitizer/lsan_interface.h>

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "search/index.h"
#include "search/registry.h"
#include "search/saved.h"
#include "tests/fuzz/fuzz_common.h"
#include "tests/saved_format_testing.h"

namespace posebench::fuzz::saved {

struct Target {
  std::vector<std::string> specs;      // canonical specs, by selector
  std::vector<float> base, queries;
  search::MatrixView base_view, query_view;
  std::uint64_t base_sum = 0;
};

inline constexpr std::int64_t kRows = 32, kCols = 48;  // 48: the 16 joints x 3 the composites group

/// FAISS's own reader (faiss::read_index) trusts the counts in its format: a malformed file makes it
/// allocate what the file says (hundreds of gigabytes) or leak on its exceptions, which stops a fuzzer at
/// once. Those are FAISS's findings, not the adapter's, so the FAISS specs are fuzzed only on request:
/// POSEBENCH_FUZZ_FAISS=1 (then expect findings inside faiss::read_index to report upstream).
inline bool with_faiss() {
  const char* v = std::getenv("POSEBENCH_FUZZ_FAISS");
  return v != nullptr && std::string(v) == "1";
}

inline Target& target() {
  static Target t;
  return t;
}

/// Once per process: the base, the method list, and (with POSEBENCH_FUZZ_SEEDS) the seeds.
/// `keep(library)` picks the methods of this target.
template <class Keep>
void initialise(Keep&& keep) {
  setenv("OMP_NUM_THREADS", "1", 1);  // before the OpenMP runtime starts: one thread per search
  Target& t = target();
  std::mt19937 rng(7);
  std::normal_distribution<float> g(0.f, 1.f);
  t.base.resize(kRows * kCols);
  t.queries.resize(2 * kCols);
  for (float& v : t.base) v = g(rng);
  for (float& v : t.queries) v = g(rng);
  t.base_view = {t.base.data(), kRows, kCols};
  t.query_view = {t.queries.data(), 2, kCols};
  t.base_sum = search::base_checksum(t.base_view);
  const std::string tmp = std::filesystem::temp_directory_path() / ("posebench-fuzz-seed-" + std::to_string(getpid()) + ".pbi");
  for (const search::MethodInfo& m : search::registered_methods()) {
    if (!m.traits.saveable || !keep(m.library) || (m.library == "faiss" && !with_faiss())) continue;
    for (const std::string& spec : m.traits.examples) {
      std::unique_ptr<search::Index> index;
      try {
        index = search::make_index(spec);
        index->build(t.base_view);
        index->save(tmp);
      } catch (const std::exception&) {
        continue;  // an example that needs a larger base (e.g. many IVF lists): not a seed
      }
      const std::uint8_t selector = static_cast<std::uint8_t>(t.specs.size());
      t.specs.push_back(index->spec());
      const std::string file = testing::file_bytes_of(tmp);
      testing::SavedFile f;
      if (!testing::parse_saved(file, f)) std::abort();  // the format and saved_format_testing.h disagree
      write_seed(std::to_string(selector) + "-payload", std::string(1, char(selector)) + f.payload);
      write_seed(std::to_string(selector) + "-file", std::string(1, char(selector | 0x80)) + file);
    }
  }
  std::filesystem::remove(tmp);
  if (t.specs.empty() || t.specs.size() > 128) std::abort();
}

inline void one_input(const std::uint8_t* data, std::size_t size) {
  Target& t = target();
  if (size < 1) return;
  const std::string& spec = t.specs[(data[0] & 0x7f) % t.specs.size()];
  std::string file(reinterpret_cast<const char*>(data + 1), size - 1);
  if ((data[0] & 0x80) == 0) {
    testing::SavedFile f;
    f.spec = spec;
    f.rows = kRows;
    f.cols = kCols;
    f.base_sum = t.base_sum;
    f.payload = std::move(file);
    file = testing::seal_saved(f);
  }
  const std::string path = as_memory_file(file.data(), file.size());
  // faiss::read_index leaks what it had read when it throws on a malformed file (a FAISS bug, not the
  // adapter's): leak checking is off while a FAISS spec loads (with_faiss() only).
  struct LeaksIgnored {
    bool on;
    explicit LeaksIgnored(bool o) : on(o) {
      if (on) __lsan_disable();
    }
    ~LeaksIgnored() {
      if (on) __lsan_enable();
    }
  } ignore_faiss_leaks(spec.rfind("faiss", 0) == 0);
  expect_only<search::SearchError>([&] {
    const std::unique_ptr<search::Index> index = search::Index::load(path, t.base_view);
    std::vector<std::int64_t> ids(2 * 4);
    std::vector<float> dists(2 * 4);
    index->search(t.query_view, 4, ids.data(), dists.data(), nullptr, nullptr);
    for (std::int64_t id : ids)
      if (id < -1 || id >= kRows) std::abort();  // an answer outside the base: a wrong answer, not an error
  });
}

}  // namespace posebench::fuzz::saved
