// spilltree: hybrid spill tree (Liu, Moore, Gray & Yang, "An investigation of practical approximate
// nearest neighbor algorithms", NIPS 2004). Approximate; exact at tau = 0.
//
// Build: a node splits its points by a hyperplane. Two pivots approximate the node's farthest pair
// (a random point's farthest point a, then a's farthest point b); points are projected on u = (b - a)
// / |b - a| and the cut is the median projection. An OVERLAPPING node (a spill node) sends every point
// whose projection lies within tau of the cut to BOTH children, so a query near the cut finds its
// neighbours on whichever side it descends. Where the overlap would make a child hold more than `rho`
// of the node's points, the node is a plain partition (a BACKTRACKING node) instead: the hybrid tree.
// That rule keeps spilling to the top of the tree, where cells are wide compared with tau.
// Memory guard: spill copies are granted breadth-first (top levels first) while the total number of
// stored points stays within `budget` times n; after that every node is a backtracking node. The tree
// is a function of (base, params): fixed seed, deterministic order.
// Search: at a spill node the query descends to its own side only (defeatist search, no backtracking);
// at a backtracking node it visits the nearer side first and the other side only if the query's
// distance to the hyperplane (a lower bound of the distance to every point beyond it) is within the
// current k-th best. No point is reached twice: the two sides of a backtracking node hold disjoint
// points, and a spill node is entered on one side only - unless that side held fewer than k points
// (a query may end in a small leaf), when the far side is searched too, skipping what was seen.
// Exact mode: tau = 0 makes every node a backtracking node, a metric (partition) tree searched
// exactly: results then equal brute force's bit for bit (same distance kernel, ties to the smaller id).
// Rounding: projections are taken in double; a hyperplane bound is only trusted beyond a relative
// tolerance (kTol), so the exact mode never skips a point that ties or beats the k-th best.
// Distances: squared for candidates, true in the output; tau is a true distance (metres for poses).
// Memory beyond the base: stored ids (n to budget × n int32), 32 bytes per node + d doubles per split.
// Threads: build is single-threaded; search is const, OpenMP over queries (`threads`).
#include <algorithm>
#include <cmath>
#include <deque>
#include <numeric>

#include "search/common.h"
#include "search/random.h"
#include "search/registry.h"

namespace posebench::search {
namespace {

struct SpNode {
  std::int32_t left = -1;    // internal: left child; leaf: -1
  std::int32_t right = -1;   // internal: right child; leaf: point count
  std::int64_t axis = -1;    // internal: offset of u in axes_ (d doubles); leaf: first slot in ids_
  double cut = 0.0;          // internal: left side is u . x < cut (plus the overlap, for spill nodes)
  bool spill = false;        // internal: overlapping node, searched defeatist
};

struct SpillQueryParams final : QueryParams {
  int threads = 0;  // batch OpenMP threads; 0: OpenMP default
};

constexpr double kTol = 4e-5;  // relative slack of a hyperplane bound (see Rounding above)

class SpillTree final : public Index {
 public:
  SpillTree(double tau, double rho, int leaf, double budget, std::uint64_t seed, std::string tau_text,
            std::string rho_text, std::string budget_text)
      : tau_(tau), rho_(rho), leaf_(leaf), budget_(budget), seed_(seed), tau_text_(std::move(tau_text)),
        rho_text_(std::move(rho_text)), budget_text_(std::move(budget_text)) {}

  std::string spec() const override {
    return "spilltree(budget=" + budget_text_ + ",leaf=" + std::to_string(leaf_) + ",rho=" + rho_text_ +
           ",seed=" + std::to_string(seed_) + ",tau=" + tau_text_ + ")";
  }

