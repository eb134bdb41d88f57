// bbd: balanced box-decomposition tree (Arya, Mount, Netanyahu, Silverman & Wu, "An optimal algorithm
// for approximate nearest neighbor searching in fixed dimensions", J. ACM 45(6), 1998) with priority
// search and the (1+eps) guarantee.
//
// Guarantee (query param eps >= 0, eps = 0 is exact): every returned i-th neighbour's TRUE Euclidean
// distance is at most (1 + eps) times the true i-th nearest distance. This is ANN's convention. FLANN
// and nanoflann apply their eps to SQUARED distances (their bound is (1+eps) on d^2, i.e. about
// (1+eps/2) on d), so the same number means a looser search here than there.
// Why it holds: a cell (or point) is skipped only when a lower bound b of its true distance satisfies
// b * (1+eps) > d_k, the current k-th best distance, which only decreases. If a true i-th-or-closer
// point x was skipped, the i-th returned distance a_i <= d_k(final) < (1+eps) |x - q| <=
// (1+eps) * (true i-th distance). Comparisons are made on squared values with (1+eps)^2.
//
// Decomposition (in the principal-axis projection of projection.h, p = pcs coordinates; cell bounds
// and leaf partial distances are lower bounds of true distances, so the argument above still holds):
// - fair split: cut the cell's longest side at its midpoint (among near-longest sides, the one where
//   the points spread most); if every point falls on one side, the cut slides to the nearest point
//   (ANN's sliding midpoint), so no child is empty.
// - shrink: when the points' tight bounding box leaves a gap of at least half the cell's longest side
//   on two or more sides, the node shrinks to that inner box (ANN's "simple shrink" rule, which its
//   bd-tree uses by default). The outer child then holds no point and is not stored. Shrinks are what
//   make a bbd cell hug clustered data - pose databases are strings of nearby frames along clips.
// - priority search: cells are visited in increasing order of their lower-bound distance from a
//   min-heap; descending a popped cell to its leaf enqueues each farther child with an incremental
//   bound (Arya & Mount), shrink children get the exact distance to the inner box.
// Distances: squared inside, true Euclidean in the output, exact (measured on the base row).
#include <algorithm>
#include <cmath>
#include <numeric>
#include <queue>

#include "search/common.h"
#include "search/projection.h"
#include "search/registry.h"
#include "search/saved.h"
#include "search/tree_stream.h"

namespace posebench::search {
namespace {

enum : std::int32_t { kLeaf = -1, kShrink = -2 };

struct BNode {
  std::int32_t kind = kLeaf;  // >= 0: split coordinate; kLeaf; kShrink
  float cut = 0.f;            // split: cut value (left child: coordinate < cut)
  float lo = 0.f, hi = 0.f;   // split: the cell's extent along the cut coordinate
  std::int32_t a = 0;         // split: left child; shrink: inner child; leaf: first slot
  std::int32_t b = 0;         // split: right child; shrink: index of the inner box; leaf: point count
};

struct BbdQueryParams final : QueryParams {
  double eps = 0.0;
  int threads = 0;  // batch OpenMP threads; 0: OpenMP default
};

class BbdTree final : public Index, private detail::StreamTree {
 public:
  BbdTree(int leaf, int pcs) : leaf_(leaf), pcs_(pcs) {}

  std::string spec() const override {
    return "bbd(leaf=" + std::to_string(leaf_) + ",pcs=" + std::to_string(pcs_) + ")";
  }

  void build(MatrixView base) override {
    detail::ProjectedBase projected = detail::project_base(base, pcs_, true, "bbd");
    base_ = base;
    forget_stream_bounds();
    proj_ = std::move(projected.proj);
    p_ = proj_.p;
    const std::int64_t n = base.rows;
    coords_ = std::move(projected.coords);
    order_ = std::move(projected.order);
    nodes_.clear();
    boxes_.clear();
    store_ = detail::BlockStore{};
    store_.p = p_;
    std::vector<float> lo(p_), hi(p_);
    tight_box(0, n, lo.data(), hi.data());
    root_lo_ = lo;
    root_hi_ = hi;
    build_node(0, n, lo, hi);
    nodes_.shrink_to_fit();
    boxes_.shrink_to_fit();
    store_.values.shrink_to_fit();
    store_.ids.shrink_to_fit();
    std::vector<float>().swap(coords_);
    std::vector<std::int32_t>().swap(order_);
  }

