// Peer adapters: FLANN 1.9.2 (Debian libflann-dev), flann::Index<CountingL2>.
//
// Specs (build ; query):
//   flann-kdtree(leaf=10 ; eps, threads)          KDTreeSingleIndex, exact at eps = 0
//   flann-randkd(trees=4, seed=1 ; checks=128, eps, threads)   randomized kd-trees
//   flann-kmeans(branching=32, iterations=11, seed=1 ; checks=128, threads)   hierarchical k-means tree
//   flann-auto(target_precision=0.9, seed=1 ; threads)   FLANN's autotuning (picks algorithm and checks)
// eps:  FLANN prunes when mindist^2 * (1 + eps) > worst^2, i.e. on SQUARED distances: a result is within
//       sqrt(1 + eps) of the true one (ANN and our bbd bound the true distance by 1 + eps).
// checks: leaves visited before stopping (the randomized/k-means accuracy knob); -1 = unlimited.
// Data: flann::Matrix is a non-owning view, so the index reads the caller's base in place, except the
//       single kd-tree, which FLANN reorders into its own copy (reorder=true, FLANN's default and its
//       faster layout).
// Memory: measured by FLANN's own usedMemory() (node pool, used + wasted, plus index vectors); for
//       flann-kdtree plus the reordered data copy (n*d*4 bytes), which usedMemory() does not count.
// Randomness: FLANN draws from the C library's rand(); build() seeds it with `seed` (flann::seed_random)
//       so builds are repeatable. Building is therefore not thread-safe (nor is it by the Index contract).
// Stats: dist_evals counts FLANN's full-dimensional distance evaluations, through a subclass of its L2
//       functor that bumps a thread_local counter; nodes_visited is not exposed (0).
// Threads: flann::Index::knnSearch is const with per-call result sets. The batch is spread over
//       `threads` by the search core's OpenMP loop, one FLANN knnSearch (cores = 1) per query, so the
//       per-thread distance count of each query is exact.
// checks=-1 (unlimited) with several randomized trees makes FLANN print a warning per query and search
//       one tree exhaustively; the adapter passes checks = n instead, which is just as exact, silently.
#include <flann/flann.hpp>

#include "bench/peers/peer_common.h"

namespace posebench::peers {
namespace {

thread_local std::uint64_t tl_dist_evals = 0;

// FLANN's squared L2, counting full distance evaluations (FLANN calls the functor by its static type;
// accum_dist, the per-dimension bound update, is inherited and not counted).
struct CountingL2 : flann::L2<float> {
  template <typename Iterator1, typename Iterator2>
  ResultType operator()(Iterator1 a, Iterator2 b, std::size_t size, ResultType worst_dist = -1) const {
    ++tl_dist_evals;
    return flann::L2<float>::operator()(a, b, size, worst_dist);
  }
};

enum class Kind { KdTree, RandKd, KMeans, Auto };

const char* name_of(Kind k) {
  switch (k) {
    case Kind::KdTree: return "flann-kdtree";
    case Kind::RandKd: return "flann-randkd";
    case Kind::KMeans: return "flann-kmeans";
    case Kind::Auto: return "flann-auto";
  }
  return "flann";
}

struct FlannQueryParams final : QueryParams {
  int checks = 128;
  float eps = 0.f;
  int threads = 0;
};

class FlannIndex final : public search::Index {
 public:
  FlannIndex(Kind kind, const ParamMap& p) : kind_(kind), name_(name_of(kind)) {
    switch (kind) {
      case Kind::KdTree:
        leaf_ = positive_int(p, "leaf", name_);
        params_ = flann::KDTreeSingleIndexParams(leaf_, /*reorder=*/true);
        spec_ = name_ + "(leaf=" + std::to_string(leaf_) + ")";
        break;
      case Kind::RandKd: {
        const int trees = positive_int(p, "trees", name_);
        seed_ = search::param_int(p, "seed");
        params_ = flann::KDTreeIndexParams(trees);
        spec_ = name_ + "(trees=" + std::to_string(trees) + ",seed=" + std::to_string(seed_) + ")";
        break;
      }
      case Kind::KMeans: {
        const int branching = positive_int(p, "branching", name_);
        const int iterations = search::param_int(p, "iterations");
        if (branching < 2) throw SearchError(name_ + ": branching must be at least 2");
        seed_ = search::param_int(p, "seed");
        params_ = flann::KMeansIndexParams(branching, iterations, flann::FLANN_CENTERS_RANDOM, 0.2f);
        spec_ = name_ + "(branching=" + std::to_string(branching) + ",iterations=" + std::to_string(iterations) +
                ",seed=" + std::to_string(seed_) + ")";
        break;
      }
      case Kind::Auto: {
        const double precision = search::param_double(p, "target_precision");
        if (!(precision > 0.0 && precision <= 1.0))
          throw SearchError(name_ + ": target_precision must be in (0, 1], got " +
                            search::param_string(p, "target_precision"));
        seed_ = search::param_int(p, "seed");
        // build_weight 0.01 and memory_weight 0 are FLANN's defaults: optimise search time.
        params_ = flann::AutotunedIndexParams(static_cast<float>(precision), 0.01f, 0.f, 0.1f);
        spec_ = name_ + "(target_precision=" + search::param_string(p, "target_precision") +
                ",seed=" + std::to_string(seed_) + ")";
        break;
      }
    }
  }