  void build(MatrixView base) override {
    detail::validate_base(base, "spilltree");
    if (base.rows > std::numeric_limits<std::int32_t>::max())
      throw SearchError("spilltree: base of " + std::to_string(base.rows) + " rows exceeds the 2^31-1 row limit");
    base_ = base;
    const std::int64_t n = base.rows, d = base.cols;
    nodes_.clear();
    axes_.clear();
    ids_.clear();
    spill_nodes_ = 0;
    random::Engine rng(seed_);
    // Breadth-first, so the spill budget goes to the top levels first.
    struct Todo {
      std::int32_t node;
      std::vector<std::int32_t> pts;
    };
    std::deque<Todo> todo;
    todo.push_back({0, std::vector<std::int32_t>(static_cast<std::size_t>(n))});
    std::iota(todo.front().pts.begin(), todo.front().pts.end(), 0);
    nodes_.emplace_back();
    std::int64_t stored = n;  // points held by the frontier and the finished leaves
    const double cap = budget_ * static_cast<double>(n);
    std::vector<double> proj, u(static_cast<std::size_t>(d));
    while (!todo.empty()) {
      Todo t = std::move(todo.front());
      todo.pop_front();
      const std::int64_t count = static_cast<std::int64_t>(t.pts.size());
      if (count <= leaf_ || !pick_axis(t.pts, rng, u)) {
        make_leaf(t.node, t.pts);
        continue;
      }
      proj.resize(static_cast<std::size_t>(count));
      for (std::int64_t i = 0; i < count; ++i) proj[i] = dot(u.data(), base_.row(t.pts[i]));
      std::vector<double> sorted = proj;
      const std::int64_t m = count / 2;
      std::nth_element(sorted.begin(), sorted.begin() + m, sorted.end());
      double cut = sorted[m];
      std::int64_t below = 0;  // strictly below the cut
      for (double x : proj) below += x < cut;
      if (below == 0) {  // every point at or above the median: cut just above the smallest value instead
        const double mn = *std::min_element(proj.begin(), proj.end());
        const double mx = *std::max_element(proj.begin(), proj.end());
        if (!(mx > mn)) {
          make_leaf(t.node, t.pts);
          continue;
        }
        cut = std::nextafter(mn, mx);
        below = 0;
        for (double x : proj) below += x < cut;
      }
      // Spill node: children are [x < cut + tau] and [x >= cut - tau]; each must hold <= rho of the points.
      bool spill = false;
      std::int64_t nl = below, nr = count - below;
      if (tau_ > 0.0) {
        std::int64_t l = 0, r = 0;
        for (double x : proj) {
          l += x < cut + tau_;
          r += x >= cut - tau_;
        }
        const std::int64_t extra = l + r - count;
        if (l <= rho_ * count && r <= rho_ * count && static_cast<double>(stored + extra) <= cap) {
          spill = true;
          nl = l;
          nr = r;
          stored += extra;
        }
      }
      Todo left{0, {}}, right{0, {}};
      left.pts.reserve(static_cast<std::size_t>(nl));
      right.pts.reserve(static_cast<std::size_t>(nr));
      for (std::int64_t i = 0; i < count; ++i) {
        const double x = proj[i];
        if (spill ? x < cut + tau_ : x < cut) left.pts.push_back(t.pts[i]);
        if (spill ? x >= cut - tau_ : x >= cut) right.pts.push_back(t.pts[i]);
      }
      std::vector<std::int32_t>().swap(t.pts);
      left.node = static_cast<std::int32_t>(nodes_.size());
      nodes_.emplace_back();
      right.node = static_cast<std::int32_t>(nodes_.size());
      nodes_.emplace_back();
      SpNode& nd = nodes_[t.node];
      nd.left = left.node;
      nd.right = right.node;
      nd.axis = static_cast<std::int64_t>(axes_.size());
      nd.cut = cut;
      nd.spill = spill;
      spill_nodes_ += spill;
      axes_.insert(axes_.end(), u.begin(), u.end());
      todo.push_back(std::move(left));
      todo.push_back(std::move(right));
    }
    nodes_.shrink_to_fit();
    axes_.shrink_to_fit();
    ids_.shrink_to_fit();
  }

  void search(MatrixView queries, int k, std::int64_t* ids, float* dists, const QueryParams* params,
              SearchStats* stats) const override {
    detail::validate_queries(queries, base_.rows, base_.cols, k, ids, dists, "spilltree");
    const int threads = detail::params_or(params, SpillQueryParams{}, "spilltree").threads;
    detail::for_each_query(queries.rows, threads, stats, [&](std::int64_t qi, SearchStats& local) {
      Query ctx{queries.row(qi), detail::TopK(k), {}, {}, &local};
      descend(0, ctx);
      ctx.top.write(ids + qi * k, dists + qi * k);
    });
  }

