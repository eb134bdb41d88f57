// kdtree: exact k-NN kd-tree over the principal-axis projection of the base (projection.h).
//
// Choices, each decided by timing the alternatives on real pose databases (the figures are in the
// generated report, `make bench`, not here, where they would go stale):
//   rotate=pca over rotate=none: principal axes are the decisive choice (far fewer full distances).
//   split=median over split=midpoint: slightly faster, and every leaf is full.
//   pcs = 16: fewer coordinates let more candidates through the leaf filter, more cost memory and
//         time per bound; 16 is where the two balance for d = 48.
//   leaf = 16: larger leaves were within noise; 16 fills one SIMD block. Prefetching candidate rows helps.
// - Splits along principal axes: the tree is built in the rotated space over the p leading principal
//   coordinates (build param pcs, default 16), cutting the widest coordinate of each node. Pose data's
//   variance is concentrated in a few axes, so cells shrink fastest along the directions that matter.
// - Leaf-aligned median splits: the left child gets ceil(leaves/2) * leaf points, so every leaf is full
//   and the tree balanced; a leaf of 16 points is one SoA block = one AVX-512 FMA per coordinate.
// - Bounds: each internal node stores the gap between its children along the cut coordinate (max of
//   the left child, min of the right), and the search keeps, per coordinate, the query's offset to
//   the current cell (Arya & Mount's incremental distance), so the bound of a child costs O(1) and is
//   the exact squared distance from the query to the hyper-rectangle implied by the cuts above it.
// - Search order: depth-first, nearer child first; a far child is skipped when its bound exceeds the
//   current k-th best (times kPruneSlack, see projection.h).
// - Leaves: partial distances over the p projected coordinates (lower bounds) filter candidates, whose
//   exact distance is then taken on the original base row: results are bit-identical to brute force.
// Distances: squared inside, true Euclidean in the output.
// Memory beyond the base: n × p floats of projected copy, n int32 ids, 16 bytes per node, the p × d
// projection. For d = 48, p = 16 that is about 0.36 of the base.
#include <algorithm>
#include <cstring>
#include <numeric>

#include "search/common.h"
#include "search/projection.h"
#include "search/registry.h"

namespace posebench::search {
namespace {

struct Node {
  float lo_max = 0.f;    // internal: largest cut coordinate among the left child's points
  float hi_min = 0.f;    // internal: smallest cut coordinate among the right child's points
  std::int32_t a = 0;    // internal: index of the right child (left child is this + 1); leaf: first slot
  std::int16_t dim = -1; // internal: cut coordinate (projected space); leaf: -1
  std::uint16_t count = 0;  // leaf: number of points (<= leaf <= 4096)
};
static_assert(sizeof(Node) == 16);

enum class Split { Median, Midpoint };

struct KdQueryParams final : QueryParams {
  int threads = 0;  // batch OpenMP threads; 0: OpenMP default
};

// bounds=box: each node keeps its points' bounding box in the p projected coordinates and the range of
// their residual norms |x - mean - R^T R (x - mean)| (the part of x the p axes do not see); a node's
// bound is the squared distance from the projected query to the box plus the squared gap between the
// query's residual norm and that range (the residual of q - x is at least the difference of the two
// norms). bounds=cuts: the incremental cell bound (the cuts above a node only).
enum class Bounds { Box, Cuts };
enum class Order { Best, Depth };

class KdTree final : public Index {
 public:
  KdTree(int leaf, int pcs, bool pca, Split split, Bounds bounds, Order order)
      : leaf_(leaf), pcs_(pcs), pca_(pca), split_(split), bounds_(bounds), order_kind_(order) {}

  std::string spec() const override {
    return "kdtree(bounds=" + std::string(bounds_ == Bounds::Box ? "box" : "cuts") + ",leaf=" + std::to_string(leaf_) +
           ",order=" + (order_kind_ == Order::Best ? "best" : "depth") + ",pcs=" + std::to_string(pcs_) +
           ",rotate=" + (pca_ ? "pca" : "none") + ",split=" + (split_ == Split::Median ? "median" : "midpoint") + ")";
  }

