// Peer: motion matching's search as in Daniel Holden's open Motion-Matching code (database.h), written here
// from its published description, not copied: brute force over the frames, pruned by two levels of
// axis-aligned bounding boxes over runs of consecutive frames.
//
// Spec: mm-aabb(small=16, large=64 ; threads query). large must be a multiple of small.
// Search: for each run of `large` consecutive rows (in row order, as Holden's loops go), the squared
//       distance from the query to the run's box (per dimension, how far the query lies outside
//       [min, max]) is a lower bound on every row inside; a box whose bound reaches the current k-th best
//       is skipped. Inside, the same for each run of `small` rows; then each row's squared distance is
//       accumulated dimension by dimension and abandoned as soon as it reaches the k-th best (Holden's
//       early out). Exact: a row is skipped only when a lower bound proves it cannot enter the k best.
//       Holden's keeps the single best (k = 1); this keeps the k best.
// Why in posebench: it is the exact search game motion matching ships; our trees are measured against it
//       on motion-matching features (docs/benchmarks.md).
// Data: the boxes (2 × d floats per small and per large run) are its own; rows are read from the caller's
//       base in place (the Index lifetime contract: the base must outlive the index).
// Stats: nodes_visited = boxes whose bound was computed; dist_evals = rows whose distance was started.
// Threads: search is const; a batch is spread over OpenMP threads by the search core's for_each_query.
#include "bench/peers/peer_common.h"

namespace posebench::peers {
namespace {

struct AabbQueryParams final : QueryParams {
  int threads = 0;
};

class MmAabbIndex final : public search::Index {
 public:
  explicit MmAabbIndex(const ParamMap& p)
      : small_(positive_int(p, "small", "mm-aabb")), large_(positive_int(p, "large", "mm-aabb")) {
    if (large_ % small_ != 0)
      throw SearchError("mm-aabb: large (" + std::to_string(large_) + ") must be a multiple of small (" +
                        std::to_string(small_) + ")");
  }

  std::string spec() const override {
    return "mm-aabb(small=" + std::to_string(small_) + ",large=" + std::to_string(large_) + ")";
  }

  void build(MatrixView base) override {
    search::detail::validate_base(base, "mm-aabb");
    base_ = base;
    boxes(small_, small_lo_, small_hi_);
    boxes(large_, large_lo_, large_hi_);
  }

  void search(MatrixView queries, int k, std::int64_t* ids, float* dists, const QueryParams* params,
              SearchStats* stats) const override {
    search::detail::validate_queries(queries, size(), dim(), k, ids, dists, "mm-aabb");
    const auto& p = params_or(params, defaults_, "mm-aabb");
    search::detail::for_each_query(queries.rows, p.threads, stats, [&](std::int64_t q, SearchStats& local) {
      search_one(queries.row(q), k, ids + q * k, dists + q * k, local);
    });
  }

  std::unique_ptr<QueryParams> make_query_params(const ParamMap& given) const override {
    const ParamMap p = search::detail::query_params_with_defaults("mm-aabb", given);
    auto out = std::make_unique<AabbQueryParams>();
    out->threads = parse_threads(p, "mm-aabb");
    return out;
  }

  std::size_t memory_bytes() const override {
    return (small_lo_.capacity() + small_hi_.capacity() + large_lo_.capacity() + large_hi_.capacity()) * sizeof(float);
  }
  std::int64_t size() const override { return base_.rows; }
  std::int64_t dim() const override { return base_.cols; }

