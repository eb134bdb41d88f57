// Peer adapters: ANN 1.1.2 (Mount & Arya; Debian libann-dev): ANNkd_tree and ANNbd_tree.
//
// Specs (build ; query):
//   ann-kd(bucket=1 ; eps, threads)      kd-tree, ANN's suggested split rule (sliding midpoint)
//   ann-bd(bucket=auto ; eps, threads)   box-decomposition tree, suggested split and shrink rules
// eps:  ANN prunes on (1 + eps)^2 against squared distances, so every returned i-th neighbour is within
//       (1 + eps) of the true i-th neighbour's TRUE distance -- the same guarantee as our bbd, unlike
//       FLANN and nanoflann, which apply (1 + eps) to squared distances. eps = 0 is exact.
// Data: ANN works on ANNpointArray (double**), so build() makes a double copy of the base plus the row
//       pointer array; both are counted in memory_bytes().
// Duplicates: ANN's bd-tree overflows the stack when a point occurs more than `bucket` times (no
//       split or shrink separates identical points). Pose databases do repeat rows (cmu at 120 Hz has a
//       frame 4 times: held poses resampled), so ann-bd's default bucket=auto uses the smallest bucket
//       ANN can build on: ANN's default 1, raised to the largest multiplicity of a row; spec() then
//       names the bucket used. An explicit bucket below the multiplicity is refused with a clear error.
// Rules: split (kd and bd) and shrink (bd) pick ANN's construction rules; the defaults are ANN's own
//       suggestions (sliding midpoint; simple shrink). On cmu at 120 Hz the simple shrink is slow:
//       single-query p50 1955 us against 582 us with shrink=centroid and 468 us with shrink=none
//       (a plain kd-tree), under a loaded machine; so a fair side-by-side also runs shrink=centroid.
// Threads: ANN's search keeps its state in process-wide globals (query point, result heap, eps,
//       visit counter), so annkSearch is NOT thread-safe, across all ANN trees. Every search holds one
//       process-wide mutex; concurrent calls are correct but serialised, and the `threads` parameter is
//       accepted for uniformity but cannot speed ANN up. This is a property of ANN, noted in results.
// Stats: dist_evals = ANN's own ANNptsVisited (points whose distance was computed), read under the
//       mutex after each query; nodes_visited is not exposed (0).
// Memory: the double copy and pointers are computed from their sizes (exact); the tree itself is
//       measured as the growth of glibc's allocated heap (mallinfo2().uordblks) across ANN's
//       constructor, since ANN's node classes are private. If that delta is unusable (another thread
//       freed memory meanwhile), a computed estimate from ANN's getStats() node counts is used instead.
#include <ANN/ANN.h>
#include <ANN/ANNperf.h>
#include <ANN/ANNx.h>
#include <malloc.h>

#include <map>
#include <mutex>

#include "bench/peers/peer_common.h"

namespace posebench::peers {
namespace {

std::mutex& ann_mutex() {
  static std::mutex mu;  // guards ANN's global search state (see Threads above)
  return mu;
}

struct AnnQueryParams final : QueryParams {
  double eps = 0.0;
  int threads = 0;
};

class AnnIndex final : public search::Index {
 public:
  AnnIndex(bool bd, const ParamMap& p)
      : bd_(bd), name_(bd ? "ann-bd" : "ann-kd") {
    auto_bucket_ = bd && search::param_string(p, "bucket") == "auto";
    bucket_ = auto_bucket_ ? 1 : positive_int(p, "bucket", name_);
    split_name_ = search::param_string(p, "split");
    const std::map<std::string, ANNsplitRule> splits = {{"suggest", ANN_KD_SUGGEST}, {"std", ANN_KD_STD},
                                                        {"midpt", ANN_KD_MIDPT}, {"fair", ANN_KD_FAIR},
                                                        {"sl_midpt", ANN_KD_SL_MIDPT}, {"sl_fair", ANN_KD_SL_FAIR}};
    if (!splits.count(split_name_))
      throw SearchError(name_ + ": unknown split '" + split_name_ + "'; valid: suggest, std, midpt, fair, sl_midpt, sl_fair");
    split_ = splits.at(split_name_);
    if (bd) {
      shrink_name_ = search::param_string(p, "shrink");
      const std::map<std::string, ANNshrinkRule> shrinks = {
          {"suggest", ANN_BD_SUGGEST}, {"none", ANN_BD_NONE}, {"simple", ANN_BD_SIMPLE}, {"centroid", ANN_BD_CENTROID}};
      if (!shrinks.count(shrink_name_))
        throw SearchError(name_ + ": unknown shrink '" + shrink_name_ + "'; valid: suggest, none, simple, centroid");
      shrink_ = shrinks.at(shrink_name_);
    }
  }