  void build(MatrixView base) override {
    detail::ProjectedBase projected = detail::project_base(base, pcs_, pca_, "kdtree");
    base_ = base;
    proj_ = std::move(projected.proj);
    p_ = proj_.p;
    const std::int64_t n = base.rows;
    coords_ = std::move(projected.coords);
    order_ = std::move(projected.order);
    nodes_.clear();
    boxes_.clear();
    store_ = detail::BlockStore{};
    store_.p = p_;
    nodes_.reserve(static_cast<std::size_t>(2 * (n / leaf_ + 1)));
    if (bounds_ == Bounds::Box) {
      residual_.resize(static_cast<std::size_t>(n));
      for (std::int64_t i = 0; i < n; ++i) residual_[i] = residual_norm(base.row(i), coords_.data() + i * p_);
      boxes_.reserve(static_cast<std::size_t>(2 * (n / leaf_ + 1) * (2 * p_ + 2)));
    }
    build_node(0, n);
    nodes_.shrink_to_fit();
    boxes_.shrink_to_fit();
    std::vector<float>().swap(residual_);
    store_.values.shrink_to_fit();
    store_.ids.shrink_to_fit();
    std::vector<float>().swap(coords_);
    std::vector<std::int32_t>().swap(order_);
  }

  void search(MatrixView queries, int k, std::int64_t* ids, float* dists, const QueryParams* params,
              SearchStats* stats) const override {
    detail::validate_queries(queries, base_.rows, base_.cols, k, ids, dists, "kdtree");
    const int threads = detail::params_or(params, KdQueryParams{}, "kdtree").threads;
    detail::for_each_query(queries.rows, threads, stats, [&](std::int64_t qi, SearchStats& local) {
      Query ctx{queries.row(qi), detail::TopK(k), std::vector<float>(static_cast<std::size_t>(2 * p_), 0.f), &local};
      proj_.apply(ctx.q, ctx.buf.data());
      if (bounds_ == Bounds::Cuts) {
        descend(0, 0.f, ctx);
      } else {
        const float rq = residual_norm(ctx.q, ctx.buf.data());
        if (order_kind_ == Order::Best)
          best_first(rq, ctx);
        else
          descend_box(0, box_bound(0, ctx.buf.data(), rq), rq, ctx);
      }
      ctx.top.write(ids + qi * k, dists + qi * k);
    });
  }

  std::unique_ptr<QueryParams> make_query_params(const ParamMap& given) const override {
    const ParamMap p = detail::query_params_with_defaults("kdtree", given);
    auto out = std::make_unique<KdQueryParams>();
    out->threads = param_int(p, "threads");
    if (out->threads < 0) throw SearchError("kdtree: threads must be >= 0 (0 = OpenMP default)");
    return out;
  }

  std::size_t memory_bytes() const override {
    return detail::bytes_of(nodes_) + detail::bytes_of(boxes_) + store_.memory_bytes() + proj_.memory_bytes();
  }
  std::int64_t size() const override { return base_.rows; }
  std::int64_t dim() const override { return base_.cols; }

 private:
  struct Query {
    const float* q;
    detail::TopK top;
    std::vector<float> buf;  // [0, p): projected query; [p, 2p): offset of the query to the cell per coordinate
    SearchStats* stats;
  };

  // |x - mean - R^T y|, y = R (x - mean) the p stored (float) coordinates: the residual vector itself
  // is formed in double, so no cancellation (unlike sqrt(|x - mean|^2 - |y|^2) near zero).
  float residual_norm(const float* x, const float* y) const {
    double r2 = 0;
    for (std::int64_t j = 0; j < base_.cols; ++j) {
      double c = static_cast<double>(x[j]) - proj_.mean[j];
      for (int a = 0; a < p_; ++a) c -= static_cast<double>(proj_.axes[a * base_.cols + j]) * y[a];
      r2 += c * c;
    }
    return static_cast<float>(std::sqrt(r2));
  }

  // Box of node ni: boxes_[ni * (2p + 2) ...] = lo[p], hi[p], residual min, residual max.
  const float* box_of(std::int32_t ni) const { return boxes_.data() + std::size_t(ni) * (2 * p_ + 2); }

  float box_bound(std::int32_t ni, const float* qr, float rq) const {
    const float* b = box_of(ni);
    float s = 0.f;
#pragma omp simd reduction(+ : s)
    for (int j = 0; j < p_; ++j) {
      const float g = std::max(std::max(b[j] - qr[j], qr[j] - b[p_ + j]), 0.f);
      s += g * g;
    }
    // The stored range was widened at build for rounding (build_node).
    const float gr = std::max(std::max(b[2 * p_] - rq, rq - b[2 * p_ + 1]), 0.f);
    return s + gr * gr;
  }

