// Helpers shared by tests/test_search_*.cpp: seeded random matrices, a double-precision reference
// k-NN (independent of the SIMD kernel under test), result comparison by distance (ids may differ on
// ties), recall, and a loader for a real pose-feature slice.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <optional>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "search/index.h"
#include "search/recall.h"
#include "search/registry.h"
#include "search/simd.h"

namespace posebench::search::testing {

struct Matrix {
  std::vector<float> values;
  std::int64_t rows = 0, cols = 0;
  MatrixView view() const { return {values.data(), rows, cols}; }
};

/// Gaussian n × d matrix with a fixed seed.
inline Matrix random_matrix(std::int64_t n, std::int64_t d, std::uint32_t seed, float scale = 1.f) {
  Matrix m{std::vector<float>(static_cast<std::size_t>(n * d)), n, d};
  std::mt19937 rng(seed);
  std::normal_distribution<float> g(0.f, scale);
  for (auto& v : m.values) v = g(rng);
  return m;
}

/// Integer-grid matrix: many exact duplicates and equal distances (ties).
inline Matrix grid_matrix(std::int64_t n, std::int64_t d, std::uint32_t seed, int levels = 3) {
  Matrix m{std::vector<float>(static_cast<std::size_t>(n * d)), n, d};
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> u(0, levels - 1);
  for (auto& v : m.values) v = static_cast<float>(u(rng));
  return m;
}

}  // namespace posebench::search::testing

namespace posebench::search::simd {
inline void PrintTo(Level level, std::ostream* os) { *os << name(level); }  // gtest: names, not bytes
}  // namespace posebench::search::simd

namespace posebench::search::testing {

/// Every SIMD path, whether or not this CPU has it (tests skip the missing ones, saying so).
inline std::vector<simd::Level> every_simd_path() {
  return {simd::Level::Avx512, simd::Level::Avx2, simd::Level::Scalar};
}

/// Makes one SIMD path the active one for a test and puts the previous one back. In a fixture:
///   SetUp():    if (!path_.enter(level)) GTEST_SKIP() << path_.why_skipped();
///   TearDown(): path_.leave();
class SimdPathScope {
 public:
  bool enter(simd::Level level) {
    wanted_ = level;
    if (!simd::supported(level)) return false;
    previous_ = simd::level();
    simd::set_level(level);
    return true;
  }
  void leave() {
    if (previous_) simd::set_level(*previous_);
    previous_.reset();
  }
  std::string why_skipped() const {
    return std::string("this CPU cannot run the ") + simd::name(wanted_) + " SIMD path; not tested here";
  }