  ~AnnIndex() override {
    std::lock_guard<std::mutex> lock(ann_mutex());
    tree_.reset();
  }

  std::string spec() const override {
    return name_ + "(bucket=" + (auto_bucket_ && !tree_ ? std::string("auto") : std::to_string(bucket_)) +
           ",split=" + split_name_ + (bd_ ? ",shrink=" + shrink_name_ : std::string()) + ")";
  }

  void build(MatrixView base) override {
    search::detail::validate_base(base, name_);
    if (base.rows > INT32_MAX || base.cols > INT32_MAX) throw SearchError(name_ + ": ANN indexes at most 2^31 points");
    if (bd_) {
      // ANN's bd-tree recurses without end (a stack overflow, found by the duplicates test) when one point
      // occurs more often than the bucket holds: no split or shrink can separate identical points.
      const auto [times, row] = max_multiplicity(base);
      if (auto_bucket_) bucket_ = times;
      if (times > bucket_)
        throw SearchError(name_ + ": base row " + std::to_string(row) + " occurs " + std::to_string(times) +
                          " times, more than bucket=" + std::to_string(bucket_) +
                          "; ANN's bd-tree cannot split identical points and would overflow the stack. "
                          "Use ann-bd(bucket=" + std::to_string(times) + ") or larger");
    }
    std::lock_guard<std::mutex> lock(ann_mutex());  // ANN's builders touch its globals too
    tree_.reset();
    n_ = base.rows;
    d_ = base.cols;
    coords_.assign(static_cast<std::size_t>(n_ * d_), 0.0);
    for (std::int64_t i = 0; i < n_ * d_; ++i) coords_[static_cast<std::size_t>(i)] = base.data[i];
    points_.resize(static_cast<std::size_t>(n_));
    for (std::int64_t i = 0; i < n_; ++i) points_[static_cast<std::size_t>(i)] = coords_.data() + i * d_;

    const auto before = mallinfo2().uordblks;
    if (bd_)
      tree_ = std::make_unique<ANNbd_tree>(points_.data(), static_cast<int>(n_), static_cast<int>(d_), bucket_,
                                           split_, shrink_);
    else
      tree_ = std::make_unique<ANNkd_tree>(points_.data(), static_cast<int>(n_), static_cast<int>(d_), bucket_,
                                           split_);
    const auto after = mallinfo2().uordblks;
    tree_bytes_ = after > before ? after - before : estimate_tree_bytes();
  }

  void search(MatrixView queries, int k, std::int64_t* ids, float* dists, const QueryParams* params,
              SearchStats* stats) const override {
    search::detail::validate_queries(queries, size(), dim(), k, ids, dists, name_);
    const auto& p = params_or(params, defaults_, name_);
    const int kk = static_cast<int>(std::min<std::int64_t>(k, n_));
    std::vector<double> q(static_cast<std::size_t>(d_));
    std::vector<ANNidx> idx(static_cast<std::size_t>(kk));
    std::vector<ANNdist> d2(static_cast<std::size_t>(kk));
    std::uint64_t evals = 0;
    for (std::int64_t r = 0; r < queries.rows; ++r) {
      const float* src = queries.row(r);
      for (std::int64_t j = 0; j < d_; ++j) q[static_cast<std::size_t>(j)] = src[j];
      {
        std::lock_guard<std::mutex> lock(ann_mutex());
        tree_->annkSearch(q.data(), kk, idx.data(), d2.data(), p.eps);
        evals += static_cast<std::uint64_t>(ANNptsVisited);
      }
      write_squared(k, kk, idx.data(), d2.data(), ids + r * k, dists + r * k);
    }
    if (stats) stats->dist_evals += evals;
  }

  std::unique_ptr<QueryParams> make_query_params(const ParamMap& given) const override {
    const ParamMap p = search::detail::query_params_with_defaults(name_, given);
    auto out = std::make_unique<AnnQueryParams>();
    out->eps = nonnegative_double(p, "eps", name_);
    out->threads = parse_threads(p, name_);
    return out;
  }

  std::size_t memory_bytes() const override {
    return coords_.capacity() * sizeof(double) + points_.capacity() * sizeof(ANNpoint) + tree_bytes_;
  }
  std::int64_t size() const override { return tree_ ? n_ : 0; }
  std::int64_t dim() const override { return d_; }