  void search(MatrixView queries, int k, std::int64_t* ids, float* dists, const QueryParams* params,
              SearchStats* stats) const override {
    detail::validate_queries(queries, base_.rows, base_.cols, k, ids, dists, "bbd");
    // A copy: with params == nullptr, params_or returns the temporary defaults, gone after this line.
    const BbdQueryParams qp = detail::params_or(params, BbdQueryParams{}, "bbd");
    const double eps = qp.eps;
    const float factor = static_cast<float>((1.0 + eps) * (1.0 + eps));
    detail::for_each_query(queries.rows, qp.threads, stats, [&](std::int64_t qi, SearchStats& local) {
      detail::TopK top(k);
      std::vector<float> qr(static_cast<std::size_t>(p_));
      proj_.apply(queries.row(qi), qr.data());
      proj_.touch(local);
      search_one(queries.row(qi), qr.data(), factor, top, local);
      top.write(ids + qi * k, dists + qi * k);
    });
  }

  std::unique_ptr<QueryParams> make_query_params(const ParamMap& given) const override {
    const ParamMap p = detail::query_params_with_defaults("bbd", given);
    auto out = std::make_unique<BbdQueryParams>();
    out->eps = param_double(p, "eps");
    if (!(out->eps >= 0.0) || !std::isfinite(out->eps))
      throw SearchError("bbd: eps must be a finite number >= 0, got " + p.at("eps"));
    out->threads = detail::parse_threads(p, "bbd");
    return out;
  }

  std::size_t memory_bytes() const override {
    return detail::bytes_of(nodes_) + detail::bytes_of(boxes_) + store_.memory_bytes() + proj_.memory_bytes() +
           detail::bytes_of(root_lo_) + detail::bytes_of(root_hi_);
  }
  std::int64_t size() const override { return base_.rows; }
  std::int64_t dim() const override { return base_.cols; }

  // Saved state (search/saved.h): projection, leaf blocks, nodes, shrink boxes, the root box.
  MatrixView saved_base() const override { return base_; }
  void save_state(IndexWriter& out) const override {
    detail::save_projection(out, proj_);
    detail::save_block_store(out, store_);
    out.vec(nodes_);
    out.vec(boxes_);
    out.vec(root_lo_);
    out.vec(root_hi_);
  }
  void load_state(IndexReader& in, MatrixView base) override {
    proj_ = detail::load_projection(in, base.cols);
    p_ = proj_.p;
    store_ = detail::load_block_store(in, p_, base.rows);
    nodes_ = in.vec<BNode>("bbd nodes");
    boxes_ = in.vec<float>("bbd boxes");
    root_lo_ = in.vec<float>("bbd root box");
    root_hi_ = in.vec<float>("bbd root box");
    const auto nn = static_cast<std::int64_t>(nodes_.size());
    const auto nboxes = static_cast<std::int64_t>(boxes_.size() / (2 * p_));
    in.check(nn > 0 && boxes_.size() % (2 * p_) == 0 && root_lo_.size() == std::size_t(p_) &&
                 root_hi_.size() == std::size_t(p_),
             "bbd: nodes or boxes of the wrong shape");
    std::vector<std::pair<std::int64_t, std::int64_t>> leaves;
    for (std::int64_t i = 0; i < nn; ++i) {
      const BNode& nd = nodes_[i];
      const bool ok = nd.kind == kLeaf     ? nd.b >= 0
                      : nd.kind == kShrink ? nd.b >= 0 && nd.b < nboxes
                                           : nd.kind >= 0 && nd.kind < p_;
      in.check(ok, "bbd: node " + std::to_string(i) + " is inconsistent");
      if (nd.kind == kLeaf) leaves.emplace_back(nd.a, nd.b);
    }
    detail::check_leaf_ranges(in, leaves, store_.ids, "bbd");
    detail::check_tree(in, nn, "bbd", [&](std::int64_t i, auto&& add) {
      const BNode& nd = nodes_[i];
      if (nd.kind == kShrink) add(nd.a);
      if (nd.kind >= 0) add(nd.a), add(nd.b);
    });
    base_ = base;
    forget_stream_bounds();
  }