  void build_node(std::int64_t lo, std::int64_t hi) {
    const std::int64_t count = hi - lo;
    const std::int32_t me = static_cast<std::int32_t>(nodes_.size());
    nodes_.emplace_back();
    if (bounds_ == Bounds::Box) {
      boxes_.resize(boxes_.size() + static_cast<std::size_t>(2 * p_ + 2));
      float* b = boxes_.data() + std::size_t(me) * (2 * p_ + 2);
      std::fill(b, b + p_, std::numeric_limits<float>::infinity());
      std::fill(b + p_, b + 2 * p_, -std::numeric_limits<float>::infinity());
      float rlo = std::numeric_limits<float>::infinity(), rhi = 0.f;
      for (std::int64_t i = lo; i < hi; ++i) {
        const float* c = coords_.data() + std::int64_t(order_[i]) * p_;
        for (int j = 0; j < p_; ++j) {
          b[j] = std::min(b[j], c[j]);
          b[p_ + j] = std::max(b[p_ + j], c[j]);
        }
        rlo = std::min(rlo, residual_[order_[i]]);
        rhi = std::max(rhi, residual_[order_[i]]);
      }
      // Widened by a relative 1e-4 and 10 micrometres: the float projection rounds, and the bound must
      // never exceed a true distance by more than kPruneSlack allows.
      b[2 * p_] = std::max(0.f, rlo * (1.f - 1e-4f) - 1e-5f);
      b[2 * p_ + 1] = rhi * (1.f + 1e-4f) + 1e-5f;
    }
    if (count <= leaf_) {
      nodes_[me].a = static_cast<std::int32_t>(store_.append(proj_, base_, order_.data() + lo, count, scratch_));
      nodes_[me].count = static_cast<std::uint16_t>(count);
      return;
    }
    // Widest projected coordinate of this node's points.
    std::vector<float> mn(p_, std::numeric_limits<float>::infinity()), mx(p_, -std::numeric_limits<float>::infinity());
    for (std::int64_t i = lo; i < hi; ++i) {
      const float* c = coords_.data() + std::int64_t(order_[i]) * p_;
      for (int j = 0; j < p_; ++j) {
        mn[j] = std::min(mn[j], c[j]);
        mx[j] = std::max(mx[j], c[j]);
      }
    }
    int dim = 0;
    for (int j = 1; j < p_; ++j)
      if (mx[j] - mn[j] > mx[dim] - mn[dim]) dim = j;
    auto coord = [&](std::int32_t id) { return coords_[std::size_t(id) * p_ + dim]; };
    std::int64_t mid;
    if (mx[dim] - mn[dim] <= 0.f) {
      mid = lo + count / 2;  // all points equal in every kept coordinate: any split is exact
    } else if (split_ == Split::Median) {
      const std::int64_t leaves = (count + leaf_ - 1) / leaf_;
      mid = lo + std::min(count - 1, ((leaves + 1) / 2) * leaf_);
      std::nth_element(order_.begin() + lo, order_.begin() + mid, order_.begin() + hi,
                       [&](std::int32_t a, std::int32_t b) { return coord(a) < coord(b); });
    } else {  // sliding midpoint
      const float cut = 0.5f * (mn[dim] + mx[dim]);
      auto it = std::partition(order_.begin() + lo, order_.begin() + hi,
                               [&](std::int32_t a) { return coord(a) < cut; });
      mid = it - order_.begin();
      if (mid == lo) {
        auto m = std::min_element(order_.begin() + lo, order_.begin() + hi,
                                  [&](std::int32_t a, std::int32_t b) { return coord(a) < coord(b); });
        std::iter_swap(order_.begin() + lo, m);
        mid = lo + 1;
      } else if (mid == hi) {
        auto m = std::max_element(order_.begin() + lo, order_.begin() + hi,
                                  [&](std::int32_t a, std::int32_t b) { return coord(a) < coord(b); });
        std::iter_swap(order_.begin() + hi - 1, m);
        mid = hi - 1;
      }
    }
    float lo_max = -std::numeric_limits<float>::infinity(), hi_min = std::numeric_limits<float>::infinity();
    for (std::int64_t i = lo; i < mid; ++i) lo_max = std::max(lo_max, coord(order_[i]));
    for (std::int64_t i = mid; i < hi; ++i) hi_min = std::min(hi_min, coord(order_[i]));
    build_node(lo, mid);
    const std::int32_t right = static_cast<std::int32_t>(nodes_.size());
    build_node(mid, hi);
    Node& nd = nodes_[me];
    nd.lo_max = lo_max;
    nd.hi_min = hi_min;
    nd.a = right;
    nd.dim = static_cast<std::int16_t>(dim);
  }

