// Streams (Index::open_stream): every answer of a warm stream must be bit-identical (ids, distances,
// tie order) to the index's own cold search() and to cold kdtree, over synthetic random walks, streams
// that jump (no coherence), restarts between streams, real pose streams from the `tiny` database, and
// a tie-heavy grid; plus the stream's errors (k larger than the base, NaN queries, before build()).
#include <cmath>
#include <random>
#include <thread>

#include "search/simd.h"
#include "tests/search_testing.h"
#include "tests/tiny_database_testing.h"

using namespace posebench::search;
using namespace posebench::search::testing;

namespace {

// The warm methods and one cold-default method (brute has no warm start: the default must work too).
const std::vector<std::string> kStreamSpecs = {"kdtree", "bbd(eps=0)", "kdtree(leaf=1)", "bbd(leaf=1,pcs=2,eps=0)",
                                               "kdtree(codes=f16)", "brute"};

struct StreamRun {
  Result r;
  SearchStats stats;
};

// Answers rows [starts[i], starts[i+1]) of q as stream i (reset between streams).
StreamRun run_stream(const Index& index, const Matrix& q, int k, const std::vector<std::int64_t>& starts,
                     const QueryParams* params = nullptr, StreamOptions opts = {}) {
  StreamRun out{{std::vector<std::int64_t>(static_cast<std::size_t>(q.rows * k)),
                 std::vector<float>(static_cast<std::size_t>(q.rows * k)), k},
                {}};
  auto s = index.open_stream(k, params, opts);
  std::size_t next_start = 0;
  for (std::int64_t i = 0; i < q.rows; ++i) {
    if (next_start < starts.size() && starts[next_start] == i) {
      s->reset();
      ++next_start;
    }
    s->next(q.values.data() + i * q.cols, out.r.ids.data() + i * k, out.r.dists.data() + i * k, &out.stats);
  }
  return out;
}

void expect_identical(const Result& got, const Result& want, const std::string& label) {
  ASSERT_EQ(got.ids.size(), want.ids.size()) << label;
  for (std::size_t i = 0; i < got.ids.size(); ++i) {
    ASSERT_EQ(got.ids[i], want.ids[i]) << label << " query " << i / got.k << " rank " << i % got.k;
    ASSERT_EQ(got.dists[i], want.dists[i]) << label << " query " << i / got.k << " rank " << i % got.k;
  }
}

// n points along `clips` random walks (like clips of frames) in d dims; steps of `step` per coordinate.
Matrix walk_base(int clips, int len, std::int64_t d, float step, std::uint32_t seed) {
  Matrix m{std::vector<float>(static_cast<std::size_t>(clips * len * d)), std::int64_t(clips) * len, d};
  std::mt19937 rng(seed);
  std::normal_distribution<float> g(0.f, 1.f);
  for (int c = 0; c < clips; ++c) {
    std::vector<float> x(static_cast<std::size_t>(d));
    for (auto& v : x) v = g(rng);
    for (int t = 0; t < len; ++t) {
      for (std::int64_t j = 0; j < d; ++j) {
        x[j] += step * g(rng);
        m.values[(std::int64_t(c) * len + t) * d + j] = x[j];
      }
    }
  }
  return m;
}

// Compares every stream spec against its own cold search and cold kdtree, for k in {1, 10}.
void check_streams(const Matrix& base, const Matrix& q, const std::vector<std::int64_t>& starts,
                   const std::string& what, std::uint64_t* warm_kdtree_k10 = nullptr) {
  auto kd = make_index("kdtree");
  kd->build(base.view());
  for (int k : {1, 10}) {
    const Result cold_kd = run(*kd, q, k);
    for (const std::string& spec : kStreamSpecs) {
      auto index = make_index(spec);
      index->build(base.view());
      const auto qp = index->make_query_params(parse_spec(spec).query);
      const std::string label = what + " " + spec + " k=" + std::to_string(k);
      const StreamRun warm = run_stream(*index, q, k, starts, qp.get());
      expect_identical(warm.r, run(*index, q, k, qp.get()), label + " vs its cold search");
      expect_identical(warm.r, cold_kd, label + " vs cold kdtree");
      EXPECT_LE(warm.stats.warm_queries, static_cast<std::uint64_t>(q.rows)) << label;
      if (spec == "brute") {
        EXPECT_EQ(warm.stats.warm_queries, 0u) << label;  // no warm start: the cold default
      }
      if (spec == "kdtree" && k == 10 && warm_kdtree_k10) *warm_kdtree_k10 = warm.stats.warm_queries;
      // Without kinetic bounds every warm query is a seeded tree walk: identical too, never "warm".
      StreamOptions walk_opts;
      walk_opts.kinetic = false;
      const StreamRun walked = run_stream(*index, q, k, starts, qp.get(), walk_opts);
      expect_identical(walked.r, cold_kd, label + " kinetic=false");
      EXPECT_EQ(walked.stats.warm_queries, 0u) << label;
      // warm = false answers every query cold, identically.
      StreamOptions cold_opts;
      cold_opts.warm = false;
      const StreamRun forced = run_stream(*index, q, k, starts, qp.get(), cold_opts);
      expect_identical(forced.r, cold_kd, label + " warm=false");
      EXPECT_EQ(forced.stats.warm_queries, 0u) << label;
    }
  }
}

TEST(Stream, RandomWalksWithRestartsMatchColdSearch) {
  const Matrix base = walk_base(40, 100, 48, 0.05f, 11);
  // Three query streams (restarts between them): slow walks from base-like starting points.
  Matrix q = walk_base(3, 120, 48, 0.02f, 12);
  std::uint64_t warm = 0;
  check_streams(base, q, {0, 120, 240}, "random walk", &warm);
  // The warm path must actually be taken on a coherent stream (else this test proves nothing about it);
  // observed: most queries of these slow walks are warm.
  EXPECT_GT(warm, q.rows / 4) << "warm queries of kdtree at k=10";
}

TEST(Stream, WalksWithManySmallStepsAndOddDims) {
  for (std::int64_t d : {3, 17}) {
    const Matrix base = walk_base(10, 200, d, 0.1f, std::uint32_t(20 + d));
    const Matrix q = walk_base(2, 150, d, 0.01f, std::uint32_t(30 + d));
    check_streams(base, q, {0, 150}, "d=" + std::to_string(d));
  }
}

TEST(Stream, JumpingStreamsStayExact) {
  // No coherence at all: every query is an independent Gaussian point, some far outside the base.
  const Matrix base = random_matrix(3000, 48, 41);
  Matrix q = random_matrix(200, 48, 42);
  for (std::int64_t i = 0; i < q.rows; i += 7)
    for (std::int64_t j = 0; j < q.cols; ++j) q.values[i * q.cols + j] *= 6.f;
  check_streams(base, q, {0}, "jumping");
  // A coherent walk interrupted by jumps (a teleport mid-stream) without a reset.
  Matrix w = walk_base(1, 300, 48, 0.02f, 43);
  for (std::int64_t i = 100; i < 300; i += 50)
    for (std::int64_t j = 0; j < w.cols; ++j) w.values[i * w.cols + j] += 3.f;
  check_streams(walk_base(30, 100, 48, 0.05f, 44), w, {0}, "walk with jumps");
}

TEST(Stream, WalksWithJumpsOfEverySizeStayExact) {
  // The kinetic bounds must survive steps of every size without a reset: small ones (warm), ones near
  // the k-th distance (warm, most bounds measured again), and jumps beyond twice it (answered cold,
  // the bounds kept and decayed by the jump for the warm queries after it).
  const Matrix base = walk_base(60, 100, 48, 0.05f, 71);
  Matrix w = walk_base(1, 400, 48, 0.01f, 72);
  std::mt19937 rng(73);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  // Every 20th query is displaced by a random offset of one of four sizes (and the next one steps
  // back onto the walk): two steps of that size each time.
  const std::vector<float> sizes = {0.05f, 0.3f, 3.f, 100.f};
  for (std::int64_t i = 20; i < w.rows; i += 20)
    for (std::int64_t j = 0; j < w.cols; ++j)
      w.values[i * w.cols + j] += sizes[static_cast<std::size_t>(i / 20) % sizes.size()] * (u(rng) - 0.5f);
  std::uint64_t warm = 0;
  check_streams(base, w, {0}, "walk with jumps of every size", &warm);
  EXPECT_GT(warm, w.rows / 2) << "most of a coherent walk is warm";  // observed: all but the jumps
  EXPECT_LT(warm, static_cast<std::uint64_t>(w.rows - 1)) << "the biggest jumps must be answered cold";
}

TEST(Stream, CodedBlockBoundsStayExactOnAwkwardData) {
  // The warm bounds hold the base as 8-bit codes on each block's box, with an error bound per block.
  // Data that strains them: a large common offset (coordinates near 300, steps of 0.01: the decoding
  // rounds at a few 1e-5), constant columns (boxes of zero width), every row twice (ties at every
  // distance, zero distances when a query replays a base row), and d = 2 (fewer axes than the
  // stream keeps).
  for (std::int64_t d : {48, 2}) {
    const Matrix walk = walk_base(20, 60, d, 0.01f, std::uint32_t(81 + d));
    Matrix base{std::vector<float>(walk.values.size() * 2), walk.rows * 2, d};
    for (std::int64_t i = 0; i < walk.rows; ++i)
      for (int copy = 0; copy < 2; ++copy)
        for (std::int64_t j = 0; j < d; ++j) {
          const float v = j >= 10 && j < 16 ? 0.5f : walk.values[i * d + j] + 300.f;
          base.values[((2 * i + copy) * d) + j] = v;
        }
    // Stream 1: a slow walk near the base; stream 2: base rows replayed in order (exact hits, ties).
    Matrix q = walk_base(1, 150, d, 0.002f, std::uint32_t(91 + d));
    for (std::int64_t i = 0; i < q.rows; ++i)
      for (std::int64_t j = 0; j < d; ++j) {
        float& v = q.values[i * d + j];
        v = j >= 10 && j < 16 ? 0.5f : v + 300.f;
      }
    q.values.insert(q.values.end(), base.values.begin() + 40 * d, base.values.begin() + 140 * d);
    q.rows += 100;
    std::uint64_t warm = 0;
    check_streams(base, q, {0, 150}, "awkward data d=" + std::to_string(d), &warm);
    EXPECT_GT(warm, q.rows / 2) << "d=" << d;  // observed: 247 (d = 48) and 240 (d = 2) of 250
  }
}

TEST(Stream, HeldPosesAndFarQueriesStayExact) {
  // A scan measures points on its block's integer grid (one step per block, the query's grid position
  // rounded and clamped), so strain the grid: poses held for 150 frames (whole blocks of one repeated
  // point: no width, the smallest step), a base in millimetres (steps of tens of units), and streams that
  // walk from the base out to hundreds of k-th distances away (grid positions far beyond the clamp).
  for (float scale : {1.f, 1000.f}) {
    Matrix base = walk_base(12, 100, 48, 0.05f, 101);
    for (int held = 0; held < 3; ++held) {
      const std::vector<float> row(base.values.begin() + held * 100 * 48, base.values.begin() + (held * 100 + 1) * 48);
      for (int t = 0; t < 150; ++t) base.values.insert(base.values.end(), row.begin(), row.end());
      base.rows += 150;
    }
    for (float& v : base.values) v *= scale;
    // Stream 1: from the first held pose outwards, steps growing from 0.01 to 0.5 (scaled);
    // stream 2: the held pose itself, then small steps around it.
    Matrix q{std::vector<float>(), 0, 48};
    std::vector<float> x(base.values.begin() + 1200 * 48, base.values.begin() + 1201 * 48);
    std::mt19937 rng(102);
    std::normal_distribution<float> g(0.f, 1.f);
    for (int t = 0; t < 200; ++t) {
      for (float& v : x) v += scale * (0.01f + 0.5f * static_cast<float>(t) / 200.f) * 0.2f * (1.f + 0.1f * g(rng));
      q.values.insert(q.values.end(), x.begin(), x.end());
    }
    std::vector<float> y(base.values.begin() + 1350 * 48, base.values.begin() + 1351 * 48);
    for (int t = 0; t < 100; ++t) {
      if (t > 0)
        for (float& v : y) v += scale * 0.002f * g(rng);
      q.values.insert(q.values.end(), y.begin(), y.end());
    }
    q.rows = 300;
    std::uint64_t warm = 0;
    check_streams(base, q, {0, 200}, "held poses, scale " + std::to_string(scale), &warm);
    EXPECT_GT(warm, q.rows / 2) << "scale " << scale;  // observed: 297 of 300 at both scales
  }
}

TEST(Stream, StreamsOfOneIndexShareItsBoundsAndStayIndependent) {
  // Every warm stream of an index reads the bounds the first one built; each keeps its own keys. Two
  // streams interleaved query by query, two on threads at once, and a stream opened after the index
  // was rebuilt on another base (which must not read the old base's bounds) all match cold kdtree.
  const Matrix base = walk_base(30, 100, 48, 0.05f, 111);
  const Matrix w1 = walk_base(1, 150, 48, 0.01f, 112), w2 = walk_base(1, 150, 48, 0.01f, 113);
  for (const std::string spec : {"kdtree", "bbd(eps=0)"}) {
    auto index = make_index(spec);
    index->build(base.view());
    auto kd = make_index("kdtree");
    kd->build(base.view());
    const int k = 10;
    const Result want1 = run(*kd, w1, k), want2 = run(*kd, w2, k);
    const auto qp = index->make_query_params(parse_spec(spec).query);
    {
      auto s1 = index->open_stream(k, qp.get()), s2 = index->open_stream(k, qp.get());
      Result got1{std::vector<std::int64_t>(want1.ids.size()), std::vector<float>(want1.dists.size()), k};
      Result got2 = got1;
      SearchStats st1, st2;
      for (std::int64_t i = 0; i < w1.rows; ++i) {
        s1->next(w1.values.data() + i * 48, got1.ids.data() + i * k, got1.dists.data() + i * k, &st1);
        s2->next(w2.values.data() + i * 48, got2.ids.data() + i * k, got2.dists.data() + i * k, &st2);
      }
      expect_identical(got1, want1, spec + " interleaved stream 1");
      expect_identical(got2, want2, spec + " interleaved stream 2");
      EXPECT_GT(st1.warm_queries + st2.warm_queries, static_cast<std::uint64_t>(w1.rows)) << spec;
    }
    {
      std::vector<StreamRun> runs(2);
      std::thread t1([&] { runs[0] = run_stream(*index, w1, k, {0}, qp.get()); });
      std::thread t2([&] { runs[1] = run_stream(*index, w2, k, {0}, qp.get()); });
      t1.join();
      t2.join();
      expect_identical(runs[0].r, want1, spec + " thread 1");
      expect_identical(runs[1].r, want2, spec + " thread 2");
    }
    // Rebuilt on another base: a new stream answers for that base.
    const Matrix other = walk_base(30, 100, 48, 0.05f, 114);
    index->build(other.view());
    kd->build(other.view());
    expect_identical(run_stream(*index, w1, k, {0}, qp.get()).r, run(*kd, w1, k), spec + " after rebuild");
  }
}

TEST(Stream, TiesOnAGridKeepColdTieOrder) {
  // Integer grid: many equal distances; the stream must return the same ids in the same order.
  const Matrix base = grid_matrix(2000, 8, 51);
  Matrix q = grid_matrix(150, 8, 52);
  for (std::int64_t i = 1; i < q.rows; ++i)  // make the stream coherent: each query one grid step on
    for (std::int64_t j = 0; j < q.cols; ++j) q.values[i * q.cols + j] = q.values[(i - 1) * q.cols + j] + (j == i % 8 ? 1.f : 0.f) * ((i / 8) % 2 ? -1.f : 1.f);
  check_streams(base, q, {0}, "grid ties");
  // Queries equal to base rows (distance 0, duplicates in the base).
  Matrix same{std::vector<float>(base.values.begin(), base.values.begin() + 300 * 8), 300, 8};
  check_streams(base, same, {0, 100}, "base rows");
}

TEST(Stream, Errors) {
  const Matrix base = random_matrix(50, 48, 61);
  for (const std::string& spec : kStreamSpecs) {
    auto unbuilt = make_index(spec);
    EXPECT_THROW(unbuilt->open_stream(10), SearchError) << spec;
    auto index = make_index(spec);
    index->build(base.view());
    const auto qp = index->make_query_params(parse_spec(spec).query);
    try {
      index->open_stream(51, qp.get());
      ADD_FAILURE() << spec << ": k > n accepted";
    } catch (const SearchError& e) {
      EXPECT_NE(std::string(e.what()).find("exceeds the 50 points"), std::string::npos) << e.what();
    }
    EXPECT_THROW(index->open_stream(0, qp.get()), SearchError) << spec;
    // NaN mid-stream: a clear error, then the stream goes on, still exact.
    const Matrix q = walk_base(1, 30, 48, 0.01f, 62);
    auto s = index->open_stream(5, qp.get());
    std::vector<std::int64_t> ids(5), want_ids(5);
    std::vector<float> dists(5), want_d(5);
    for (int i = 0; i < 30; ++i) {
      const float* row = q.values.data() + i * 48;
      if (i == 12) {
        std::vector<float> bad_row(row, row + 48);
        bad_row[7] = NAN;
        try {
          s->next(bad_row.data(), ids.data(), dists.data());
          ADD_FAILURE() << spec << ": NaN query accepted";
        } catch (const SearchError& e) {
          EXPECT_NE(std::string(e.what()).find("column 7 is NaN"), std::string::npos) << e.what();
        }
      }
      s->next(row, ids.data(), dists.data());
      index->search({row, 1, 48}, 5, want_ids.data(), want_d.data(), qp.get());
      EXPECT_EQ(ids, want_ids) << spec << " query " << i;
      EXPECT_EQ(dists, want_d) << spec << " query " << i;
    }
  }
}

// Real pose streams: the tiny database's held-out frames in (clip, frame) order, i.e. consecutive
// frames of held-out clips, one stream per clip; and base clips replayed as queries.
class RealStreams : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    std::vector<posebench::data::PoseDatabase*> dbs;
    skip_ = posebench::testing::load_tiny_databases("stream-test", {0.0}, dbs);
    if (skip_.empty()) db_ = dbs[0];
  }
  static void TearDownTestSuite() { delete db_; }
  void SetUp() override {
    if (!skip_.empty()) GTEST_SKIP() << skip_;
  }
  static inline posebench::data::PoseDatabase* db_ = nullptr;
  static inline std::string skip_;
};

