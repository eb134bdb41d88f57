// vptree: exact k-NN vantage-point tree (Yianilos, "Data structures and algorithms for nearest
// neighbor search in general metric spaces", SODA 1993), the metric tree Unreal's pose search offers.
//
// Build: each node picks a vantage point v among its points, measures every other point's distance to
// v and splits them at the median distance mu into an inner ball (d <= mu) and an outer shell. The node
// stores the exact range of distances to v on each side ([in_lo, in_hi], [out_lo, out_hi], tighter than
// mu alone). Nodes of at most `leaf` points are leaves (their ids stored contiguously).
// Vantage point choice (Yianilos): among `cands` random candidates, the one whose distances to a random
// sample of the node's points spread most (largest second moment about their median); a corner point
// separates the data best. Fixed seed: the tree is a function of (base, params).
// Search: depth-first, nearer side first. At a node, d = |q - v| (v is itself a candidate); by the
// triangle inequality a side whose points lie at distances [lo, hi] from v holds nothing nearer to q
// than max(0, d - hi, lo - d), and is skipped when that exceeds the current k-th best distance.
// Rounding: d and the ranges come from float squared distances (relative error ~ d_dim * 2^-24), so a
// bound is only trusted beyond a tolerance relative to the magnitudes involved (kTol); the skipped
// side then cannot hold a point that ties or beats the k-th best. Candidates are measured with the
// same kernel as brute force, and ties go to the smaller id (TopK): results are bit-identical to brute.
// Distances: squared for candidates, true (sqrt, in double) for the triangle bounds; true in the output.
// Memory beyond the base: n int32 ids plus 28 bytes per node (about 2n/leaf nodes).
// Threads: build is single-threaded; search is const, OpenMP over queries (`threads`).
#include <algorithm>
#include <cmath>
#include <numeric>

#include "search/common.h"
#include "search/random.h"
#include "search/registry.h"

namespace posebench::search {
namespace {

struct VpNode {
  std::int32_t vp = -1;      // internal: vantage point id; leaf: -1
  std::int32_t a = 0;        // internal: inner child; leaf: first slot in ids_
  std::int32_t b = 0;        // internal: outer child (-1: none); leaf: point count
  float in_lo = 0.f, in_hi = 0.f;    // range of distances to vp in the inner child
  float out_lo = 0.f, out_hi = 0.f;  // ... and in the outer child
};

struct VpQueryParams final : QueryParams {
  int threads = 0;  // batch OpenMP threads; 0: OpenMP default
};

// Relative tolerance of a triangle bound: float squared distances over up to a few hundred columns are
// within ~1e-5 relative, so their square roots within ~5e-6; 4e-5 leaves a wide margin.
constexpr double kTol = 4e-5;

class VpTree final : public Index {
 public:
  VpTree(int leaf, int cands, int sample, std::uint64_t seed)
      : leaf_(leaf), cands_(cands), sample_(sample), seed_(seed) {}

  std::string spec() const override {
    return "vptree(cands=" + std::to_string(cands_) + ",leaf=" + std::to_string(leaf_) +
           ",sample=" + std::to_string(sample_) + ",seed=" + std::to_string(seed_) + ")";
  }

  void build(MatrixView base) override {
    detail::validate_base(base, "vptree");
    if (base.rows > std::numeric_limits<std::int32_t>::max())
      throw SearchError("vptree: base of " + std::to_string(base.rows) + " rows exceeds the 2^31-1 row limit");
    base_ = base;
    const std::int64_t n = base.rows;
    ids_.resize(static_cast<std::size_t>(n));
    std::iota(ids_.begin(), ids_.end(), 0);
    dist_.assign(static_cast<std::size_t>(n), 0.f);
    nodes_.clear();
    nodes_.reserve(static_cast<std::size_t>(2 * (n / leaf_ + 1)));
    random::Engine rng(seed_);
    build_node(0, n, rng);
    nodes_.shrink_to_fit();
    std::vector<float>().swap(dist_);
  }

  void search(MatrixView queries, int k, std::int64_t* ids, float* dists, const QueryParams* params,
              SearchStats* stats) const override {
    detail::validate_queries(queries, base_.rows, base_.cols, k, ids, dists, "vptree");
    const int threads = detail::params_or(params, VpQueryParams{}, "vptree").threads;
    detail::for_each_query(queries.rows, threads, stats, [&](std::int64_t qi, SearchStats& local) {
      detail::TopK top(k);
      descend(0, queries.row(qi), top, local);
      top.write(ids + qi * k, dists + qi * k);
    });
  }