 private:
  // Largest number of identical rows (exact float equality) and one row that has it.
  static std::pair<int, std::int64_t> max_multiplicity(MatrixView base) {
    std::vector<std::int64_t> order(static_cast<std::size_t>(base.rows));
    for (std::int64_t i = 0; i < base.rows; ++i) order[static_cast<std::size_t>(i)] = i;
    const auto less = [&](std::int64_t a, std::int64_t b) {
      return std::lexicographical_compare(base.row(a), base.row(a) + base.cols, base.row(b), base.row(b) + base.cols);
    };
    std::sort(order.begin(), order.end(), less);
    int best = 1, run = 1;
    std::int64_t best_row = order.front();
    for (std::size_t i = 1; i < order.size(); ++i) {
      run = std::equal(base.row(order[i]), base.row(order[i]) + base.cols, base.row(order[i - 1])) ? run + 1 : 1;
      if (run > best) {
        best = run;
        best_row = order[i];
      }
    }
    return {best, best_row};
  }

  // Fallback only: node counts from ANN's getStats() times the sizes of ANN 1.1.2's node classes
  // (leaf 24 B, split 56 B, shrink 40 B + up to 2d half-spaces of 24 B), plus the point index array
  // and the bounding box. An upper-bound estimate, used only when the heap measurement fails.
  std::size_t estimate_tree_bytes() const {
    ANNkdStats st;
    tree_->getStats(st);
    return static_cast<std::size_t>(st.n_lf) * 24 + static_cast<std::size_t>(st.n_spl) * 56 +
           static_cast<std::size_t>(st.n_shr) * (40 + 2 * static_cast<std::size_t>(d_) * 24) +
           static_cast<std::size_t>(n_) * sizeof(ANNidx) + 2 * static_cast<std::size_t>(d_) * sizeof(ANNcoord);
  }

  bool bd_;
  std::string name_;
  int bucket_ = 1;
  bool auto_bucket_ = false;  // ann-bd(bucket=auto): bucket_ is resolved by build()
  std::string split_name_, shrink_name_;
  ANNsplitRule split_ = ANN_KD_SUGGEST;
  ANNshrinkRule shrink_ = ANN_BD_SUGGEST;
  std::int64_t n_ = 0, d_ = 0;
  std::vector<double> coords_;
  std::vector<ANNpoint> points_;
  std::unique_ptr<ANNkd_tree> tree_;
  std::size_t tree_bytes_ = 0;
  AnnQueryParams defaults_;
};

const ParamInfo kBucket{"bucket", "1", ParamInfo::Kind::Build, "points per leaf (ANN's bucket size; ANN default 1)"};
const ParamInfo kBdBucket{"bucket", "auto", ParamInfo::Kind::Build,
                          "points per leaf; auto: 1, raised to the largest number of identical rows (ANN's bd-tree "
                          "cannot build with fewer)"};
const ParamInfo kSplit{"split", "suggest", ParamInfo::Kind::Build,
                       "ANN split rule: suggest (= sl_midpt), std, midpt, fair, sl_midpt, sl_fair"};
const ParamInfo kShrink{"shrink", "suggest", ParamInfo::Kind::Build,
                        "ANN bd-tree shrink rule: suggest, none, simple, centroid"};
const ParamInfo kEps{"eps", search::param_text(AnnQueryParams{}.eps), ParamInfo::Kind::Query,
                     "approximation on TRUE distances: i-th result within (1+eps) of the true i-th; 0 = exact"};

// ANN's eps bounds true distances (its own convention), and both trees are exact at eps = 0.
search::MethodTraits ann_traits(std::vector<std::string> examples, std::vector<std::string> timed) {
  return search::MethodTraits::exact_when("eps", "0", search::MethodTraits::Bound::TrueRatio, std::move(examples))
      .timed_as(std::move(timed));
}

}  // namespace

POSEBENCH_REGISTER_INDEX(search::MethodInfo{
    "ann-kd", "ann", "ANN kd-tree (sliding-midpoint splits); searches serialised (ANN uses global state)",
    {kBucket, kSplit, kEps, threads_param(AnnQueryParams{}.threads)},
    [](const ParamMap& p) -> std::unique_ptr<search::Index> { return std::make_unique<AnnIndex>(false, p); },
    ann_traits({"ann-kd"}, {"ann-kd", "ann-kd(eps=0.2)"})});

POSEBENCH_REGISTER_INDEX(search::MethodInfo{
    "ann-bd", "ann", "ANN bd-tree (splits + shrinks, Arya et al. 1998); searches serialised (ANN global state)",
    {kBdBucket, kSplit, kShrink, kEps, threads_param(AnnQueryParams{}.threads)},
    [](const ParamMap& p) -> std::unique_ptr<search::Index> { return std::make_unique<AnnIndex>(true, p); },
    ann_traits({"ann-bd", "ann-bd(bucket=8)"},
               {"ann-bd", "ann-bd(eps=0.2)", "ann-bd(shrink=centroid)", "ann-bd(shrink=centroid,eps=0.2)"})});

}  // namespace posebench::peers