  std::string spec() const override { return spec_; }

  void build(MatrixView base) override {
    search::detail::validate_base(base, name_);
    if (kind_ == Kind::Auto && base.rows < 100)
      throw SearchError(name_ + ": autotuning needs at least 100 points (it samples 10% for tuning), got " +
                        std::to_string(base.rows));
    index_.reset();
    base_ = base;
    flann::log_verbosity(flann::FLANN_LOG_NONE);  // the autotuner otherwise prints its trials
    flann::seed_random(static_cast<unsigned>(seed_));
    const flann::Matrix<float> data(const_cast<float*>(base.data), static_cast<std::size_t>(base.rows),
                                    static_cast<std::size_t>(base.cols));
    index_ = std::make_unique<flann::Index<CountingL2>>(data, params_);
    index_->buildIndex();
    memory_ = static_cast<std::size_t>(index_->usedMemory());
    if (kind_ == Kind::KdTree) memory_ += static_cast<std::size_t>(base.rows * base.cols) * sizeof(float);
  }

  void search(MatrixView queries, int k, std::int64_t* ids, float* dists, const QueryParams* params,
              SearchStats* stats) const override {
    search::detail::validate_queries(queries, size(), dim(), k, ids, dists, name_);
    const auto& p = params_or(params, defaults_, name_);
    const std::int64_t m = queries.rows;
    if (m == 0) return;
    const int kk = static_cast<int>(std::min<std::int64_t>(k, size()));
    flann::SearchParams sp(kind_ == Kind::Auto ? flann::FLANN_CHECKS_AUTOTUNED : p.checks, p.eps, true);
    if (kind_ == Kind::KdTree) sp.checks = flann::FLANN_CHECKS_UNLIMITED;  // ignored by the single tree
    if (kind_ == Kind::RandKd && sp.checks == flann::FLANN_CHECKS_UNLIMITED) sp.checks = static_cast<int>(size());
    sp.cores = 1;
    search::detail::for_each_query(m, p.threads, stats, [&](std::int64_t q, SearchStats& local) {
      std::vector<std::size_t> idx(static_cast<std::size_t>(kk));
      std::vector<float> d2(static_cast<std::size_t>(kk));
      std::vector<std::int64_t> row_ids(static_cast<std::size_t>(kk));
      const flann::Matrix<float> qm(const_cast<float*>(queries.row(q)), 1, static_cast<std::size_t>(queries.cols));
      flann::Matrix<std::size_t> im(idx.data(), 1, static_cast<std::size_t>(kk));
      flann::Matrix<float> dm(d2.data(), 1, static_cast<std::size_t>(kk));
      const std::uint64_t evals_before = tl_dist_evals;
      index_->knnSearch(qm, im, dm, static_cast<std::size_t>(kk), sp);
      local.dist_evals += tl_dist_evals - evals_before;
      // FLANN leaves slots it could not fill with an id beyond the base: those are "no result".
      int found = 0;
      for (; found < kk; ++found) {
        const std::size_t id = idx[static_cast<std::size_t>(found)];
        if (id >= static_cast<std::size_t>(size())) break;
        row_ids[static_cast<std::size_t>(found)] = static_cast<std::int64_t>(id);
      }
      write_squared(k, found, row_ids.data(), d2.data(), ids + q * k, dists + q * k);
    });
  }