 protected:
  // Warm streams only at eps = 0 (exact); an approximate bbd streams cold through search().
  std::unique_ptr<StreamSearch> make_stream(int k, const QueryParams* params, const StreamOptions& o) const override {
    if (detail::params_or(params, BbdQueryParams{}, "bbd").eps != 0.0) return Index::make_stream(k, params, o);
    return detail::make_tree_stream(*this, *this, k, params, o);
  }

 private:
  // Warm-stream hooks (search/tree_stream.h).
  const detail::Projection& stream_projection() const override { return proj_; }
  MatrixView stream_base() const override { return base_; }
  void stream_search_bounded(const float* q, const float* qr, detail::TopK& top, SearchStats& st) const override {
    search_one(q, qr, 1.f, top, st);
  }

  void tight_box(std::int64_t b, std::int64_t e, float* lo, float* hi) const {
    std::fill(lo, lo + p_, std::numeric_limits<float>::infinity());
    std::fill(hi, hi + p_, -std::numeric_limits<float>::infinity());
    for (std::int64_t i = b; i < e; ++i) {
      const float* c = coords_.data() + std::int64_t(order_[i]) * p_;
      for (int j = 0; j < p_; ++j) {
        lo[j] = std::min(lo[j], c[j]);
        hi[j] = std::max(hi[j], c[j]);
      }
    }
  }

  std::int32_t make_leaf(std::int64_t b, std::int64_t e) {
    const std::int32_t me = static_cast<std::int32_t>(nodes_.size());
    nodes_.emplace_back();
    nodes_[me].kind = kLeaf;
    nodes_[me].a = static_cast<std::int32_t>(store_.append(proj_, base_, order_.data() + b, e - b, scratch_));
    nodes_[me].b = static_cast<std::int32_t>(e - b);
    return me;
  }

