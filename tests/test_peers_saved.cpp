// Saved indexes of the peer adapters (hnswlib, FAISS) through Index::save / Index::load and our file
// header (search/saved.h), on the real `tiny` database: a loaded peer index answers bit for bit like the
// one that was saved, at several query parameters and k; another base, a truncated or flipped file is the
// same SearchError as for our own methods; state that passes the checksum but does not fit the spec or
// the base (a spliced or hand-edited file) is an error naming the problem, never a crash.
#include <cstring>
#include <filesystem>
#include <fstream>

#include "search/registry.h"
#include "search/saved.h"
#include "tests/search_testing.h"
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
  // order 4, spec length 8 + spec, rows 8, cols 8, base checksum 8, payload length 8, payload checksum 8).
  static std::size_t payload_offset(const std::string& spec) { return 64 + spec.size(); }
  // Re-stamps the payload checksum after an edit, so the edit reaches the method's own checks.
  static void restamp(std::string& file, const std::string& spec) {
    const std::size_t at = payload_offset(spec);
    const std::uint64_t sum = checksum64(file.data() + at, file.size() - at);
    std::memcpy(file.data() + at - 8, &sum, 8);
  }
};

// Every saveable peer kind, with parameters off their defaults, and the query parameters to try.
const std::vector<std::pair<std::string, std::vector<ParamMap>>> kSaveablePeers = {
    {"hnswlib", {{{"ef", "16"}}, {{"ef", "128"}}}},
    {"hnswlib(M=6,ef_construction=40,order=id,seed=7)", {{{"ef", "10"}}, {{"ef", "64"}}}},
    {"faiss-hnsw(M=16,ef_construction=40)", {{{"ef_search", "16"}}, {{"ef_search", "128"}}}},
    {"faiss-ivf(nlist=16)", {{{"nprobe", "1"}}, {{"nprobe", "4"}}}},
    {"faiss-flat", {{}}},
    {"faiss-lsh(nbits=64)", {{{"k_factor", "4"}}}},
    {"decoupled(sub=hnswlib(M=8))", {{}}},
    {"paired(groups=auto:2,sub=faiss-ivf(nlist=8))", {{}, {{"kj", "8"}}}},
};

TEST_F(PeersSaved, LoadedPeerIndexAnswersBitForBitLikeTheBuiltOne) {
  for (const auto* db : {db48_, db96_}) {
    const Matrix base = matrix(db->features);
    for (const auto& [spec, param_sets] : kSaveablePeers) {
      auto built = make_index(spec);
      built->build(base.view());
      const fs::path file = dir_ / "peer.pbi";
      built->save(file.string());
      auto loaded = Index::load(file.string(), base.view());
      EXPECT_EQ(loaded->spec(), built->spec());
      EXPECT_EQ(loaded->size(), built->size());
      EXPECT_EQ(loaded->dim(), built->dim());
      // Saved again, the loaded index writes the same bytes (FAISS's efSearch is not part of them).
      const fs::path again = dir_ / "again.pbi";
      loaded->save(again.string());
      EXPECT_EQ(read(file), read(again)) << spec;
      for (const std::string set : {"heldout", "perturbed"}) {
        const Matrix q = matrix(db->query_set(set).queries);
        for (const ParamMap& given : param_sets) {
          ParamMap qp = parse_spec(spec).query;
          for (const auto& [k, v] : given) qp[k] = v;
          const auto p1 = built->make_query_params(qp);
          const auto p2 = loaded->make_query_params(qp);
          for (int k : {1, 10, 100})
            posebench::testing::expect_same_results(run(*built, q, k, p1.get()), run(*loaded, q, k, p2.get()),
                        spec + " d=" + std::to_string(base.cols) + " " + set + " k=" + std::to_string(k));
        }
      }
    }
  }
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
    const std::size_t at = payload_offset(ia->spec()) - 16;  // payload length, checksum, payload
    write(bad, read(a).substr(0, at) + read(b).substr(at));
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
  // FLANN, nanoflann and ANN build fast enough not to need it; they keep the default "no save/load".
  const Matrix base = random_matrix(200, 8, 3);
  for (const std::string spec : {"flann-kdtree", "nanoflann", "ann-kd"}) {
    auto idx = make_index(spec);
    idx->build(base.view());
    try {
      idx->save((fs::temp_directory_path() / "posebench-never-written.pbi").string());
      ADD_FAILURE() << spec << " saved";
    } catch (const SearchError& e) {
      EXPECT_NE(std::string(e.what()).find("no save/load"), std::string::npos) << spec << ": " << e.what();
    }
  }
}

}  // namespace
