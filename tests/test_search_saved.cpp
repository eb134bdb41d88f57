// Saved indexes (Index::save / Index::load, search/saved.h) on the real `tiny` database: a loaded index
// answers bit for bit like the one that was saved, for every method that can be saved, at several
// query parameters; every damaged, foreign or mismatched file is a SearchError naming the file and the
// problem, never a crash or a wrong answer.
#include <cstring>
#include <filesystem>
#include <fstream>

#include "search/saved.h"
#include "tests/search_testing.h"
#include "tests/saved_testing.h"

using namespace posebench::search;
using namespace posebench::search::testing;
namespace fs = std::filesystem;

namespace {

class Saved : public posebench::testing::SavedFiles<Saved> {
 public:
  static constexpr const char* kTag = "saved-test";
};

// Every example spec of every method of ours whose traits say saveable (MethodTraits::saveable).
TEST_F(Saved, LoadedIndexAnswersBitForBitLikeTheBuiltOne) {
  const std::vector<std::string> specs = saveable_example_specs("posebench");
  ASSERT_FALSE(specs.empty());
  for (const auto* db : {db48_, db96_})
    for (const std::string& spec : specs) posebench::testing::expect_saved_round_trip(spec, *db, dir_, /*same_memory=*/true);
}

TEST_F(Saved, EveryMethodOfOursSavesExactlyWhenItsTraitsSaySo) {
  posebench::testing::expect_saveable_traits_hold(*db48_, [](const std::string& library) { return library == "posebench"; });
}

TEST_F(Saved, LoadedExactIndexStreamsLikeTheBuiltOne) {
  const Matrix base = matrix(db48_->features);
  const Matrix q = matrix(db48_->query_set("heldout").queries);
  for (const std::string spec : {"kdtree", "bbd"}) {
    auto built = make_index(spec);
    built->build(base.view());
    built->save((dir_ / "s.pbi").string());
    auto loaded = Index::load((dir_ / "s.pbi").string(), base.view());
    auto a = built->open_stream(5), b = loaded->open_stream(5);
    std::vector<std::int64_t> ia(5), ib(5);
    std::vector<float> da(5), dbs(5);
    for (std::int64_t i = 0; i < q.rows; ++i) {
      a->next(q.view().row(i), ia.data(), da.data());
      b->next(q.view().row(i), ib.data(), dbs.data());
      ASSERT_EQ(ia, ib) << spec << " query " << i;
      ASSERT_EQ(da, dbs) << spec << " query " << i;
    }
  }
}

TEST_F(Saved, OtherBaseIsAnErrorNamingTheFile) {
  const Matrix base = matrix(db48_->features);
  auto idx = make_index("kdtree");
  idx->build(base.view());
  const std::string file = (dir_ / "kd.pbi").string();
  idx->save(file);

  Matrix changed = base;
  changed.values[1234] += 0.001f;  // one value of one row
  std::string e = error_of([&] { Index::load(file, changed.view()); });
  EXPECT_NE(e.find(file), std::string::npos) << e;
  EXPECT_NE(e.find("different base"), std::string::npos) << e;

  const Matrix fewer = take_rows(base, 0, base.rows - 1, 1);
  e = error_of([&] { Index::load(file, fewer.view()); });
  EXPECT_NE(e.find(file), std::string::npos) << e;
  EXPECT_NE(e.find("876 x 48 base"), std::string::npos) << e;

  const Matrix wider = matrix(db96_->features);
  e = error_of([&] { Index::load(file, wider.view()); });
  EXPECT_NE(e.find("x 96"), std::string::npos) << e;
}

TEST_F(Saved, TruncatedCorruptAndForeignFilesAreErrors) {
  const Matrix base = matrix(db48_->features);
  for (const std::string spec : {"kdtree", "bbd", "lsh", "decoupled"}) {
    auto idx = make_index(spec);
    idx->build(base.view());
    const fs::path good = dir_ / "good.pbi", bad = dir_ / "bad.pbi";
    idx->save(good.string());
    const std::string bytes = read(good);
    // Cut anywhere: in the magic, the header, the payload, one byte short.
    std::vector<std::size_t> cuts = {0, 3, 8, 12, 20, 40, 60, bytes.size() - 1};
    for (std::size_t c = 100; c < bytes.size(); c += bytes.size() / 23) cuts.push_back(c);
    for (std::size_t cut : cuts) {
      write(bad, bytes.substr(0, cut));
      const std::string e = error_of([&] { Index::load(bad.string(), base.view()); });
      EXPECT_NE(e.find(bad.string()), std::string::npos) << spec << " cut at " << cut << ": " << e;
      EXPECT_TRUE(e.find("truncated") != std::string::npos || e.find("not a posebench index") != std::string::npos)
          << spec << " cut at " << cut << ": " << e;
    }
    // One flipped bit anywhere in the payload (the last quarter of the file is payload for all four).
    for (std::size_t at : {bytes.size() - 1, bytes.size() - bytes.size() / 4, bytes.size() / 2}) {
      std::string flipped = bytes;
      flipped[at] = static_cast<char>(flipped[at] ^ 0x10);
      write(bad, flipped);
      const std::string e = error_of([&] { Index::load(bad.string(), base.view()); });
      EXPECT_NE(e.find(bad.string()), std::string::npos) << e;
      EXPECT_NE(e.find("corrupt"), std::string::npos) << spec << " flip at " << at << ": " << e;
    }
    write(bad, bytes + "extra");
    EXPECT_NE(error_of([&] { Index::load(bad.string(), base.view()); }).find("unexpected bytes"), std::string::npos);
    std::string other_version = bytes;
    other_version[8] = 9;  // the u32 version right after the magic
    write(bad, other_version);
    EXPECT_NE(error_of([&] { Index::load(bad.string(), base.view()); }).find("format version 9"), std::string::npos);
  }
  write(dir_ / "text.pbi", "{\"not\": \"an index\"}");
  EXPECT_NE(error_of([&] { Index::load((dir_ / "text.pbi").string(), base.view()); }).find("not a posebench index file"),
            std::string::npos);
  const std::string missing = (dir_ / "missing.pbi").string();
  const std::string e = error_of([&] { Index::load(missing, base.view()); });
  EXPECT_NE(e.find(missing), std::string::npos) << e;
  EXPECT_NE(e.find("cannot open"), std::string::npos) << e;
}

TEST_F(Saved, MethodsWithoutSaveAndUnbuiltIndexesAreErrors) {
  const Matrix base = matrix(db48_->features);
  const std::string file = (dir_ / "x.pbi").string();
  auto kd = make_index("kdtree");
  EXPECT_NE(error_of([&] { kd->save(file); }).find("not built"), std::string::npos);
  for (const std::string spec : {"brute", "decoupled(sub=brute)"}) {
    auto idx = make_index(spec);
    idx->build(base.view());
    const std::string e = error_of([&] { idx->save(file); });
    EXPECT_NE(e.find("no save/load"), std::string::npos) << spec << ": " << e;
    EXPECT_FALSE(fs::exists(file)) << spec;
  }
  // No temporary file is left behind by a failed save.
  for (const auto& entry : fs::directory_iterator(dir_)) ADD_FAILURE() << "left behind: " << entry.path();
  // A file that cannot be written.
  kd->build(base.view());
  const std::string e = error_of([&] { kd->save((dir_ / "no-such-dir" / "x.pbi").string()); });
  EXPECT_NE(e.find("cannot write saved index"), std::string::npos) << e;
}

TEST(Checksum, DependsOnEveryByteAndTheLength) {
  std::vector<unsigned char> a(1000);
  for (std::size_t i = 0; i < a.size(); ++i) a[i] = static_cast<unsigned char>(i * 7);
  const std::uint64_t h = checksum64(a.data(), a.size());
  EXPECT_EQ(h, checksum64(a.data(), a.size()));
  for (std::size_t i : {0ul, 31ul, 32ul, 500ul, 996ul, 999ul}) {
    auto b = a;
    b[i] ^= 1;
    EXPECT_NE(h, checksum64(b.data(), b.size())) << i;
  }
  EXPECT_NE(h, checksum64(a.data(), a.size() - 1));
  std::vector<unsigned char> zeros(64, 0);
  EXPECT_NE(checksum64(zeros.data(), 63), checksum64(zeros.data(), 64));  // zero tail bytes still count
}

TEST(Checksum, SeesEveryBitFlipInTheLastBytes) {
  // The bytes after the last whole 32-byte block (up to 31) are folded apart from the lanes: every one of
  // them, bit by bit, over lengths with every tail size, on bytes with many bits set (a fold that OR-ed
  // tail bytes together lost flips wherever another byte shared the bit).
  for (std::size_t n = 1; n <= 96; ++n) {
    std::vector<unsigned char> a(n);
    for (std::size_t i = 0; i < n; ++i) a[i] = static_cast<unsigned char>(0xF7 ^ (i * 13));
    const std::uint64_t h = checksum64(a.data(), n);
    for (std::size_t i = n - std::min<std::size_t>(n, 40); i < n; ++i)
      for (int bit = 0; bit < 8; ++bit) {
        auto b = a;
        b[i] ^= static_cast<unsigned char>(1u << bit);
        ASSERT_NE(h, checksum64(b.data(), n)) << "n=" << n << " byte " << i << " bit " << bit;
      }
  }
}

}  // namespace
