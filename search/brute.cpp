// brute: exact linear scan, the oracle every other method is tested against and the ground-truth
// engine of the data tools.
//
// Why it is fast: squared distances come 16 rows at a time from the active SIMD path's l2sq_rows16
// (search/simd.h; on AVX-512 a masked tail for any d and one transpose-reduce per 16 rows instead of a
// horizontal sum per row), computed
// directly as sum((x - q)^2) rather than |q|^2 - 2 q.x + |x|^2, which would be quicker in a GEMM but
// loses digits through cancellation; the values are bit-identical to l2sq's, so every exact method
// reports exactly brute force's distances. A batch is cut into tiles of kTile queries that walk the base together, so each base
// row is read from memory once per tile instead of once per query (the base of a 20k-frame database is
// 3.8 MB, larger than L2). Tiles are spread over OpenMP threads.
#include <algorithm>
#include <array>

#include "search/brute.h"
#include "search/common.h"
#include "search/registry.h"

namespace posebench::search {
namespace {

constexpr int kTile = 8;

struct BruteQueryParams final : QueryParams {
  int threads = 0;  // 0: OpenMP default
};

class BruteIndex final : public Index {
 public:
  std::string spec() const override { return "brute"; }

  void build(MatrixView base) override {
    detail::validate_base(base, "brute");
    base_ = base;
  }

  void search(MatrixView queries, int k, std::int64_t* ids, float* dists, const QueryParams* params,
              SearchStats* stats) const override {
    detail::validate_queries(queries, base_.rows, base_.cols, k, ids, dists, "brute");
    const int threads = detail::params_or(params, BruteQueryParams{}, "brute").threads;
    const std::int64_t m = queries.rows, n = base_.rows, d = base_.cols;
    const std::int64_t tiles = (m + kTile - 1) / kTile;
    detail::for_each_query(tiles, threads, stats, [&](std::int64_t t, SearchStats& local) {
      const std::int64_t q0 = t * kTile, q1 = std::min(m, q0 + kTile);
      const int nq = static_cast<int>(q1 - q0);
      std::array<detail::TopK, kTile> tops{detail::TopK(k), detail::TopK(k), detail::TopK(k), detail::TopK(k),
                                           detail::TopK(k), detail::TopK(k), detail::TopK(k), detail::TopK(k)};
      std::array<float, kTile> worst;
      worst.fill(kNoDistance);
      alignas(64) float d16[kTile * 16];
      const simd::Kernels& kern = simd::kernels();
      std::int64_t i = 0;
      for (; i + 16 <= n; i += 16) {  // 16 rows at a time: one transpose-reduce per 16 distances
        const float* x = base_.row(i);
        kern.l2sq_tile16(queries.row(q0), d, nq, x, d, d, d16);  // the tile's queries against these rows
        for (int j = 0; j < nq; ++j)
          for (int r = 0; r < 16; ++r)
            if (d16[j * 16 + r] < worst[j]) {  // rows come in ascending id, so an equal distance never displaces
              tops[j].push(d16[j * 16 + r], i + r);
              worst[j] = tops[j].worst();
            }
      }
      for (; i < n; ++i) {
        const float* x = base_.row(i);
        for (int j = 0; j < nq; ++j) {
          const float d2 = kern.l2sq(queries.row(q0 + j), x, d);
          if (d2 < worst[j]) {
            tops[j].push(d2, i);
            worst[j] = tops[j].worst();
          }
        }
      }
      for (int j = 0; j < nq; ++j) tops[j].write(ids + (q0 + j) * k, dists + (q0 + j) * k);
      local.dist_evals += static_cast<std::uint64_t>(n) * nq;
      detail::touch(local, base_.data, sizeof(float) * static_cast<std::size_t>(n * d));
      local.nodes_visited += static_cast<std::uint64_t>(n) * nq;
    });
  }

  std::unique_ptr<QueryParams> make_query_params(const ParamMap& given) const override {
    const ParamMap p = detail::query_params_with_defaults("brute", given);
    auto out = std::make_unique<BruteQueryParams>();
    out->threads = detail::parse_threads(p, "brute");
    return out;
  }

  std::size_t memory_bytes() const override { return 0; }  // nothing beyond the base itself
  std::int64_t size() const override { return base_.rows; }
  std::int64_t dim() const override { return base_.cols; }

 private:
  MatrixView base_;
};

}  // namespace

void exact_knn(MatrixView base, MatrixView queries, int k, std::int64_t* ids, float* dists) {
  BruteIndex index;
  index.build(base);
  index.search(queries, k, ids, dists, nullptr, nullptr);
}

POSEBENCH_REGISTER_INDEX(MethodInfo{
    "brute", "posebench",
    "exact linear scan (AVX-512/AVX2 squared-distance kernel, query tiles, OpenMP over tiles); the oracle",
    {detail::threads_param(BruteQueryParams{}.threads)},
    [](const ParamMap&) -> std::unique_ptr<Index> { return std::make_unique<BruteIndex>(); },
    MethodTraits::always_exact({"brute"})});

}  // namespace posebench::search