 private:
  simd::Level wanted_ = simd::Level::Scalar;
  std::optional<simd::Level> previous_;
};

struct Result {
  std::vector<std::int64_t> ids;
  std::vector<float> dists;
  int k = 0;
};

/// Double-precision reference: the k smallest true distances per query, ascending (+inf padding).
inline std::vector<double> reference_dists(const Matrix& base, const Matrix& q, int k) {
  std::vector<double> out(static_cast<std::size_t>(q.rows * k), INFINITY);
  std::vector<double> all(static_cast<std::size_t>(base.rows));
  for (std::int64_t i = 0; i < q.rows; ++i) {
    for (std::int64_t j = 0; j < base.rows; ++j) {
      double s = 0;
      for (std::int64_t c = 0; c < base.cols; ++c) {
        const double x = double(q.values[i * q.cols + c]) - base.values[j * base.cols + c];
        s += x * x;
      }
      all[j] = std::sqrt(s);
    }
    std::sort(all.begin(), all.end());
    for (int t = 0; t < k && t < base.rows; ++t) out[i * k + t] = all[t];
  }
  return out;
}

/// The first k columns of a reference computed for kmax >= k (saves recomputing it per k).
inline std::vector<double> prefix(const std::vector<double>& ref, int kmax, int k) {
  std::vector<double> out;
  for (std::size_t i = 0; i < ref.size() / static_cast<std::size_t>(kmax); ++i)
    out.insert(out.end(), ref.begin() + i * kmax, ref.begin() + i * kmax + k);
  return out;
}

inline Result run(const Index& index, const Matrix& q, int k, const QueryParams* params = nullptr,
                  SearchStats* stats = nullptr) {
  Result r{std::vector<std::int64_t>(static_cast<std::size_t>(q.rows * k)),
           std::vector<float>(static_cast<std::size_t>(q.rows * k)), k};
  index.search(q.view(), k, r.ids.data(), r.dists.data(), params, stats);
  return r;
}

/// Checks r against reference distances (relative tolerance for float rounding), that each returned
/// distance is the true distance of the returned id, ascending order, distinct ids, and -1/+inf padding.
inline void expect_exact(const Result& r, const std::vector<double>& ref, const Matrix& base, const Matrix& q,
                         const std::string& label) {
  const int k = r.k;
  for (std::int64_t i = 0; i < q.rows; ++i) {
    std::set<std::int64_t> seen;
    for (int t = 0; t < k; ++t) {
      const std::size_t at = static_cast<std::size_t>(i * k + t);
      const double want = ref[at];
      if (std::isinf(want)) {
        EXPECT_EQ(r.ids[at], kNoId) << label << " query " << i << " slot " << t;
        EXPECT_TRUE(std::isinf(r.dists[at])) << label << " query " << i << " slot " << t;
        continue;
      }
      ASSERT_GE(r.ids[at], 0) << label << " query " << i << " slot " << t;
      ASSERT_LT(r.ids[at], base.rows) << label;
      EXPECT_TRUE(seen.insert(r.ids[at]).second) << label << " duplicate id, query " << i;
      EXPECT_NEAR(r.dists[at], want, 1e-5 + 1e-5 * want) << label << " query " << i << " slot " << t;
      double s = 0;
      for (std::int64_t c = 0; c < base.cols; ++c) {
        const double x = double(q.values[i * q.cols + c]) - base.values[r.ids[at] * base.cols + c];
        s += x * x;
      }
      EXPECT_NEAR(r.dists[at], std::sqrt(s), 1e-5 + 1e-5 * want) << label << " dist of id, query " << i;
      if (t > 0) {
        EXPECT_LE(r.dists[at - 1], r.dists[at]) << label << " not ascending, query " << i;
      }
    }
  }
}

/// Tie-tolerant recall@k against reference distances `ref` (m × k), search/recall.h's definition.
inline double recall(const Result& r, const std::vector<double>& ref) {
  const std::int64_t m = static_cast<std::int64_t>(r.ids.size()) / r.k;
  return tie_tolerant_recall(r.dists.data(), r.ids.data(), m, r.k, ref.data(), r.k);
}

/// Rows [0, rows) of `m` and every `stride`-th row after, for building query sets out of a base.
/// Points along `clips` smooth random trajectories in 48-D (like the frames of mocap clips), `frames` per
/// clip, row = clip * frames + frame. `shift` moves every point along its trajectory (in frames: 0.5 gives
/// the points halfway between the unshifted ones), `offset` adds uniform noise of that scale off it.
inline Matrix trajectories(int clips, int frames, float shift, std::uint32_t seed, float offset = 0.f) {
  const Matrix dirs = random_matrix(clips * 3, 48, seed, 0.04f);
  const Matrix starts = random_matrix(clips, 48, seed + 1, 0.5f);
  const Matrix noise = random_matrix(static_cast<std::int64_t>(clips) * frames, 48, seed + 2, offset);
  Matrix m{std::vector<float>(static_cast<std::size_t>(clips * frames * 48)), static_cast<std::int64_t>(clips) * frames, 48};
  for (int c = 0; c < clips; ++c)
    for (int f = 0; f < frames; ++f)
      for (int j = 0; j < 48; ++j) {
        const float t = (f + shift) * 0.05f;
        const std::size_t i = static_cast<std::size_t>((c * frames + f) * 48 + j);
        m.values[i] = starts.values[c * 48 + j] + dirs.values[(c * 3) * 48 + j] * std::sin(t) * 8 +
                      dirs.values[(c * 3 + 1) * 48 + j] * std::cos(1.7f * t) * 8 + dirs.values[(c * 3 + 2) * 48 + j] * t +
                      noise.values[i];
      }
  return m;
}

/// A seeded method built twice from `spec` over 10 trajectories (trajectories(10, 100, 0, 5)) answers 60
/// shifted points of 2 of them (k = 5) bit for bit alike, with as many distance evaluations, and reports
/// the same memory: nothing in a build depends on anything but the spec and the data.
inline void expect_seeded_builds_agree(const std::string& spec) {
  const Matrix base = trajectories(10, 100, 0.f, 5), q = trajectories(2, 30, 0.3f, 5);
  auto a = make_index(spec), b = make_index(spec);
  a->build(base.view());
  b->build(base.view());
  SearchStats sa, sb;
  const Result ra = run(*a, q, 5, nullptr, &sa), rb = run(*b, q, 5, nullptr, &sb);
  EXPECT_EQ(ra.ids, rb.ids) << spec;
  EXPECT_EQ(ra.dists, rb.dists) << spec;
  EXPECT_EQ(sa.dist_evals, sb.dist_evals) << spec;
  EXPECT_EQ(a->memory_bytes(), b->memory_bytes()) << spec;
  EXPECT_GT(a->memory_bytes(), 0u) << spec;
}

inline Matrix take_rows(const Matrix& m, std::int64_t first, std::int64_t count, std::int64_t stride) {
  Matrix out{{}, 0, m.cols};
  for (std::int64_t i = first; i < m.rows && out.rows < count; i += stride) {
    out.values.insert(out.values.end(), m.values.begin() + i * m.cols, m.values.begin() + (i + 1) * m.cols);
    ++out.rows;
  }
  return out;
}

}  // namespace posebench::search::testing