  // Builds the subtree of points order_[b, e) inside the cell [lo, hi]; returns its node index.
  std::int32_t build_node(std::int64_t b, std::int64_t e, std::vector<float> lo, std::vector<float> hi) {
    const std::int64_t n = e - b;
    if (n <= leaf_) return make_leaf(b, e);
    std::vector<float> tlo(p_), thi(p_);
    tight_box(b, e, tlo.data(), thi.data());
    float max_side = 0.f, max_spread = 0.f;
    for (int j = 0; j < p_; ++j) {
      max_side = std::max(max_side, hi[j] - lo[j]);
      max_spread = std::max(max_spread, thi[j] - tlo[j]);
    }
    if (max_spread <= 0.f) return make_leaf(b, e);  // all points equal in the kept coordinates

    // Shrink: sides where the gap to the tight box is at least half the longest side.
    constexpr float kGap = 0.5f;
    constexpr int kMinSides = 2;
    int sides = 0;
    std::vector<float> ilo = lo, ihi = hi;
    for (int j = 0; j < p_; ++j) {
      if (tlo[j] - lo[j] >= kGap * max_side) {
        ilo[j] = tlo[j];
        ++sides;
      }
      if (hi[j] - thi[j] >= kGap * max_side) {
        ihi[j] = thi[j];
        ++sides;
      }
    }
    if (sides >= kMinSides) {
      const std::int32_t me = static_cast<std::int32_t>(nodes_.size());
      nodes_.emplace_back();
      const std::int32_t box = static_cast<std::int32_t>(boxes_.size() / (2 * p_));
      boxes_.insert(boxes_.end(), ilo.begin(), ilo.end());
      boxes_.insert(boxes_.end(), ihi.begin(), ihi.end());
      const std::int32_t inner = build_node(b, e, ilo, ihi);
      nodes_[me].kind = kShrink;
      nodes_[me].a = inner;
      nodes_[me].b = box;
      return me;
    }

    // Fair split: among the sides within 1% of the longest, the one where the points spread most.
    int dim = -1;
    for (int j = 0; j < p_; ++j)
      if (hi[j] - lo[j] >= 0.99f * max_side && thi[j] > tlo[j] && (dim < 0 || thi[j] - tlo[j] > thi[dim] - tlo[dim]))
        dim = j;
    if (dim < 0)  // the longest sides hold no spread: cut the widest spread instead
      for (int j = 0; j < p_; ++j)
        if (dim < 0 || thi[j] - tlo[j] > thi[dim] - tlo[dim]) dim = j;
    float cut = 0.5f * (lo[dim] + hi[dim]);
    auto coord = [&](std::int32_t id) { return coords_[std::size_t(id) * p_ + dim]; };
    std::int64_t mid;
    if (cut <= tlo[dim]) {  // slide down to the smallest point: it (and its equals) go left
      cut = tlo[dim];
      mid = std::partition(order_.begin() + b, order_.begin() + e, [&](std::int32_t i) { return coord(i) <= cut; }) -
            order_.begin();
      cut = std::nextafter(cut, std::numeric_limits<float>::infinity());
    } else if (cut > thi[dim]) {  // slide up to the largest point: it (and its equals) go right
      cut = thi[dim];
      mid = std::partition(order_.begin() + b, order_.begin() + e, [&](std::int32_t i) { return coord(i) < cut; }) -
            order_.begin();
    } else {
      mid = std::partition(order_.begin() + b, order_.begin() + e, [&](std::int32_t i) { return coord(i) < cut; }) -
            order_.begin();
    }
    const std::int32_t me = static_cast<std::int32_t>(nodes_.size());
    nodes_.emplace_back();
    std::vector<float> left_hi = hi, right_lo = lo;
    left_hi[dim] = cut;
    right_lo[dim] = cut;
    const std::int32_t left = build_node(b, mid, lo, left_hi);
    const std::int32_t right = build_node(mid, e, right_lo, hi);
    BNode& nd = nodes_[me];
    nd.kind = dim;
    nd.cut = cut;
    nd.lo = lo[dim];
    nd.hi = hi[dim];
    nd.a = left;
    nd.b = right;
    return me;
  }

  float box_distance(const float* lo, const float* hi, const float* qr) const {
    float s = 0.f;
    for (int j = 0; j < p_; ++j) {
      const float t = qr[j] < lo[j] ? lo[j] - qr[j] : (qr[j] > hi[j] ? qr[j] - hi[j] : 0.f);
      s += t * t;
    }
    return s;
  }