 private:
  // Per run of `run` consecutive rows: the per-dimension minimum and maximum (the last run may be shorter).
  void boxes(int run, std::vector<float>& lo, std::vector<float>& hi) const {
    const std::int64_t n = base_.rows, d = base_.cols, runs = (n + run - 1) / run;
    lo.assign(static_cast<std::size_t>(runs * d), 0.f);
    hi.assign(static_cast<std::size_t>(runs * d), 0.f);
    for (std::int64_t b = 0; b < runs; ++b) {
      float* l = lo.data() + b * d;
      float* h = hi.data() + b * d;
      std::copy(base_.row(b * run), base_.row(b * run) + d, l);
      std::copy(base_.row(b * run), base_.row(b * run) + d, h);
      for (std::int64_t i = b * run + 1; i < std::min(n, (b + 1) * run); ++i)
        for (std::int64_t j = 0; j < d; ++j) {
          l[j] = std::min(l[j], base_.row(i)[j]);
          h[j] = std::max(h[j], base_.row(i)[j]);
        }
    }
  }

  // Squared distance from q to the box [lo, hi], abandoned (returning a value >= limit) once it reaches limit.
  static float box_bound(const float* q, const float* lo, const float* hi, std::int64_t d, float limit) {
    float s = 0.f;
    for (std::int64_t j = 0; j < d; ++j) {
      const float below = lo[j] - q[j], above = q[j] - hi[j];
      const float out = below > 0.f ? below : (above > 0.f ? above : 0.f);
      s += out * out;
      if (s >= limit) return s;
    }
    return s;
  }

  void search_one(const float* q, int k, std::int64_t* ids, float* dists, SearchStats& local) const {
    const std::int64_t n = base_.rows, d = base_.cols;
    search::detail::TopK top(k);  // squared distances; worst() is +inf until k rows are held
    for (std::int64_t lb = 0; lb * large_ < n; ++lb) {
      ++local.nodes_visited;
      if (box_bound(q, large_lo_.data() + lb * d, large_hi_.data() + lb * d, d, top.worst()) >= top.worst()) continue;
      const std::int64_t first_small = lb * (large_ / small_);
      for (std::int64_t sb = first_small; sb < first_small + large_ / small_ && sb * small_ < n; ++sb) {
        ++local.nodes_visited;
        if (box_bound(q, small_lo_.data() + sb * d, small_hi_.data() + sb * d, d, top.worst()) >= top.worst()) continue;
        for (std::int64_t i = sb * small_; i < std::min(n, (sb + 1) * small_); ++i) {
          ++local.dist_evals;
          const float* x = base_.row(i);
          const float worst = top.worst();
          float s = 0.f;
          std::int64_t j = 0;
          for (; j < d; ++j) {
            const float t = q[j] - x[j];
            s += t * t;
            if (s >= worst) break;
          }
          if (j == d) top.push(s, i);
        }
      }
    }
    // The k best as true distances, their squared sums recomputed by the core's kernel, so every peer
    // and method reports a row's distance with the same arithmetic.
    std::vector<std::int64_t> cand;
    for (const auto& [d2, id] : top.take_sorted()) cand.push_back(id);
    rerank_exact(base_, q, cand.data(), static_cast<int>(cand.size()), k, ids, dists);
  }

  int small_, large_;
  MatrixView base_;
  std::vector<float> small_lo_, small_hi_, large_lo_, large_hi_;  // runs × d, row-major
  AabbQueryParams defaults_;
};

}  // namespace

POSEBENCH_REGISTER_INDEX(search::MethodInfo{
    "mm-aabb", "holden-mm",
    "motion matching's exact search as in Holden's Motion-Matching (written from its description): brute force "
    "pruned by bounding boxes over runs of small and large consecutive frames",
    {ParamInfo{"small", "16", ParamInfo::Kind::Build, "frames per small box"},
     ParamInfo{"large", "64", ParamInfo::Kind::Build, "frames per large box (a multiple of small)"},
     threads_param(AabbQueryParams{}.threads)},
    [](const ParamMap& p) -> std::unique_ptr<search::Index> { return std::make_unique<MmAabbIndex>(p); },
    search::MethodTraits::always_exact({"mm-aabb", "mm-aabb(small=4,large=8)", "mm-aabb(small=1,large=1)"})});

}  // namespace posebench::peers
