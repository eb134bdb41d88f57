// Saved indexes (Index::save / Index::load, search/saved.h) on the real `tiny` database: a loaded index
// answers bit for bit like the one that was saved, for every method that can be saved, at several
// query parameters; every damaged, foreign or mismatched file is a SearchError naming the file and the
// problem, never a crash or a wrong answer.
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>

#include "search/saved.h"
#include "tests/search_testing.h"
#include "tests/saved_format_testing.h"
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

// kdtree's node as it is saved (search/kdtree.cpp): 16 bytes.
struct KdNodeBytes {
  float lo_max = 0, hi_min = 0;
  std::int32_t a = 0;
  std::int16_t dim = -1;
  std::uint16_t count = 0;
};
static_assert(sizeof(KdNodeBytes) == 16);

// A real kdtree(bounds=cuts) file whose nodes are replaced by `nodes`, with valid checksums.
std::string kdtree_file_with_nodes(const std::string& real, const std::vector<KdNodeBytes>& nodes) {
  posebench::testing::SavedFile f;
  EXPECT_TRUE(posebench::testing::parse_saved(real, f));
  posebench::testing::PayloadCursor c{f.payload};
  c.pod<std::int64_t>(), c.pod<int>(), c.vec(4), c.vec(4), c.vec(8);  // projection: d, p, mean, axes, variances
  c.pod<int>(), c.pod<std::int64_t>(), c.vec(4), c.vec(4);             // block store: p, slots, values, ids
  const std::size_t at = c.vec(sizeof(KdNodeBytes));
  const std::size_t end = c.pos;
  std::string crafted(8, '\0');
  const std::uint64_t n = nodes.size();
  std::memcpy(crafted.data(), &n, 8);
  crafted.append(reinterpret_cast<const char*>(nodes.data()), nodes.size() * sizeof(KdNodeBytes));
  f.payload = f.payload.substr(0, at) + crafted + f.payload.substr(end);
  return posebench::testing::seal_saved(f);
}

// A file whose checksums hold is still checked: a 400,000-deep chain of nodes (each one parent; the
// search recursed once per level and overflowed the stack) and 64 nodes that share children (the
// search walked the graph's paths, exponentially many) are refused naming the file and the problem.
TEST_F(Saved, CraftedTreesWithValidChecksumsAreRefused) {
  const Matrix base = matrix(db48_->features);
  auto idx = make_index("kdtree(bounds=cuts)");
  idx->build(base.view());
  const fs::path good = dir_ / "good.pbi", bad = dir_ / "bad.pbi";
  idx->save(good.string());
  const std::string real = read(good);
  // Resealing the real nodes unchanged loads: the crafting itself is sound.
  posebench::testing::SavedFile f;
  ASSERT_TRUE(posebench::testing::parse_saved(real, f));
  write(bad, posebench::testing::seal_saved(f));
  EXPECT_EQ(error_of([&] { Index::load(bad.string(), base.view()); }), "");

  const auto load_error = [&](const std::vector<KdNodeBytes>& nodes) {
    write(bad, kdtree_file_with_nodes(real, nodes));
    std::unique_ptr<Index> loaded;
    const std::string e = error_of([&] { loaded = Index::load(bad.string(), base.view()); });
    if (loaded) {  // what the old loader accepted: searching it crashes or hangs
      ADD_FAILURE() << "crafted tree of " << nodes.size() << " nodes loaded";
    }
    EXPECT_NE(e.find(bad.string()), std::string::npos) << e;
    return e;
  };
  const std::int64_t levels = 200000;
  std::vector<KdNodeBytes> chain(static_cast<std::size_t>(2 * levels + 1));
  for (std::int64_t j = 0; j < levels; ++j) {  // node 2j: cut with children 2j + 1 (an empty leaf) and 2j + 2
    chain[2 * j].dim = 0;
    chain[2 * j].a = static_cast<std::int32_t>(2 * j + 1);
  }
  chain.back().count = 1;  // the last node: a leaf of one point
  EXPECT_NE(load_error(chain).find("kdtree: the tree is deeper than 4096 levels"), std::string::npos);

  std::vector<KdNodeBytes> shared(64);
  for (std::int32_t i = 0; i + 2 < 64; ++i) shared[i].dim = 0, shared[i].a = i + 1;  // i + 1 and i + 2: shared
  EXPECT_NE(load_error(shared).find("kdtree: node 2 has two parents"), std::string::npos);

  std::vector<KdNodeBytes> overlap(3);
  overlap[0].dim = 0, overlap[0].a = 1;
  overlap[1].count = 2, overlap[2].a = 1, overlap[2].count = 2;  // slots [0, 2) and [1, 3)
  EXPECT_NE(load_error(overlap).find("overlap another leaf"), std::string::npos);

  std::vector<KdNodeBytes> orphan(4);
  orphan[0].dim = 0, orphan[0].a = 1;
  orphan[3].a = 5;
  EXPECT_NE(load_error(orphan).find("kdtree: node 3 has no parent"), std::string::npos);
}