  std::unique_ptr<QueryParams> make_query_params(const ParamMap& given) const override {
    const ParamMap p = search::detail::query_params_with_defaults(name_, given);
    auto out = std::make_unique<FlannQueryParams>();
    if (p.count("checks")) {
      out->checks = search::param_int(p, "checks");
      if (out->checks == 0 || out->checks < -1)
        throw SearchError(name_ + ": checks must be positive or -1 (unlimited), got " + std::to_string(out->checks));
    }
    if (p.count("eps")) out->eps = static_cast<float>(nonnegative_double(p, "eps", name_));
    out->threads = parse_threads(p, name_);
    return out;
  }

  std::size_t memory_bytes() const override { return memory_; }
  std::int64_t size() const override { return index_ ? base_.rows : 0; }
  std::int64_t dim() const override { return base_.cols; }

 private:
  Kind kind_;
  std::string name_, spec_;
  int leaf_ = 10;
  int seed_ = 1;
  flann::IndexParams params_;
  MatrixView base_;
  std::unique_ptr<flann::Index<CountingL2>> index_;
  std::size_t memory_ = 0;
  FlannQueryParams defaults_;
};

std::unique_ptr<search::Index> make(Kind kind, const ParamMap& p) { return std::make_unique<FlannIndex>(kind, p); }

const ParamInfo kEps{"eps", search::param_text(FlannQueryParams{}.eps), ParamInfo::Kind::Query,
                     "approximation on SQUARED distances: result within sqrt(1+eps) of the true one"};
const ParamInfo kChecks{"checks", search::param_text(FlannQueryParams{}.checks), ParamInfo::Kind::Query, "leaves visited per query (-1: unlimited)"};
const ParamInfo kSeed{"seed", "1", ParamInfo::Kind::Build, "seed of FLANN's rand() for the build"};

}  // namespace

POSEBENCH_REGISTER_INDEX(search::MethodInfo{
    "flann-kdtree", "flann", "FLANN single kd-tree (KDTreeSingleIndex, reordered data), exact at eps=0",
    {ParamInfo{"leaf", "10", ParamInfo::Kind::Build, "leaf_max_size: points per leaf"}, kEps, threads_param(FlannQueryParams{}.threads)},
    [](const ParamMap& p) { return make(Kind::KdTree, p); },
    search::MethodTraits::exact_when("eps", "0", search::MethodTraits::Bound::SquaredRatio, {"flann-kdtree", "flann-kdtree(leaf=1)"})});

POSEBENCH_REGISTER_INDEX(search::MethodInfo{
    "flann-randkd", "flann", "FLANN randomized kd-trees (KDTreeIndex), approximate, checks-bounded",
    {ParamInfo{"trees", "4", ParamInfo::Kind::Build, "number of randomized trees"}, kSeed, kChecks, kEps,
     threads_param(FlannQueryParams{}.threads)},
    [](const ParamMap& p) { return make(Kind::RandKd, p); },
    search::MethodTraits::approximate({"flann-randkd"})});

POSEBENCH_REGISTER_INDEX(search::MethodInfo{
    "flann-kmeans", "flann", "FLANN hierarchical k-means tree (KMeansIndex), approximate, checks-bounded",
    {ParamInfo{"branching", "32", ParamInfo::Kind::Build, "children per node"},
     ParamInfo{"iterations", "11", ParamInfo::Kind::Build, "k-means iterations per node (-1: to convergence)"},
     kSeed, kChecks, threads_param(FlannQueryParams{}.threads)},
    [](const ParamMap& p) { return make(Kind::KMeans, p); },
    search::MethodTraits::approximate({"flann-kmeans"})});

POSEBENCH_REGISTER_INDEX(search::MethodInfo{
    "flann-auto", "flann", "FLANN autotuned index (chooses algorithm, parameters and checks for a precision)",
    {ParamInfo{"target_precision", "0.9", ParamInfo::Kind::Build, "fraction of exact neighbours to reach"}, kSeed,
     threads_param(FlannQueryParams{}.threads)},
    [](const ParamMap& p) { return make(Kind::Auto, p); },
    // Not timed by posebench_micro: FLANN's autotuning runs its own timing loops on every build.
    search::MethodTraits::approximate({"flann-auto"}).not_timed()});

}  // namespace posebench::peers
