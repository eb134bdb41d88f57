// Peer adapter: nanoflann (header-only, Debian libnanoflann-dev 1.4.3), KDTreeSingleIndexAdaptor.
//
// Spec: nanoflann(leaf=10; eps, threads query).
// Data: nanoflann reads points through an adaptor, so the index never copies the base: ours wraps the
//       caller's MatrixView (non-owning, the Index lifetime contract). The tree only holds the
//       permutation vector and the node pool.
// eps:  nanoflann prunes a subtree when mindist^2 * (1 + eps) > worst^2, i.e. on SQUARED distances: the
//       i-th result is within sqrt(1 + eps) of the true i-th neighbour's true distance (ANN and our bbd
//       bound the true distance by 1 + eps). eps = 0 is exact.
// Metric: nanoflann's L2_Adaptor (squared L2, unrolled by 4, early abandon against the worst distance);
//       results leave as true distances.
// Memory: measured by nanoflann's own usedMemory() (node pool, used + wasted, plus the index vector).
// Stats: dist_evals counts nanoflann's full-dimensional distance evaluations (leaf scans), through a
//       subclass of its L2_Adaptor whose evalMetric bumps a thread_local counter (one increment per
//       48-d distance: no measurable cost); nodes_visited is not exposed (0).
// Threads: findNeighbors is const and keeps its state on the stack, so concurrent searches are safe; a
//       batch is spread over OpenMP threads by the search core's for_each_query.
#include <nanoflann.hpp>

#include "bench/peers/peer_common.h"

namespace posebench::peers {
namespace {

// nanoflann's dataset concept over our non-owning view.
struct ViewAdaptor {
  MatrixView view;
  std::size_t kdtree_get_point_count() const { return static_cast<std::size_t>(view.rows); }
  float kdtree_get_pt(std::size_t idx, std::size_t dim) const {
    return view.data[static_cast<std::int64_t>(idx) * view.cols + static_cast<std::int64_t>(dim)];
  }
  template <class BBox>
  bool kdtree_get_bbox(BBox&) const {
    return false;  // let nanoflann compute it
  }
};

thread_local std::uint64_t tl_dist_evals = 0;

// nanoflann's L2 metric, counting leaf distance evaluations (the tree calls Distance::evalMetric by its
// static type, so this hides the base's).
struct CountingL2 : nanoflann::L2_Adaptor<float, ViewAdaptor> {
  using Base = nanoflann::L2_Adaptor<float, ViewAdaptor>;
  using Base::Base;
  float evalMetric(const float* a, const std::uint32_t b_idx, std::size_t size, float worst_dist = -1) const {
    ++tl_dist_evals;
    return Base::evalMetric(a, b_idx, size, worst_dist);
  }
};

using Tree = nanoflann::KDTreeSingleIndexAdaptor<CountingL2, ViewAdaptor, -1, std::uint32_t>;

struct NanoflannQueryParams final : QueryParams {
  float eps = 0.f;
  int threads = 0;
};

class NanoflannIndex final : public search::Index {
 public:
  explicit NanoflannIndex(const ParamMap& p) : leaf_(positive_int(p, "leaf", "nanoflann")) {}

  std::string spec() const override { return "nanoflann(leaf=" + std::to_string(leaf_) + ")"; }

  void build(MatrixView base) override {
    search::detail::validate_base(base, "nanoflann");
    if (base.rows > std::int64_t(UINT32_MAX)) throw SearchError("nanoflann: more than 2^32 points");
    tree_.reset();
    adaptor_ = ViewAdaptor{base};
    tree_ = std::make_unique<Tree>(static_cast<int>(base.cols), adaptor_,
                                   nanoflann::KDTreeSingleIndexAdaptorParams(static_cast<std::size_t>(leaf_)));
    memory_ = tree_->usedMemory(*tree_);
  }

  void search(MatrixView queries, int k, std::int64_t* ids, float* dists, const QueryParams* params,
              SearchStats* stats) const override {
    search::detail::validate_queries(queries, size(), dim(), k, ids, dists, "nanoflann");
    const auto& p = params_or(params, defaults_, "nanoflann");
    const int kk = static_cast<int>(std::min<std::int64_t>(k, size()));
    const nanoflann::SearchParams sp(32, p.eps, true);
    search::detail::for_each_query(queries.rows, p.threads, stats, [&](std::int64_t q, SearchStats& local) {
      const std::uint64_t evals_before = tl_dist_evals;  // per worker thread, so the difference is exact
      std::vector<std::uint32_t> idx(static_cast<std::size_t>(kk));
      std::vector<float> d2(static_cast<std::size_t>(kk));
      nanoflann::KNNResultSet<float, std::uint32_t> rs(static_cast<std::size_t>(kk));
      rs.init(idx.data(), d2.data());
      tree_->findNeighbors(rs, queries.row(q), sp);
      local.dist_evals += tl_dist_evals - evals_before;
      write_squared(k, static_cast<int>(rs.size()), idx.data(), d2.data(), ids + q * k, dists + q * k);
    });
  }

  std::unique_ptr<QueryParams> make_query_params(const ParamMap& given) const override {
    const ParamMap p = search::detail::query_params_with_defaults("nanoflann", given);
    auto out = std::make_unique<NanoflannQueryParams>();
    out->eps = static_cast<float>(nonnegative_double(p, "eps", "nanoflann"));
    out->threads = parse_threads(p, "nanoflann");
    return out;
  }

  std::size_t memory_bytes() const override { return memory_; }
  std::int64_t size() const override { return tree_ ? adaptor_.view.rows : 0; }
  std::int64_t dim() const override { return adaptor_.view.cols; }

 private:
  int leaf_;
  ViewAdaptor adaptor_;  // the tree holds a reference to this member: never move the index after build
  std::unique_ptr<Tree> tree_;
  std::size_t memory_ = 0;
  NanoflannQueryParams defaults_;
};

}  // namespace

POSEBENCH_REGISTER_INDEX(search::MethodInfo{
    "nanoflann", "nanoflann",
    "nanoflann KDTreeSingleIndexAdaptor over the base in place (eps on squared distances)",
    {ParamInfo{"leaf", "10", ParamInfo::Kind::Build, "leaf_max_size: points per leaf"},
     ParamInfo{"eps", search::param_text(NanoflannQueryParams{}.eps), ParamInfo::Kind::Query,
               "approximation on SQUARED distances: result within sqrt(1+eps) of the true one; 0 = exact"},
     threads_param(NanoflannQueryParams{}.threads)},
    [](const ParamMap& p) -> std::unique_ptr<search::Index> { return std::make_unique<NanoflannIndex>(p); },
    search::MethodTraits::exact_when("eps", "0", search::MethodTraits::Bound::SquaredRatio, {"nanoflann", "nanoflann(leaf=3)"})});

}  // namespace posebench::peers