  // rd: squared distance from the projected query to this node's cell (a lower bound for its points).
  void descend(std::int32_t ni, float rd, Query& ctx) const {
    const Node& nd = nodes_[ni];
    ++ctx.stats->nodes_visited;
    if (nd.dim < 0) {
      store_.scan(nd.a, nd.count, ctx.buf.data(), ctx.q, base_, ctx.top, *ctx.stats);
      return;
    }
    const float qv = ctx.buf[nd.dim];
    float& off = ctx.buf[p_ + nd.dim];
    const float old = off;
    const float off_left = std::max(old, qv - nd.lo_max);
    const float off_right = std::max(old, nd.hi_min - qv);
    const float rd_left = rd - old * old + off_left * off_left;
    const float rd_right = rd - old * old + off_right * off_right;
    const bool left_first = off_left <= off_right;
    const std::int32_t first = left_first ? ni + 1 : nd.a, second = left_first ? nd.a : ni + 1;
    const float rd1 = left_first ? rd_left : rd_right, rd2 = left_first ? rd_right : rd_left;
    const float o1 = left_first ? off_left : off_right, o2 = left_first ? off_right : off_left;
    if (rd1 <= ctx.top.worst() * detail::kPruneSlack) {
      off = o1;
      descend(first, rd1, ctx);
    }
    if (rd2 <= ctx.top.worst() * detail::kPruneSlack) {
      off = o2;
      descend(second, rd2, ctx);
    }
    off = old;
  }

  // Best-first (Arya & Mount's priority search): pop the node with the smallest bound, walk down to a
  // leaf along nearer children, queueing each farther child with its bound; stop when the smallest
  // queued bound exceeds the k-th best. Exact: a node is dropped only when its bound proves it useless.
  void best_first(float rq, Query& ctx) const {
    const float* qr = ctx.buf.data();
    using Entry = std::pair<float, std::int32_t>;
    thread_local std::vector<Entry> heap;
    heap.clear();
    auto cmp = [](const Entry& a, const Entry& b) { return a.first > b.first; };
    heap.emplace_back(box_bound(0, qr, rq), 0);
    while (!heap.empty()) {
      std::pop_heap(heap.begin(), heap.end(), cmp);
      auto [bound, ni] = heap.back();
      heap.pop_back();
      if (bound > ctx.top.worst() * detail::kPruneSlack) break;
      for (;;) {
        const Node& nd = nodes_[ni];
        ++ctx.stats->nodes_visited;
        if (nd.dim < 0) {
          store_.scan(nd.a, nd.count, qr, ctx.q, base_, ctx.top, *ctx.stats);
          break;
        }
        const std::int32_t l = ni + 1, r = nd.a;
        const float bl = box_bound(l, qr, rq), br = box_bound(r, qr, rq);
        const bool left_first = bl <= br;
        const std::int32_t near = left_first ? l : r, far = left_first ? r : l;
        const float bn = left_first ? bl : br, bf = left_first ? br : bl;
        const float limit = ctx.top.worst() * detail::kPruneSlack;
        if (bf <= limit) {
          heap.emplace_back(bf, far);
          std::push_heap(heap.begin(), heap.end(), cmp);
        }
        if (bn > limit) break;
        ni = near;
      }
    }
  }

  void descend_box(std::int32_t ni, float bound, float rq, Query& ctx) const {
    const Node& nd = nodes_[ni];
    ++ctx.stats->nodes_visited;
    if (nd.dim < 0) {
      store_.scan(nd.a, nd.count, ctx.buf.data(), ctx.q, base_, ctx.top, *ctx.stats);
      return;
    }
    (void)bound;
    const std::int32_t l = ni + 1, r = nd.a;
    const float bl = box_bound(l, ctx.buf.data(), rq), br = box_bound(r, ctx.buf.data(), rq);
    const bool left_first = bl <= br;
    const std::int32_t first = left_first ? l : r, second = left_first ? r : l;
    const float b1 = left_first ? bl : br, b2 = left_first ? br : bl;
    if (b1 <= ctx.top.worst() * detail::kPruneSlack) descend_box(first, b1, rq, ctx);
    if (b2 <= ctx.top.worst() * detail::kPruneSlack) descend_box(second, b2, rq, ctx);
  }