  std::unique_ptr<QueryParams> make_query_params(const ParamMap& given) const override {
    const ParamMap p = detail::query_params_with_defaults("vptree", given);
    auto out = std::make_unique<VpQueryParams>();
    out->threads = detail::parse_threads(p, "vptree");
    return out;
  }

  std::size_t memory_bytes() const override { return detail::bytes_of(nodes_) + detail::bytes_of(ids_); }
  std::int64_t size() const override { return base_.rows; }
  std::int64_t dim() const override { return base_.cols; }

 private:
  float dist_sq(std::int32_t a, std::int32_t b) const { return detail::l2sq(base_.row(a), base_.row(b), base_.cols); }

  // Index (into ids_[lo, hi)) of the vantage point: the candidate whose distances to a sample spread most.
  std::int64_t pick_vantage(std::int64_t lo, std::int64_t hi, random::Engine& rng) const {
    const std::int64_t count = hi - lo;
    const int cands = static_cast<int>(std::min<std::int64_t>(cands_, count));
    if (cands <= 1) return lo + static_cast<std::int64_t>(random::uniform_below(rng, std::uint64_t(count)));
    const int samples = static_cast<int>(std::min<std::int64_t>(sample_, count));
    std::int64_t best = lo;
    double best_spread = -1.0;
    std::vector<double> d(static_cast<std::size_t>(samples));
    for (int c = 0; c < cands; ++c) {
      const std::int64_t ci = lo + static_cast<std::int64_t>(random::uniform_below(rng, std::uint64_t(count)));
      for (int s = 0; s < samples; ++s) {
        const std::int64_t si = lo + static_cast<std::int64_t>(random::uniform_below(rng, std::uint64_t(count)));
        d[s] = std::sqrt(static_cast<double>(dist_sq(ids_[ci], ids_[si])));
      }
      std::nth_element(d.begin(), d.begin() + samples / 2, d.end());
      const double med = d[samples / 2];
      double spread = 0.0;
      for (double x : d) spread += (x - med) * (x - med);
      if (spread > best_spread) {
        best_spread = spread;
        best = ci;
      }
    }
    return best;
  }

  std::int32_t build_node(std::int64_t lo, std::int64_t hi, random::Engine& rng) {
    const std::int64_t count = hi - lo;
    const std::int32_t me = static_cast<std::int32_t>(nodes_.size());
    nodes_.emplace_back();
    if (count <= leaf_) {
      nodes_[me].a = static_cast<std::int32_t>(lo);
      nodes_[me].b = static_cast<std::int32_t>(count);
      return me;
    }
    std::swap(ids_[lo], ids_[pick_vantage(lo, hi, rng)]);
    const std::int32_t vp = ids_[lo];
    ++lo;
    for (std::int64_t i = lo; i < hi; ++i) dist_[ids_[i]] = std::sqrt(dist_sq(vp, ids_[i]));
    auto by_dist = [&](std::int32_t x, std::int32_t y) { return dist_[x] < dist_[y]; };
    const std::int64_t rest = hi - lo;
    const std::int64_t mid = lo + (rest + 1) / 2;  // inner: [lo, mid), never empty; outer: [mid, hi)
    std::nth_element(ids_.begin() + lo, ids_.begin() + mid - 1, ids_.begin() + hi, by_dist);
    auto range = [&](std::int64_t b, std::int64_t e, float& mn, float& mx) {
      mn = std::numeric_limits<float>::infinity();
      mx = 0.f;
      for (std::int64_t i = b; i < e; ++i) {
        mn = std::min(mn, dist_[ids_[i]]);
        mx = std::max(mx, dist_[ids_[i]]);
      }
    };
    float in_lo, in_hi, out_lo = 0.f, out_hi = 0.f;
    range(lo, mid, in_lo, in_hi);
    if (mid < hi) range(mid, hi, out_lo, out_hi);
    const std::int32_t inner = build_node(lo, mid, rng);
    const std::int32_t outer = mid < hi ? build_node(mid, hi, rng) : -1;
    VpNode& nd = nodes_[me];
    nd.vp = vp;
    nd.a = inner;
    nd.b = outer;
    nd.in_lo = in_lo;
    nd.in_hi = in_hi;
    nd.out_lo = out_lo;
    nd.out_hi = out_hi;
    return me;
  }

