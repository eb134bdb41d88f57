// A suite fixture for saved-index tests: the tiny databases (tiny_database_testing.h) plus a per-process
// temporary folder for index files, and the byte-level helpers those tests use to truncate, corrupt and
// re-read files. Use: `class MySuite : public SavedFiles<MySuite> { public: static constexpr const char*
// kTag = "my-test"; };` (kTag names both the suite's cache and its folder).
// Lifetime: the folder is created in SetUp and removed in TearDown, once per test.
#pragma once

#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include "search/index.h"
#include "tests/search_testing.h"
#include "tests/tiny_database_testing.h"

namespace posebench::testing {

template <class Suite>
class SavedFiles : public TinyDatabases<Suite> {
 protected:
  void SetUp() override {
    TinyDatabases<Suite>::SetUp();
    if (this->IsSkipped()) return;
    dir_ = std::filesystem::temp_directory_path() / (std::string("posebench-") + Suite::kTag + "-files-" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  static search::testing::Matrix matrix(const data::Array2D<float>& a) { return search::testing::Matrix{a.data, a.rows, a.cols}; }
  static std::string read(const std::filesystem::path& p) {
    std::ifstream in(p, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  }
  static void write(const std::filesystem::path& p, const std::string& bytes) {
    std::ofstream out(p, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  }
  // The message of the SearchError `f` throws ("" if it throws none).
  template <class F>
  static std::string error_of(F&& f) {
    try {
      f();
    } catch (const search::SearchError& e) {
      return e.what();
    }
    return "";
  }

  std::filesystem::path dir_;
};

/// Bit-identical answers: the same ids and the same distance bytes.
inline void expect_same_results(const search::testing::Result& a, const search::testing::Result& b, const std::string& what) {
  ASSERT_EQ(a.ids.size(), b.ids.size()) << what;
  EXPECT_EQ(a.ids, b.ids) << what;
  EXPECT_EQ(0, std::memcmp(a.dists.data(), b.dists.data(), a.dists.size() * sizeof(float))) << what;
}

}  // namespace posebench::testing