  int leaf_, pcs_;
  bool pca_;
  Split split_;
  Bounds bounds_;
  Order order_kind_;
  std::vector<float> boxes_;     // bounds=box: per node lo[p], hi[p], residual min, max
  std::vector<float> residual_;  // build-time only: residual norm per base row
  MatrixView base_;
  int p_ = 0;
  detail::Projection proj_;
  detail::BlockStore store_;
  std::vector<Node> nodes_;
  // Build-time only (released at the end of build()).
  std::vector<float> coords_;
  std::vector<std::int32_t> order_;
  std::vector<float> scratch_;
};

std::unique_ptr<Index> make_kdtree(const ParamMap& p) {
  const int leaf = param_int(p, "leaf"), pcs = param_int(p, "pcs");
  const std::string rotate = param_string(p, "rotate"), split = param_string(p, "split");
  if (leaf < 1 || leaf > 4096) throw SearchError("kdtree: leaf must be in [1, 4096], got " + std::to_string(leaf));
  if (pcs < 1) throw SearchError("kdtree: pcs must be >= 1, got " + std::to_string(pcs));
  if (rotate != "pca" && rotate != "none")
    throw SearchError("kdtree: rotate must be 'pca' or 'none', got '" + rotate + "'");
  if (split != "median" && split != "midpoint")
    throw SearchError("kdtree: split must be 'median' or 'midpoint', got '" + split + "'");
  const std::string bounds = param_string(p, "bounds"), order = param_string(p, "order");
  if (bounds != "box" && bounds != "cuts") throw SearchError("kdtree: bounds must be 'box' or 'cuts', got '" + bounds + "'");
  if (order != "best" && order != "depth") throw SearchError("kdtree: order must be 'best' or 'depth', got '" + order + "'");
  if (bounds == "cuts" && order == "best")
    throw SearchError("kdtree: order=best needs bounds=box (the cut bound is incremental along one path)");
  return std::make_unique<KdTree>(leaf, pcs, rotate == "pca", split == "median" ? Split::Median : Split::Midpoint,
                                  bounds == "box" ? Bounds::Box : Bounds::Cuts,
                                  order == "best" ? Order::Best : Order::Depth);
}

}  // namespace

POSEBENCH_REGISTER_INDEX(MethodInfo{
    "kdtree", "posebench",
    "exact kd-tree on principal axes: leaf-aligned median splits, incremental cell bounds, SIMD leaf blocks",
    {ParamInfo{"bounds", "box", ParamInfo::Kind::Build,
               "box: per-node bounding box on the principal axes plus residual-norm range; cuts: incremental cell bound"},
     ParamInfo{"leaf", "16", ParamInfo::Kind::Build, "points per leaf (a multiple of 16 fills SIMD blocks)"},
     ParamInfo{"order", "depth", ParamInfo::Kind::Build, "depth: depth-first, nearer child first; best: priority queue (bounds=box)"},
     ParamInfo{"pcs", "16", ParamInfo::Kind::Build,
               "principal coordinates kept for splits and leaf lower bounds (clamped to d)"},
     ParamInfo{"rotate", "pca", ParamInfo::Kind::Build, "pca: split along principal axes; none: original axes"},
     ParamInfo{"split", "median", ParamInfo::Kind::Build,
               "median: leaf-aligned median of the widest coordinate; midpoint: sliding midpoint"},
     ParamInfo{"threads", "0", ParamInfo::Kind::Query, "OpenMP threads for a batch (0: OpenMP default)"}},
    make_kdtree,
    MethodTraits::always_exact({"kdtree", "kdtree(leaf=1)", "kdtree(leaf=40,pcs=3)",
                                "kdtree(rotate=none,split=midpoint)", "kdtree(pcs=64)", "kdtree(bounds=cuts)",
                                "kdtree(order=best)", "kdtree(order=best,leaf=1,pcs=3)"})});

}  // namespace posebench::search
