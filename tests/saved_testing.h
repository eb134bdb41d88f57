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
#include <vector>

#include "search/index.h"
#include "search/registry.h"
#include "tests/search_testing.h"
#include "tests/tiny_database_testing.h"

namespace posebench::testing {

inline std::string file_bytes(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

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
  static std::string read(const std::filesystem::path& p) { return file_bytes(p); }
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

/// Builds `spec` over db's features, saves it to dir/index.pbi and loads it back: the loaded index has
/// the built one's spec and shape (and memory, with same_memory), writes the same bytes when saved
/// again, and answers both query sets bit for bit like the built one at k = 1, 10, 100, at the spec's
/// own query parameters.
inline void expect_saved_round_trip(const std::string& spec, const data::PoseDatabase& db,
                                    const std::filesystem::path& dir, bool same_memory) {
  using search::testing::Matrix;
  const Matrix base{db.features.data, db.features.rows, db.features.cols};
  auto built = search::make_index(spec);
  built->build(base.view());
  const std::filesystem::path file = dir / "index.pbi", again = dir / "again.pbi";
  built->save(file.string());
  auto loaded = search::Index::load(file.string(), base.view());
  EXPECT_EQ(loaded->spec(), built->spec());
  EXPECT_EQ(loaded->size(), built->size());
  EXPECT_EQ(loaded->dim(), built->dim());
  if (same_memory) EXPECT_EQ(loaded->memory_bytes(), built->memory_bytes()) << spec;
  loaded->save(again.string());
  EXPECT_EQ(file_bytes(file), file_bytes(again)) << spec;
  const search::ParamMap qp = search::parse_spec(spec).query;
  const auto p1 = built->make_query_params(qp);
  const auto p2 = loaded->make_query_params(qp);
  for (const std::string set : {"heldout", "perturbed"}) {
    const Matrix q{db.query_set(set).queries.data, db.query_set(set).queries.rows, db.query_set(set).queries.cols};
    for (int k : {1, 10, 100})
      expect_same_results(search::testing::run(*built, q, k, p1.get()), search::testing::run(*loaded, q, k, p2.get()),
                          spec + " d=" + std::to_string(base.cols) + " " + set + " k=" + std::to_string(k));
  }
}

/// Builds every example spec of the registered methods of the libraries `pick` accepts, over db's
/// features, and expects each index to be saveable (a non-empty saved_base) exactly when its method's
/// traits say so: a method that saves but forgot the trait would silently leave the saved sweeps.
template <class Pick>
void expect_saveable_traits_hold(const data::PoseDatabase& db, Pick&& pick) {
  const search::MatrixView base{db.features.data.data(), db.features.rows, db.features.cols};
  int methods = 0;
  for (const search::MethodInfo& m : search::registered_methods()) {
    if (!pick(m.library)) continue;
    ++methods;
    for (const std::string& spec : m.traits.examples) {
      auto idx = search::make_index(spec);
      idx->build(base);
      EXPECT_EQ(idx->saved_base().data != nullptr, m.traits.saveable)
          << spec << ": MethodTraits::saveable is " << m.traits.saveable << " but its index "
          << (m.traits.saveable ? "cannot" : "can") << " be saved";
    }
  }
  EXPECT_GT(methods, 0) << "no registered method was checked";
}

}  // namespace posebench::testing