  std::unique_ptr<QueryParams> make_query_params(const ParamMap& given) const override {
    const ParamMap p = detail::query_params_with_defaults("spilltree", given);
    auto out = std::make_unique<SpillQueryParams>();
    out->threads = detail::parse_threads(p, "spilltree");
    return out;
  }

  std::size_t memory_bytes() const override {
    return detail::bytes_of(nodes_) + detail::bytes_of(axes_) + detail::bytes_of(ids_);
  }
  std::int64_t size() const override { return base_.rows; }
  std::int64_t dim() const override { return base_.cols; }

 private:
  double dot(const double* u, const float* x) const {
    double s = 0.0;
    for (std::int64_t j = 0; j < base_.cols; ++j) s += u[j] * static_cast<double>(x[j]);
    return s;
  }

  std::int32_t farthest(const std::vector<std::int32_t>& pts, std::int32_t from) const {
    const simd::Kernels& kern = simd::kernels();
    std::int32_t best = from;
    float best_d = -1.f;
    for (std::int32_t p : pts) {
      const float dd = kern.l2sq(base_.row(from), base_.row(p), base_.cols);
      if (dd > best_d) {
        best_d = dd;
        best = p;
      }
    }
    return best;
  }

  // u = unit vector between the node's two pivots; false when all its points coincide.
  bool pick_axis(const std::vector<std::int32_t>& pts, random::Engine& rng, std::vector<double>& u) const {
    const std::int32_t start = pts[random::uniform_below(rng, pts.size())];
    const std::int32_t a = farthest(pts, start), b = farthest(pts, a);
    double norm = 0.0;
    for (std::int64_t j = 0; j < base_.cols; ++j) {
      u[j] = static_cast<double>(base_.row(b)[j]) - base_.row(a)[j];
      norm += u[j] * u[j];
    }
    if (!(norm > 0.0)) return false;
    norm = std::sqrt(norm);
    for (double& x : u) x /= norm;
    return true;
  }

  void make_leaf(std::int32_t node, const std::vector<std::int32_t>& pts) {
    nodes_[node].left = -1;
    nodes_[node].right = static_cast<std::int32_t>(pts.size());
    nodes_[node].axis = static_cast<std::int64_t>(ids_.size());
    ids_.insert(ids_.end(), pts.begin(), pts.end());
  }

  // Per-query search state. `early` holds every id offered while fewer than k were held (none of them
  // evicted yet); `skip` the ids a fallback descent must not offer again (see descend()).
  struct Query {
    const float* q;
    detail::TopK top;
    std::vector<std::int32_t> early;
    std::vector<std::int32_t> skip;
    SearchStats* stats;
  };

  // Measures a leaf's points (prefetching ahead, like detail::rerank) and offers them to the top-k.
  void scan_leaf(const std::int32_t* cand, std::int64_t count, Query& ctx) const {
    constexpr std::int64_t kAhead = 16;
    const simd::Kernels& kern = simd::kernels();
    for (std::int64_t i = 0; i < std::min(count, kAhead); ++i) detail::prefetch_row(base_.row(cand[i]), base_.cols);
    for (std::int64_t i = 0; i < count; ++i) {
      if (i + kAhead < count) detail::prefetch_row(base_.row(cand[i + kAhead]), base_.cols);
      const std::int32_t id = cand[i];
      if (!ctx.skip.empty() && std::find(ctx.skip.begin(), ctx.skip.end(), id) != ctx.skip.end()) continue;
      const bool filling = !ctx.top.full();
      ctx.top.push(kern.l2sq(ctx.q, base_.row(id), base_.cols), id);
      ++ctx.stats->dist_evals;
      detail::touch(*ctx.stats, base_.row(id), sizeof(float) * base_.cols);
      if (filling) ctx.early.push_back(id);
    }
  }

