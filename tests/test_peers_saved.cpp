// Saved indexes of the peer adapters (hnswlib, FAISS) through Index::save / Index::load and our file
// header (search/saved.h), on the real `tiny` database: a loaded peer index answers bit for bit like the
// one that was saved, at several query parameters and k; another base, a truncated or flipped file is the
// same SearchError as for our own methods; state that passes the checksum but does not fit the spec or
// the base (a spliced or hand-edited file) is an error naming the problem, never a crash.
#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>

#include "search/registry.h"
#include "search/saved.h"
#include "tests/search_testing.h"
#include "tests/saved_format_testing.h"
#include "tests/saved_testing.h"

using namespace posebench::search;
using namespace posebench::search::testing;
namespace fs = std::filesystem;

namespace {

class PeersSaved : public posebench::testing::SavedFiles<PeersSaved> {
 public:
  static constexpr const char* kTag = "peers-saved-test";

 protected:
  // Where the payload starts in a file of `spec` (search/saved.h's layout: magic 8, version 4, byte
  // order 4, spec length 8 + spec, rows 8, cols 8, base checksum 8, payload length 8, payload checksum 8,
  // header checksum 8).
  static std::size_t payload_offset(const std::string& spec) { return 72 + spec.size(); }
  // Re-stamps the payload and header checksums after an edit, so the edit reaches the method's own checks.
  static void restamp(std::string& file, const std::string&) {
    posebench::testing::SavedFile f;
    ASSERT_TRUE(posebench::testing::parse_saved(file, f));
    file = posebench::testing::seal_saved(f);
  }
};

bool is_peer(const std::string& library) { return library != "posebench"; }

// Every example spec of every peer whose traits say saveable (MethodTraits::saveable).
std::vector<std::string> saveable_peer_specs() {
  std::vector<std::string> specs;
  for (const MethodInfo& m : registered_methods())
    if (is_peer(m.library) && m.traits.saveable) specs.insert(specs.end(), m.traits.examples.begin(), m.traits.examples.end());
  return specs;
}

// Our composites with a peer as their sub-index: one per peer library, over its first saveable method.
std::vector<std::string> composites_over_peers() {
  std::vector<std::string> specs;
  std::set<std::string> libraries;
  for (const MethodInfo& m : registered_methods())
    if (is_peer(m.library) && m.traits.saveable && libraries.insert(m.library).second)
      specs.push_back("paired(groups=auto:2,sub=" + m.traits.examples.front() + ")");
  return specs;
}

TEST_F(PeersSaved, LoadedPeerIndexAnswersBitForBitLikeTheBuiltOne) {
  const std::vector<std::string> specs = saveable_peer_specs(), composites = composites_over_peers();
  ASSERT_GT(specs.size(), 1u);
  ASSERT_GE(composites.size(), 2u);  // hnswlib and FAISS
  // Memory is not compared: memory_bytes counts capacity, and FAISS's vectors grow with spare capacity
  // while building but are read from a file at their exact sizes.
  for (const auto* db : {db48_, db96_})
    for (const std::string& spec : specs) posebench::testing::expect_saved_round_trip(spec, *db, dir_, /*same_memory=*/false);
  for (const std::string& spec : composites) posebench::testing::expect_saved_round_trip(spec, *db48_, dir_, false);
}

TEST_F(PeersSaved, EveryPeerSavesExactlyWhenItsTraitsSaySo) {
  posebench::testing::expect_saveable_traits_hold(*db48_, is_peer);
}

TEST_F(PeersSaved, OtherBaseTruncatedAndCorruptFilesAreTheSameErrorsAsOurs) {
  const Matrix base = matrix(db48_->features);
  for (const std::string spec : {"hnswlib", "faiss-hnsw", "faiss-ivf(nlist=16)"}) {
    auto idx = make_index(spec);
    idx->build(base.view());
    const fs::path good = dir_ / "good.pbi", bad = dir_ / "bad.pbi";
    idx->save(good.string());
    const std::string bytes = read(good);

    Matrix changed = base;
    changed.values[777] += 0.001f;
    std::string e = error_of([&] { Index::load(good.string(), changed.view()); });
    EXPECT_NE(e.find(good.string()), std::string::npos) << spec << ": " << e;
    EXPECT_NE(e.find("different base"), std::string::npos) << spec << ": " << e;
    const Matrix fewer = take_rows(base, 0, base.rows - 1, 1);
    e = error_of([&] { Index::load(good.string(), fewer.view()); });
    EXPECT_NE(e.find("876 x 48 base"), std::string::npos) << spec << ": " << e;

    std::vector<std::size_t> cuts = {0, 12, 40, bytes.size() - 1};
    for (std::size_t c = 100; c < bytes.size(); c += bytes.size() / 11) cuts.push_back(c);
    for (std::size_t cut : cuts) {
      write(bad, bytes.substr(0, cut));
      e = error_of([&] { Index::load(bad.string(), base.view()); });
      EXPECT_NE(e.find(bad.string()), std::string::npos) << spec << " cut at " << cut << ": " << e;
      EXPECT_TRUE(e.find("truncated") != std::string::npos || e.find("not a posebench index") != std::string::npos)
          << spec << " cut at " << cut << ": " << e;
    }
    for (std::size_t at : {bytes.size() - 1, bytes.size() / 2, payload_offset(idx->spec()) + 9}) {
      std::string flipped = bytes;
      flipped[at] = static_cast<char>(flipped[at] ^ 0x10);
      write(bad, flipped);
      e = error_of([&] { Index::load(bad.string(), base.view()); });
      EXPECT_NE(e.find("corrupt"), std::string::npos) << spec << " flip at " << at << ": " << e;
    }
  }
}

TEST_F(PeersSaved, StateThatPassesTheChecksumButNotTheChecksIsAnError) {
  const Matrix base = matrix(db48_->features);
  const fs::path a = dir_ / "a.pbi", b = dir_ / "b.pbi", bad = dir_ / "bad.pbi";
  // Two specs of one length: A's header (spec, base) with B's payload and payload checksum.
  const auto splice = [&](const std::string& spec_a, const std::string& spec_b) {
    ASSERT_EQ(spec_a.size(), spec_b.size());
    auto ia = make_index(spec_a), ib = make_index(spec_b);
    ia->build(base.view());
    ib->build(base.view());
    ia->save(a.string());
    ib->save(b.string());
    const std::size_t at = payload_offset(ia->spec()) - 24;  // payload length, checksums, payload
    std::string spliced = read(a).substr(0, at) + read(b).substr(at);
    restamp(spliced, spec_a);
    write(bad, spliced);
  };
  splice("hnswlib(M=8)", "hnswlib(M=9)");
  std::string e = error_of([&] { Index::load(bad.string(), base.view()); });
  EXPECT_NE(e.find("link blocks"), std::string::npos) << e;
  splice("faiss-ivf(nlist=16)", "faiss-ivf(nlist=32)");
  e = error_of([&] { Index::load(bad.string(), base.view()); });
  EXPECT_NE(e.find("another kind or parameters"), std::string::npos) << e;
  splice("faiss-hnsw(M=16)", "faiss-hnsw(M=24)");
  e = error_of([&] { Index::load(bad.string(), base.view()); });
  EXPECT_NE(e.find("another kind or parameters"), std::string::npos) << e;

  // hnswlib: a neighbour id past the graph, then an entry point past it (payload: u64 link0, u64 link
  // size, i32 top level, u32 entry point, u64 count + the level-0 link blocks).
  auto h = make_index("hnswlib");
  h->build(base.view());
  h->save(a.string());
  const std::string spec = h->spec();
  const std::size_t p = payload_offset(spec);
  std::string edited = read(a);
  const std::uint32_t huge = 1u << 30;
  std::memcpy(edited.data() + p + 8 + 8 + 4 + 4 + 8 + 4, &huge, 4);  // point 0's first level-0 neighbour
  restamp(edited, spec);
  write(bad, edited);
  e = error_of([&] { Index::load(bad.string(), base.view()); });
  EXPECT_NE(e.find("neighbour id 1073741824 out of range"), std::string::npos) << e;
  edited = read(a);
  std::memcpy(edited.data() + p + 8 + 8 + 4, &huge, 4);
  restamp(edited, spec);
  write(bad, edited);
  e = error_of([&] { Index::load(bad.string(), base.view()); });
  EXPECT_NE(e.find("entry point"), std::string::npos) << e;

  // Found by tests/fuzz/fuzz_saved_peers: a point of level 0 listed as a neighbour at level 1 loaded, and
  // searchKnn read that point's (absent) level-1 list through a null pointer. Payload after the level-0
  // blocks: labels (u64 count + n u64), levels (u64 count + n i32), upper links (u64 count + bytes).
  {
    posebench::testing::SavedFile sf;
    ASSERT_TRUE(posebench::testing::parse_saved(read(a), sf));
    posebench::testing::PayloadCursor c{sf.payload};
    const auto link0 = c.pod<std::uint64_t>(), link_up = c.pod<std::uint64_t>();
    c.pod<std::int32_t>(), c.pod<std::uint32_t>();
    c.vec(1), c.vec(8);
    const std::size_t levels_at = c.vec(4) + 8;
    const std::size_t upper_at = c.vec(1) + 8;
    const auto n = static_cast<std::size_t>(base.rows);
    std::vector<std::int32_t> levels(n);
    std::memcpy(levels.data(), sf.payload.data() + levels_at, n * 4);
    std::size_t upper = 0, with_upper = n, level0 = n;
    for (std::size_t i = 0; i < n; ++i) {
      if (levels[i] >= 1 && with_upper == n) with_upper = i;
      if (levels[i] == 0 && level0 == n) level0 = i;
      if (with_upper == n) upper += std::size_t(levels[i]) * link_up;
    }
    ASSERT_LT(with_upper, n);
    ASSERT_LT(level0, n);
    (void)link0;
    const std::uint32_t one = 1, id = static_cast<std::uint32_t>(level0);
    std::memcpy(sf.payload.data() + upper_at + upper, &one, 4);      // point with_upper's level-1 list: 1 link,
    std::memcpy(sf.payload.data() + upper_at + upper + 4, &id, 4);   // to a point of level 0
    write(bad, posebench::testing::seal_saved(sf));
    e = error_of([&] { Index::load(bad.string(), base.view()); });
    EXPECT_NE(e.find("neighbour " + std::to_string(level0) + " of level 0 listed at level 1"), std::string::npos) << e;
  }

  // FAISS: bytes FAISS itself cannot read (its index type code, the first bytes after the length).
  auto f = make_index("faiss-ivf(nlist=16)");
  f->build(base.view());
  f->save(a.string());
  edited = read(a);
  const std::size_t q = payload_offset(f->spec()) + 8;
  edited[q] = 'X';
  restamp(edited, f->spec());
  write(bad, edited);
  e = error_of([&] { Index::load(bad.string(), base.view()); });
  EXPECT_NE(e.find("FAISS cannot read its index"), std::string::npos) << e;
  EXPECT_NE(e.find(bad.string()), std::string::npos) << e;
}

TEST(PeersSavedList, PeersWithoutSaveSaySo) {
  // FLANN, nanoflann and ANN build fast enough not to need it; they keep the default "no save/load":
  // every peer whose traits do not say saveable, at its first example spec.
  const Matrix base = random_matrix(200, 8, 3);
  int checked = 0;
  for (const MethodInfo& m : registered_methods()) {
    if (!is_peer(m.library) || m.traits.saveable) continue;
    ++checked;
    const std::string spec = m.traits.examples.front();
    auto idx = make_index(spec);
    idx->build(base.view());
    try {
      idx->save((fs::temp_directory_path() / "posebench-never-written.pbi").string());
      ADD_FAILURE() << spec << " saved";
    } catch (const SearchError& e) {
      EXPECT_NE(std::string(e.what()).find("no save/load"), std::string::npos) << spec << ": " << e.what();
    }
  }
  EXPECT_GE(checked, 3);  // FLANN, nanoflann and ANN at least
}

}  // namespace
