// Peer: the "PCA KNN" search of Unreal Engine's PoseSearch plugin, written here from its published
// description, not copied: the (weighted) features projected onto their first principal components, a
// kd-tree k-NN there (nanoflann, as Unreal uses), and that many candidates re-scored at full cost.
//
// Spec: ue-pcaknn(pcs=4, leaf=16 ; candidates=200, threads query) - Unreal's defaults for the number of
//       principal components, the kd-tree's leaf size and the neighbours its query asks for.
// Build: the mean and the d × d covariance in double over the base, their eigenvectors (Eigen's
//       SelfAdjointEigenSolver), the pcs of largest variance kept; the base projected (n × pcs float32,
//       owned) and a nanoflann tree built over the projection.
// Search: the query projected; max(candidates, k) nearest projected rows (nanoflann, exact in the
//       projection); each re-scored by its true distance over all d features (the core's kernel); the
//       k best returned. Approximate: a true neighbour whose projection is not among the candidates is
//       missed. pcs = d (the projection is a rotation) with candidates = n is exact; so is candidates = n
//       alone, since every row is then re-scored.
// Data: the projection and tree are its own; the full-cost re-scoring reads the caller's base in place
//       (the Index lifetime contract).
// Stats: dist_evals = candidates re-scored; nodes_visited is not exposed by nanoflann (0).
// Threads: search is const (nanoflann's findNeighbors keeps its state on the stack); a batch is spread
//       over OpenMP threads by the search core's for_each_query.
#include <Eigen/Eigenvalues>
#include <nanoflann.hpp>

#include "bench/peers/peer_common.h"

namespace posebench::peers {
namespace {

// nanoflann's dataset concept over the owned projection (rows × pcs).
struct Projection {
  std::vector<float> values;
  std::int64_t rows = 0, cols = 0;
  std::size_t kdtree_get_point_count() const { return static_cast<std::size_t>(rows); }
  float kdtree_get_pt(std::size_t idx, std::size_t dim) const {
    return values[idx * static_cast<std::size_t>(cols) + dim];
  }
  template <class BBox>
  bool kdtree_get_bbox(BBox&) const {
    return false;
  }
};

using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, Projection>, Projection, -1,
                                                 std::uint32_t>;

struct PcaQueryParams final : QueryParams {
  int candidates = 200;
  int threads = 0;
};

class UePcaKnnIndex final : public search::Index {
 public:
  explicit UePcaKnnIndex(const ParamMap& p)
      : pcs_(positive_int(p, "pcs", "ue-pcaknn")), leaf_(positive_int(p, "leaf", "ue-pcaknn")) {}

  std::string spec() const override {
    return "ue-pcaknn(pcs=" + std::to_string(pcs_) + ",leaf=" + std::to_string(leaf_) + ")";
  }