  // True when a side at distances [lo, hi] from the vantage point may hold a point within sqrt(worst2)
  // of the query, which lies at distance d from the vantage point (see Rounding above).
  static bool may_hold(double d, float lo, float hi, float worst2) {
    if (!(worst2 < kNoDistance)) return true;
    const double gap = std::max(d - hi, static_cast<double>(lo) - d);
    if (gap <= 0.0) return true;
    const double r = std::sqrt(static_cast<double>(worst2));
    return gap <= r + kTol * (d + hi + r);
  }

  void descend(std::int32_t ni, const float* q, detail::TopK& top, SearchStats& st) const {
    const VpNode& nd = nodes_[ni];
    ++st.nodes_visited;
    detail::touch(st, &nd, sizeof(VpNode));
    if (nd.vp < 0) {
      detail::rerank(q, base_, ids_.data() + nd.a, static_cast<std::size_t>(nd.b), top, st);
      return;
    }
    const float d2 = detail::l2sq(q, base_.row(nd.vp), base_.cols);
    ++st.dist_evals;
    detail::touch(st, base_.row(nd.vp), sizeof(float) * base_.cols);
    top.push(d2, nd.vp);
    const double d = std::sqrt(static_cast<double>(d2));
    // Nearer side first: the inner ball when the query lies inside the boundary between the two.
    const bool inner_first = nd.b < 0 || d <= 0.5 * (static_cast<double>(nd.in_hi) + nd.out_lo);
    for (int side = 0; side < 2; ++side) {
      const bool inner = (side == 0) == inner_first;
      if (!inner && nd.b < 0) continue;
      ++st.bound_evals;
      if (inner ? may_hold(d, nd.in_lo, nd.in_hi, top.worst()) : may_hold(d, nd.out_lo, nd.out_hi, top.worst()))
        descend(inner ? nd.a : nd.b, q, top, st);
    }
  }

  int leaf_, cands_, sample_;
  std::uint64_t seed_;
  MatrixView base_;
  std::vector<VpNode> nodes_;
  std::vector<std::int32_t> ids_;  // leaf slots; internal nodes' vantage points sit in slots no leaf covers
  std::vector<float> dist_;        // build only: distance of each point to the current vantage point
};

std::unique_ptr<Index> make_vptree(const ParamMap& p) {
  const int leaf = param_int(p, "leaf"), cands = param_int(p, "cands"), sample = param_int(p, "sample");
  const int seed = param_int(p, "seed");
  if (leaf < 1 || leaf > 1 << 20) throw SearchError("vptree: leaf must be in [1, 2^20], got " + std::to_string(leaf));
  if (cands < 1) throw SearchError("vptree: cands must be >= 1, got " + std::to_string(cands));
  if (sample < 1) throw SearchError("vptree: sample must be >= 1, got " + std::to_string(sample));
  if (seed < 0) throw SearchError("vptree: seed must be >= 0, got " + std::to_string(seed));
  return std::make_unique<VpTree>(leaf, cands, sample, static_cast<std::uint64_t>(seed));
}

}  // namespace

POSEBENCH_REGISTER_INDEX(MethodInfo{
    "vptree", "posebench",
    "exact vantage-point tree (Yianilos 1993): median distance splits, tight shell bounds, depth-first search",
    {ParamInfo{"leaf", "16", ParamInfo::Kind::Build, "points per leaf"},
     ParamInfo{"cands", "8", ParamInfo::Kind::Build, "vantage-point candidates tried per node (1: random)"},
     ParamInfo{"sample", "32", ParamInfo::Kind::Build, "points each candidate's distance spread is measured on"},
     ParamInfo{"seed", "1", ParamInfo::Kind::Build, "random seed of the vantage-point choice"},
     detail::threads_param(VpQueryParams{}.threads)},
    make_vptree,
    MethodTraits::always_exact({"vptree", "vptree(leaf=1)", "vptree(leaf=64,cands=1)", "vptree(cands=3,sample=5)"})});

}  // namespace posebench::search