// Found by tests/fuzz/fuzz_saved_ours: an lsh state with a NaN projection (valid checksums) loaded, and
// its search converted NaN to a bucket key (undefined behaviour). Non-finite state is refused.
TEST_F(Saved, LshStateWithANaNProjectionIsRefused) {
  const Matrix base = matrix(db48_->features);
  auto idx = make_index("lsh");
  idx->build(base.view());
  const fs::path file = dir_ / "lsh.pbi";
  idx->save(file.string());
  posebench::testing::SavedFile f;
  ASSERT_TRUE(posebench::testing::parse_saved(read(file), f));
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::memcpy(f.payload.data() + 8 + 8, &nan, sizeof nan);  // double w, then the projections' length, then proj[0]
  write(file, posebench::testing::seal_saved(f));
  const std::string e = error_of([&] { Index::load(file.string(), base.view()); });
  EXPECT_NE(e.find(file.string()), std::string::npos) << e;
  EXPECT_NE(e.find("lsh: a projection or offset is not finite"), std::string::npos) << e;
}

// Found by tests/fuzz/fuzz_saved_ours: a block store whose slot inside a leaf holds id -1 (padding)
// loaded, and the search measured base row -1 (a read before the base).
TEST_F(Saved, ALeafOverAPaddingSlotIsRefused) {
  const Matrix base = matrix(db48_->features);
  auto idx = make_index("kdtree");
  idx->build(base.view());
  const fs::path file = dir_ / "kd.pbi";
  idx->save(file.string());
  posebench::testing::SavedFile f;
  ASSERT_TRUE(posebench::testing::parse_saved(read(file), f));
  posebench::testing::PayloadCursor c{f.payload};
  c.pod<std::int64_t>(), c.pod<int>(), c.vec(4), c.vec(4), c.vec(8);  // projection
  c.pod<int>(), c.pod<std::int64_t>(), c.vec(4);                       // block store: p, slots, values
  const std::size_t ids_at = c.vec(4) + 8;
  const std::int32_t padding = -1;
  std::memcpy(f.payload.data() + ids_at, &padding, 4);  // slot 0, the first point of the first leaf
  write(file, posebench::testing::seal_saved(f));
  const std::string e = error_of([&] { Index::load(file.string(), base.view()); });
  EXPECT_NE(e.find("kdtree: leaf slot 0 holds no point (padding)"), std::string::npos) << e;
}

// A file of an older format version (here 3: its spec was covered by no checksum) asks to be saved again.
TEST_F(Saved, OlderFormatVersionsAskToBeSavedAgain) {
  const Matrix base = matrix(db48_->features);
  auto idx = make_index("kdtree");
  idx->build(base.view());
  const fs::path file = dir_ / "old.pbi";
  idx->save(file.string());
  std::string bytes = read(file);
  bytes[8] = 3;
  write(file, bytes);
  const std::string e = error_of([&] { Index::load(file.string(), base.view()); });
  EXPECT_NE(e.find(file.string()), std::string::npos) << e;
  EXPECT_NE(e.find("saved by an older posebench (format version 3, this build reads version 4); save it again"),
            std::string::npos) << e;
  // A folder or a device instead of a file: named, never std::bad_alloc.
  EXPECT_NE(error_of([&] { Index::load(dir_.string(), base.view()); }).find("'" + dir_.string() + "': is a folder"),
            std::string::npos);
  EXPECT_NE(error_of([&] { Index::load("/dev/zero", base.view()); }).find("not a regular file"), std::string::npos);
}

// One flipped bit in the spec text (lsh's rerank=0.1 -> 0.5) changed every answer; the header checksum
// now covers it.
TEST_F(Saved, AFlippedSpecIsCorrupt) {
  const Matrix base = matrix(db48_->features);
  auto idx = make_index("lsh(rerank=0.1)");
  idx->build(base.view());
  const fs::path file = dir_ / "lsh.pbi";
  idx->save(file.string());
  std::string bytes = read(file);
  const std::size_t at = bytes.find("rerank=0.1");
  ASSERT_NE(at, std::string::npos);
  bytes[at + 9] = '5';
  write(file, bytes);
  const std::string e = error_of([&] { Index::load(file.string(), base.view()); });
  EXPECT_NE(e.find(file.string()), std::string::npos) << e;
  EXPECT_NE(e.find("header's checksum does not match"), std::string::npos) << e;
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