TEST_F(RealStreams, HeldOutClipsInFrameOrderMatchColdKdtree) {
  const auto& qs = db_->query_set("heldout");
  std::vector<std::int64_t> order(static_cast<std::size_t>(qs.queries.rows));
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](std::int64_t a, std::int64_t b) {
    return std::pair(qs.frames(a, 0), qs.frames(a, 1)) < std::pair(qs.frames(b, 0), qs.frames(b, 1));
  });
  Matrix q{std::vector<float>(qs.queries.data.size()), qs.queries.rows, qs.queries.cols};
  std::vector<std::int64_t> starts;
  for (std::size_t i = 0; i < order.size(); ++i) {
    std::copy(qs.queries.row(order[i]), qs.queries.row(order[i]) + q.cols, q.values.begin() + i * q.cols);
    if (i == 0 || qs.frames(order[i], 0) != qs.frames(order[i - 1], 0)) starts.push_back(std::int64_t(i));
  }
  ASSERT_GT(q.rows, 20);  // tiny holds 36 held-out frames
  const Matrix base{db_->features.data, db_->features.rows, db_->features.cols};
  check_streams(base, q, starts, "tiny held-out");
}

TEST_F(RealStreams, BaseClipsReplayedAsStreams) {
  const Matrix base{db_->features.data, db_->features.rows, db_->features.cols};
  std::vector<std::int64_t> starts;
  for (std::int64_t i = 0; i < db_->frames.rows; ++i)
    if (i == 0 || db_->frames(i, 0) != db_->frames(i - 1, 0)) starts.push_back(i);
  std::uint64_t warm = 0;
  check_streams(base, base, starts, "tiny base replay", &warm);
  EXPECT_GT(warm, 0u);
}