  void search_one(const float* q, const float* qr, float factor, detail::TopK& top, SearchStats& st) const {
    using Entry = std::pair<float, std::int32_t>;  // (lower bound of squared distance, node)
    std::vector<Entry> heap;
    heap.reserve(64);
    auto cmp = [](const Entry& x, const Entry& y) { return x.first > y.first; };  // min-heap
    heap.emplace_back(box_distance(root_lo_.data(), root_hi_.data(), qr), 0);
    ++st.bound_evals;
    detail::touch(st, root_lo_.data(), sizeof(float) * root_lo_.size());
    detail::touch(st, root_hi_.data(), sizeof(float) * root_hi_.size());
    while (!heap.empty()) {
      std::pop_heap(heap.begin(), heap.end(), cmp);
      auto [rd, ni] = heap.back();
      heap.pop_back();
      if (rd * factor > top.worst() * detail::kPruneSlack) break;  // every remaining cell is farther
      // Descend to a leaf through the nearer children, enqueueing the farther ones.
      while (true) {
        const BNode& nd = nodes_[ni];
        ++st.nodes_visited;
        detail::touch(st, &nd, sizeof(BNode));
        if (nd.kind == kLeaf) {
          store_.scan(nd.a, nd.b, qr, q, base_, top, st, factor);
          break;
        }
        if (nd.kind == kShrink) {
          const float* box = boxes_.data() + std::size_t(nd.b) * 2 * p_;
          const float inner = box_distance(box, box + p_, qr);
          ++st.bound_evals;
          detail::touch(st, box, sizeof(float) * 2 * p_);
          // The outer part holds no point (simple shrink), so the inner box's exact distance is the
          // bound for everything below; it is >= rd since the inner box lies inside the cell.
          rd = std::max(rd, inner);
          if (rd * factor > top.worst() * detail::kPruneSlack) break;
          ni = nd.a;
          continue;
        }
        const float v = qr[nd.kind];
        const float diff = v - nd.cut;
        // Offset of the query to the cell along the cut coordinate; the far child's offset is |diff|.
        const float box_off = v < nd.lo ? nd.lo - v : (v > nd.hi ? v - nd.hi : 0.f);
        const float far_rd = rd + diff * diff - box_off * box_off;
        ++st.bound_evals;
        const std::int32_t near = diff < 0 ? nd.a : nd.b, far = diff < 0 ? nd.b : nd.a;
        if (far_rd * factor <= top.worst() * detail::kPruneSlack) {
          heap.emplace_back(far_rd, far);
          std::push_heap(heap.begin(), heap.end(), cmp);
        }
        ni = near;
      }
    }
  }

  int leaf_, pcs_;
  MatrixView base_;
  int p_ = 0;
  detail::Projection proj_;
  detail::BlockStore store_;
  std::vector<BNode> nodes_;
  std::vector<float> boxes_;  // per shrink node: p lows then p highs
  std::vector<float> root_lo_, root_hi_;
  std::vector<float> coords_;        // build only
  std::vector<std::int32_t> order_;  // build only
  std::vector<float> scratch_;
};

std::unique_ptr<Index> make_bbd(const ParamMap& p) {
  const int leaf = param_int(p, "leaf"), pcs = param_int(p, "pcs");
  if (leaf < 1 || leaf > 4096) throw SearchError("bbd: leaf must be in [1, 4096], got " + std::to_string(leaf));
  if (pcs < 1) throw SearchError("bbd: pcs must be >= 1, got " + std::to_string(pcs));
  return std::make_unique<BbdTree>(leaf, pcs);
}

}  // namespace

POSEBENCH_REGISTER_INDEX(MethodInfo{
    "bbd", "posebench",
    "balanced box-decomposition tree (fair splits + shrinks, priority search); (1+eps) on TRUE distances",
    {ParamInfo{"leaf", "32", ParamInfo::Kind::Build, "points per leaf (32 timed faster than 16 on real pose data)"},
     ParamInfo{"pcs", "16", ParamInfo::Kind::Build, "principal coordinates the cells live in (clamped to d)"},
     ParamInfo{"eps", param_text(BbdQueryParams{}.eps), ParamInfo::Kind::Query,
               "approximation: each i-th distance <= (1+eps) x true i-th distance (true, not squared); 0 = exact"},
     detail::threads_param(BbdQueryParams{}.threads)},
    make_bbd,
    MethodTraits::exact_when("eps", "0", MethodTraits::Bound::TrueRatio,
                             {"bbd", "bbd(leaf=1,pcs=2,eps=0)", "bbd(leaf=24,pcs=48)", "bbd(eps=0.2)",
                              "bbd(leaf=8,pcs=4,eps=2)"})
        .timed_as({"bbd", "bbd(eps=0.2)"})
        .can_be_saved()});

}  // namespace posebench::search