  void descend(std::int32_t ni, Query& ctx) const {
    const SpNode& nd = nodes_[ni];
    ++ctx.stats->nodes_visited;
    detail::touch(*ctx.stats, &nd, sizeof(SpNode));
    if (nd.left < 0) {
      detail::touch(*ctx.stats, ids_.data() + nd.axis, sizeof(std::int32_t) * static_cast<std::size_t>(nd.right));
      scan_leaf(ids_.data() + nd.axis, nd.right, ctx);
      return;
    }
    const double x = dot(axes_.data() + nd.axis, ctx.q);
    detail::touch(*ctx.stats, axes_.data() + nd.axis, sizeof(axes_[0]) * static_cast<std::size_t>(base_.cols));
    const double gap = x - nd.cut;  // < 0: the query is on the left side
    const std::int32_t near = gap < 0 ? nd.left : nd.right, far = gap < 0 ? nd.right : nd.left;
    descend(near, ctx);
    if (nd.spill) {
      // Defeatist: the overlap stands in for backtracking. Only when the near side held fewer than k
      // points does the search go on into the far side, which shares the overlap's points with it:
      // every point offered so far is still held (nothing evicted below k), so those are skipped there.
      if (ctx.top.full()) return;
      std::vector<std::int32_t> saved = ctx.skip;
      ctx.skip = ctx.early;
      descend(far, ctx);
      ctx.skip = std::move(saved);
      return;
    }
    const float worst = ctx.top.worst();
    ++ctx.stats->bound_evals;
    if (worst < kNoDistance) {
      const double r = std::sqrt(static_cast<double>(worst));
      if (std::fabs(gap) > r + kTol * (std::fabs(x) + std::fabs(nd.cut) + r)) return;
    }
    descend(far, ctx);
  }

  double tau_, rho_;
  int leaf_;
  double budget_;
  std::uint64_t seed_;
  std::string tau_text_, rho_text_, budget_text_;
  MatrixView base_;
  std::vector<SpNode> nodes_;
  std::vector<double> axes_;       // one unit vector of d doubles per internal node
  std::vector<std::int32_t> ids_;  // leaf slots (a spilled point appears in several leaves)
  std::int64_t spill_nodes_ = 0;
};

std::unique_ptr<Index> make_spilltree(const ParamMap& p) {
  const double tau = param_double(p, "tau"), rho = param_double(p, "rho"), budget = param_double(p, "budget");
  const int leaf = param_int(p, "leaf"), seed = param_int(p, "seed");
  if (!(tau >= 0.0) || !std::isfinite(tau))
    throw SearchError("spilltree: tau must be a finite number >= 0, got " + p.at("tau"));
  if (!(rho >= 0.5 && rho < 1.0)) throw SearchError("spilltree: rho must be in [0.5, 1), got " + p.at("rho"));
  if (!(budget >= 1.0) || !std::isfinite(budget))
    throw SearchError("spilltree: budget must be a finite number >= 1, got " + p.at("budget"));
  if (leaf < 1 || leaf > 1 << 20) throw SearchError("spilltree: leaf must be in [1, 2^20], got " + std::to_string(leaf));
  if (seed < 0) throw SearchError("spilltree: seed must be >= 0, got " + std::to_string(seed));
  return std::make_unique<SpillTree>(tau, rho, leaf, budget, static_cast<std::uint64_t>(seed), param_text(tau),
                                     param_text(rho), param_text(budget));
}

}  // namespace

POSEBENCH_REGISTER_INDEX(MethodInfo{
    "spilltree", "posebench",
    "hybrid spill tree (Liu et al. 2004): overlapping nodes searched defeatist, backtracking elsewhere; exact at tau=0",
    {ParamInfo{"tau", "0.1", ParamInfo::Kind::Build,
               "overlap: points within tau (true distance) of a cut go to both sides; 0 = exact metric tree"},
     ParamInfo{"rho", "0.7", ParamInfo::Kind::Build, "a spill child may hold at most this fraction of its node"},
     ParamInfo{"budget", "4", ParamInfo::Kind::Build, "stored points at most budget x n (spills granted top down)"},
     ParamInfo{"leaf", "16", ParamInfo::Kind::Build, "points per leaf"},
     ParamInfo{"seed", "1", ParamInfo::Kind::Build, "random seed of the pivot choice"},
     detail::threads_param(SpillQueryParams{}.threads)},
    make_spilltree,
    MethodTraits::exact_when("tau", "0", MethodTraits::Bound::None,
                             {"spilltree(tau=0)", "spilltree(tau=0,leaf=1)", "spilltree(tau=0,leaf=40)",
                              "spilltree", "spilltree(tau=0.2,rho=0.9)"})});

}  // namespace posebench::search