// The kinetic stream's inner loops come in an AVX2 set and a scalar one (search/stream.cpp, chosen per
// stream from the active SIMD path): on every path this CPU supports a stream must answer as that
// path's cold search does, and the scalar path must find the best path's neighbours. (ctest
// `search_stream_scalar` runs this whole suite under POSEBENCH_SIMD=scalar too.)
TEST(Stream, EveryPathAnswersAsItsColdSearchAndScalarAgreesWithTheBest) {
  struct LevelGuard {
    simd::Level saved = simd::level();
    ~LevelGuard() { simd::set_level(saved); }
  } guard;
  // d = 48 and 17 (the stream pads to whole registers of 8 axes).
  for (std::int64_t d : {48, 17}) {
    const Matrix base = walk_base(30, 80, d, 0.05f, std::uint32_t(5 + d));
    const Matrix q = walk_base(2, 150, d, 0.01f, std::uint32_t(6 + d));
    std::vector<std::vector<std::int64_t>> ids_by_level;
    for (simd::Level level : simd::supported_levels()) {
      simd::set_level(level);
      const std::string label = std::string(simd::name(level)) + " d=" + std::to_string(d);
      auto index = make_index("kdtree");
      index->build(base.view());
      const StreamRun warm = run_stream(*index, q, 10, {0, 150});
      expect_identical(warm.r, run(*index, q, 10), label + " vs its cold search");
      // The kinetic path ran, not only cold searches; observed: all but each stream's first query.
      EXPECT_GT(warm.stats.warm_queries, static_cast<std::uint64_t>(q.rows / 2)) << label;
      ids_by_level.push_back(warm.r.ids);
    }
    // Paths sum distances in different orders (last bits), but these random walks have no near-ties.
    EXPECT_EQ(ids_by_level.back(), ids_by_level.front()) << "scalar vs " << simd::name(simd::supported_levels()[0]);
  }
}

}  // namespace