  void build(MatrixView base) override {
    search::detail::validate_base(base, "ue-pcaknn");
    if (pcs_ > base.cols)
      throw SearchError("ue-pcaknn: pcs=" + std::to_string(pcs_) + " exceeds the base's dimension " +
                        std::to_string(base.cols));
    if (base.rows > std::int64_t(UINT32_MAX)) throw SearchError("ue-pcaknn: more than 2^32 points");
    tree_.reset();
    base_ = base;
    const std::int64_t n = base.rows, d = base.cols;
    Eigen::VectorXd mean = Eigen::VectorXd::Zero(d);
    for (std::int64_t i = 0; i < n; ++i)
      mean += Eigen::Map<const Eigen::VectorXf>(base.row(i), d).cast<double>();
    mean /= static_cast<double>(n);
    Eigen::MatrixXd cov = Eigen::MatrixXd::Zero(d, d);
    for (std::int64_t i = 0; i < n; ++i) {
      const Eigen::VectorXd x = Eigen::Map<const Eigen::VectorXf>(base.row(i), d).cast<double>() - mean;
      cov.selfadjointView<Eigen::Lower>().rankUpdate(x);
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(cov);  // reads the lower triangle only
    if (eig.info() != Eigen::Success) throw SearchError("ue-pcaknn: the covariance's eigen-decomposition failed");
    // Eigen sorts eigenvalues ascending: the components of largest variance are the last columns.
    mean_ = mean.cast<float>();
    basis_ = eig.eigenvectors().rightCols(pcs_).rowwise().reverse().cast<float>();  // d × pcs
    proj_.rows = n;
    proj_.cols = pcs_;
    proj_.values.resize(static_cast<std::size_t>(n * pcs_));
    for (std::int64_t i = 0; i < n; ++i) project(base.row(i), proj_.values.data() + i * pcs_);
    tree_ = std::make_unique<Tree>(pcs_, proj_, nanoflann::KDTreeSingleIndexAdaptorParams(static_cast<std::size_t>(leaf_)));
    tree_memory_ = tree_->usedMemory(*tree_);
  }

  void search(MatrixView queries, int k, std::int64_t* ids, float* dists, const QueryParams* params,
              SearchStats* stats) const override {
    search::detail::validate_queries(queries, size(), dim(), k, ids, dists, "ue-pcaknn");
    const auto& p = params_or(params, defaults_, "ue-pcaknn");
    const int c = static_cast<int>(std::min<std::int64_t>(std::max(p.candidates, k), size()));
    search::detail::for_each_query(queries.rows, p.threads, stats, [&](std::int64_t q, SearchStats& local) {
      std::vector<float> y(static_cast<std::size_t>(pcs_));
      project(queries.row(q), y.data());
      std::vector<std::uint32_t> cand(static_cast<std::size_t>(c));
      std::vector<float> d2(static_cast<std::size_t>(c));
      nanoflann::KNNResultSet<float, std::uint32_t> rs(static_cast<std::size_t>(c));
      rs.init(cand.data(), d2.data());
      tree_->findNeighbors(rs, y.data(), nanoflann::SearchParams(32, 0.f, false));
      // nanoflann returns each row once, so the candidates need no de-duplication (rerank_exact's).
      search::detail::TopK top(k);
      for (std::size_t i = 0; i < rs.size(); ++i)
        top.push(search::detail::l2sq(queries.row(q), base_.row(cand[i]), base_.cols), cand[i]);
      local.dist_evals += rs.size();
      top.write(ids + q * k, dists + q * k);
    });
  }

  std::unique_ptr<QueryParams> make_query_params(const ParamMap& given) const override {
    const ParamMap p = search::detail::query_params_with_defaults("ue-pcaknn", given);
    auto out = std::make_unique<PcaQueryParams>();
    out->candidates = positive_int(p, "candidates", "ue-pcaknn");
    out->threads = parse_threads(p, "ue-pcaknn");
    return out;
  }

  std::size_t memory_bytes() const override {
    return proj_.values.capacity() * sizeof(float) + static_cast<std::size_t>(basis_.size() + mean_.size()) * sizeof(float) +
           tree_memory_;
  }
  std::int64_t size() const override { return tree_ ? base_.rows : 0; }
  std::int64_t dim() const override { return base_.cols; }

 private:
  // y = (x - mean) · basis: the row's coordinates on the kept components.
  void project(const float* x, float* y) const {
    const Eigen::VectorXf centred = Eigen::Map<const Eigen::VectorXf>(x, mean_.size()) - mean_;
    Eigen::Map<Eigen::VectorXf>(y, pcs_) = basis_.transpose() * centred;
  }

  int pcs_, leaf_;
  MatrixView base_;
  Eigen::VectorXf mean_;
  Eigen::MatrixXf basis_;  // d × pcs, column j the component of j-th largest variance
  Projection proj_;        // the tree holds a reference to this member: never move the index after build
  std::unique_ptr<Tree> tree_;
  std::size_t tree_memory_ = 0;
  PcaQueryParams defaults_;
};

}  // namespace

POSEBENCH_REGISTER_INDEX(search::MethodInfo{
    "ue-pcaknn", "unreal-posesearch",
    "Unreal PoseSearch's PCA KNN (written from its description): a kd-tree over the first principal components, "
    "candidates re-scored at full cost; approximate",
    {ParamInfo{"pcs", "4", ParamInfo::Kind::Build, "principal components kept (<= d)"},
     ParamInfo{"leaf", "16", ParamInfo::Kind::Build, "kd-tree leaf size"},
     ParamInfo{"candidates", search::param_text(PcaQueryParams{}.candidates), ParamInfo::Kind::Query,
               "nearest projected rows re-scored at full cost (at least k)"},
     threads_param(PcaQueryParams{}.threads)},
    [](const ParamMap& p) -> std::unique_ptr<search::Index> { return std::make_unique<UePcaKnnIndex>(p); },
    search::MethodTraits::approximate({"ue-pcaknn", "ue-pcaknn(pcs=8)"})});

}  // namespace posebench::peers
