// kdtree: exact k-NN kd-tree over the principal-axis projection of the base (projection.h).
//
// Choices, each decided by timing the alternatives on real pose databases, the held-out set and the
// hard cross sets of docs/benchmarks.md (the figures are in the generated report and the docs' measured
// sections, not here, where they would go stale):
//   rotate=pca over rotate=none: principal axes are the decisive choice (far fewer full distances).
//   split=median over split=midpoint: slightly faster, and every leaf is full.
//   pcs = 16: fewer coordinates let more candidates through the leaf filter, more cost memory and
//         time per bound; 16 is where the two balance for d = 48.
//   residual=norm: far queries (poses unlike the base's) carry much of their distance outside the
//         leading axes; the residual-norm coordinate lets both the leaf filter and the node boxes see it.
//   bounds=box over bounds=cuts: a cell bound from the cuts above a node leaves most coordinates
//         unbounded at the depths a 300k-point tree reaches (about one cut per coordinate), so on far
//         queries nearly every leaf near the query had to be scanned; the children's real bounding
//         boxes prune most of them, and cost one SIMD pass over 2 x 2p floats side by side.
//   leaf = 64: with box bounds, fewer and larger leaves won on every set (32 and 128 were close).
// - Splits along principal axes: the tree is built in the rotated space over the p projected
//   coordinates, cutting the widest coordinate of each node. Pose data's variance is concentrated in
//   a few axes, so cells shrink fastest along the directions that matter.
// - Leaf-aligned median splits: the left child gets ceil(leaves/2) * leaf points, so every leaf is full
//   and the tree balanced; leaves are whole SoA blocks of 16 points (one AVX-512 FMA per coordinate).
// - Layout: a node's two children are adjacent (left at a, right at a + 1), and so are their boxes.
// - Bounds (bounds=box): every node keeps the bounding box of its points' projected coordinates; a
//   child's bound is the squared distance from the projected query to its box. (bounds=cuts: each
//   internal node stores the gap between its children along the cut coordinate, and the search keeps
//   per coordinate the query's offset to the current cell, Arya & Mount's incremental distance: O(1)
//   per child, but only the cuts above a node bound it.)
// - Search order: depth-first, nearer child first; a far child is skipped when its bound exceeds the
//   current k-th best (times kPruneSlack, see projection.h).
// - Leaves: partial distances over the p projected coordinates (lower bounds) filter candidates, whose
//   exact distance is then taken on the original base row: results are bit-identical to brute force.
// Distances: squared inside, true Euclidean in the output.
// Memory beyond the base: n × p floats of projected copy, n int32 ids, 16 bytes per node plus 8p bytes
// of box per node (bounds=box), the projection. For d = 48, p = 17 that is about 0.4 of the base.
#include <algorithm>
#include <cstring>
#include <numeric>

#include "search/common.h"
#include "search/cost.h"
#include "search/projection.h"
#include "search/registry.h"
#include "search/saved.h"
#include "search/tree_stream.h"

namespace posebench::search {
namespace {

struct Node {
  float lo_max = 0.f;    // internal: largest cut coordinate among the left child's points
  float hi_min = 0.f;    // internal: smallest cut coordinate among the right child's points
  std::int32_t a = 0;    // internal: index of the left child (the right child is a + 1); leaf: first slot
  std::int16_t dim = -1; // internal: cut coordinate (projected space); leaf: -1
  std::uint16_t count = 0;  // leaf: number of points (<= leaf <= 4096)
};
static_assert(sizeof(Node) == 16);

enum class Split { Median, Midpoint };

struct KdQueryParams final : QueryParams {
  int threads = 0;  // batch OpenMP threads; 0: OpenMP default
};

class KdTree final : public Index, private detail::StreamTree {
 public:
  KdTree(int leaf, int pcs, bool pca, Split split, bool residual, bool box, bool halves)
      : leaf_(leaf), pcs_(pcs), pca_(pca), split_(split), residual_(residual), box_(box), halves_(halves) {}

  std::string spec() const override {
    return "kdtree(bounds=" + std::string(box_ ? "box" : "cuts") + ",codes=" + (halves_ ? "f16" : "f32") +
           ",leaf=" + std::to_string(leaf_) +
           ",pcs=" + std::to_string(pcs_) + ",residual=" + (residual_ ? "norm" : "none") +
           ",rotate=" + (pca_ ? "pca" : "none") + ",split=" + (split_ == Split::Median ? "median" : "midpoint") + ")";
  }

  void build(MatrixView base) override {
    detail::ProjectedBase projected = detail::project_base(base, pcs_, pca_, "kdtree", residual_);
    base_ = base;
    forget_stream_bounds();
    proj_ = std::move(projected.proj);
    p_ = proj_.p;
    const std::int64_t n = base.rows;
    coords_ = std::move(projected.coords);
    order_ = std::move(projected.order);
    nodes_.clear();
    store_ = detail::BlockStore{};
    store_.p = p_;
    nodes_.reserve(static_cast<std::size_t>(2 * (n / leaf_ + 1)));
    boxes_.clear();
    nodes_.emplace_back();
    if (box_) boxes_.resize(static_cast<std::size_t>(2 * p_));
    build_node(0, 0, n);
    if (halves_) store_.make_halves();
    boxes_.shrink_to_fit();
    nodes_.shrink_to_fit();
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
      start(ctx);
      ctx.top.write(ids + qi * k, dists + qi * k);
    });
  }

  std::unique_ptr<QueryParams> make_query_params(const ParamMap& given) const override {
    const ParamMap p = detail::query_params_with_defaults("kdtree", given);
    auto out = std::make_unique<KdQueryParams>();
    out->threads = detail::parse_threads(p, "kdtree");
    return out;
  }

  std::size_t memory_bytes() const override {
    return detail::bytes_of(nodes_) + detail::bytes_of(boxes_) + store_.memory_bytes() + proj_.memory_bytes();
  }
  std::int64_t size() const override { return base_.rows; }
  std::int64_t dim() const override { return base_.cols; }

  // Saved state (search/saved.h): projection, leaf blocks, nodes.
  MatrixView saved_base() const override { return base_; }
  void save_state(IndexWriter& out) const override {
    detail::save_projection(out, proj_);
    detail::save_block_store(out, store_);
    out.vec(nodes_);
    out.vec(boxes_);
  }
  void load_state(IndexReader& in, MatrixView base) override {
    proj_ = detail::load_projection(in, base.cols);
    p_ = proj_.p;
    store_ = detail::load_block_store(in, p_, base.rows);
    if (halves_) store_.make_halves();  // derived from the saved floats, so the file format is unchanged
    nodes_ = in.vec<Node>("kdtree nodes");
    const auto nn = static_cast<std::int64_t>(nodes_.size());
    in.check(nn > 0, "kdtree: no nodes");
    std::vector<std::pair<std::int64_t, std::int64_t>> leaves;
    for (std::int64_t i = 0; i < nn; ++i) {
      const Node& nd = nodes_[i];
      in.check(nd.dim < p_, "kdtree: node " + std::to_string(i) + " cuts coordinate " + std::to_string(nd.dim) +
                                " of " + std::to_string(p_));
      if (nd.dim < 0) leaves.emplace_back(nd.a, nd.count);
    }
    detail::check_leaf_ranges(in, leaves, store_.ids, "kdtree");
    detail::check_tree(in, nn, "kdtree", [&](std::int64_t i, auto&& add) {
      if (nodes_[i].dim >= 0) add(nodes_[i].a), add(std::int64_t(nodes_[i].a) + 1);
    });
    in.check(proj_.residual() == residual_ || proj_.axis_count() == base.cols,
             "kdtree: the saved projection's residual coordinate does not match the spec");
    boxes_ = in.vec<float>("kdtree boxes");
    in.check(boxes_.size() == (box_ ? std::size_t(nn) * 2 * p_ : 0), "kdtree: boxes of the wrong size");
    base_ = base;
    forget_stream_bounds();
  }

 protected:
  std::unique_ptr<StreamSearch> make_stream(int k, const QueryParams* params, const StreamOptions& o) const override {
    return detail::make_tree_stream(*this, *this, k, params, o);
  }

 private:
  // Warm-stream hooks (search/tree_stream.h): the stream keeps its own bounds over store_.
  const detail::Projection& stream_projection() const override { return proj_; }
  MatrixView stream_base() const override { return base_; }
  void stream_search_bounded(const float* q, const float* qr, detail::TopK& top, SearchStats& st) const override {
    Query ctx{q, std::move(top), std::vector<float>(static_cast<std::size_t>(2 * p_), 0.f), &st};
    std::copy(qr, qr + p_, ctx.buf.begin());
    start(ctx);
    top = std::move(ctx.top);
  }
  struct Query {
    const float* q;
    detail::TopK top;
    std::vector<float> buf;  // [0, p): projected query; [p, 2p): offset of the query to the cell per coordinate
    SearchStats* stats;
  };

  // Fills node `me` (already allocated, with its box slot) over order_[lo, hi). Siblings are allocated
  // together, so the two boxes a search compares at a node lie side by side in memory.
  void build_node(std::int32_t me, std::int64_t lo, std::int64_t hi) {
    const std::int64_t count = hi - lo;
    // Bounding box of this node's points over every projected coordinate: kept per node with
    // bounds=box, and it names the widest coordinate to cut.
    std::vector<float> mn(p_, std::numeric_limits<float>::infinity()), mx(p_, -std::numeric_limits<float>::infinity());
    for (std::int64_t i = lo; i < hi; ++i) {
      const float* c = coords_.data() + std::int64_t(order_[i]) * p_;
      for (int j = 0; j < p_; ++j) {
        mn[j] = std::min(mn[j], c[j]);
        mx[j] = std::max(mx[j], c[j]);
      }
    }
    if (box_) {
      std::copy(mn.begin(), mn.end(), boxes_.begin() + std::ptrdiff_t(me) * 2 * p_);
      std::copy(mx.begin(), mx.end(), boxes_.begin() + std::ptrdiff_t(me) * 2 * p_ + p_);
    }
    if (count <= leaf_) {
      nodes_[me].a = static_cast<std::int32_t>(store_.append(proj_, base_, order_.data() + lo, count, scratch_));
      nodes_[me].count = static_cast<std::uint16_t>(count);
      return;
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
    const std::int32_t left = static_cast<std::int32_t>(nodes_.size());
    nodes_.emplace_back();
    nodes_.emplace_back();
    if (box_) boxes_.resize(nodes_.size() * 2 * static_cast<std::size_t>(p_));
    build_node(left, lo, mid);
    build_node(left + 1, mid, hi);
    Node& nd = nodes_[me];
    nd.lo_max = lo_max;
    nd.hi_min = hi_min;
    nd.a = left;
    nd.dim = static_cast<std::int16_t>(dim);
  }

  // The traced walk (the cost pass, SearchStats::trace) is a separate instantiation, so the timed walk
  // carries no test for it.
  void start(Query& ctx) const {
    if (ctx.stats->trace) {
      proj_.touch(*ctx.stats);
      if (box_)
        descend_box<true>(0, ctx);
      else
        descend<true>(0, 0.f, ctx);
    } else if (box_) {
      descend_box<false>(0, ctx);
    } else {
      descend<false>(0, 0.f, ctx);
    }
  }

  // bounds=box: depth-first, nearer box first; a child whose box is farther than the current k-th best
  // is skipped without touching its node.
  template <bool kTrace>
  void descend_box(std::int32_t ni, Query& ctx) const {
    const Node& nd = nodes_[ni];
    ++ctx.stats->nodes_visited;
    if constexpr (kTrace) ctx.stats->trace->touch(&nd, sizeof(Node));
    if (nd.dim < 0) {
      store_.scan(nd.a, nd.count, ctx.buf.data(), ctx.q, base_, ctx.top, *ctx.stats);
      return;
    }
    // The children's boxes (side by side) hold their points' stored coordinates exactly, so their
    // distances are lower bounds of the leaf filter's partial distances.
    const std::int32_t l = nd.a, r = nd.a + 1;
    float bb[2];
    const float* boxes = boxes_.data() + std::size_t(l) * 2 * p_;
    simd::kernels().box2(boxes, p_, ctx.buf.data(), bb);
    ctx.stats->bound_evals += 2;
    if constexpr (kTrace) ctx.stats->trace->touch(boxes, sizeof(float) * 4 * p_);
    const float bl = bb[0], br = bb[1];
    const bool left_first = bl <= br;
    const std::int32_t first = left_first ? l : r, second = left_first ? r : l;
    const float b1 = left_first ? bl : br, b2 = left_first ? br : bl;
    if (b1 <= ctx.top.worst() * detail::kPruneSlack) descend_box<kTrace>(first, ctx);
    if (b2 <= ctx.top.worst() * detail::kPruneSlack) descend_box<kTrace>(second, ctx);
  }

  // bounds=cuts. rd: squared distance from the projected query to this node's cell (a lower bound for its points).
  template <bool kTrace>
  void descend(std::int32_t ni, float rd, Query& ctx) const {
    const Node& nd = nodes_[ni];
    ++ctx.stats->nodes_visited;
    if constexpr (kTrace) ctx.stats->trace->touch(&nd, sizeof(Node));
    if (nd.dim < 0) {
      store_.scan(nd.a, nd.count, ctx.buf.data(), ctx.q, base_, ctx.top, *ctx.stats);
      return;
    }
    ctx.stats->bound_evals += 2;
    const float qv = ctx.buf[nd.dim];
    float& off = ctx.buf[p_ + nd.dim];
    const float old = off;
    const float off_left = std::max(old, qv - nd.lo_max);
    const float off_right = std::max(old, nd.hi_min - qv);
    const float rd_left = rd - old * old + off_left * off_left;
    const float rd_right = rd - old * old + off_right * off_right;
    const bool left_first = off_left <= off_right;
    const std::int32_t first = left_first ? nd.a : nd.a + 1, second = left_first ? nd.a + 1 : nd.a;
    const float rd1 = left_first ? rd_left : rd_right, rd2 = left_first ? rd_right : rd_left;
    const float o1 = left_first ? off_left : off_right, o2 = left_first ? off_right : off_left;
    if (rd1 <= ctx.top.worst() * detail::kPruneSlack) {
      off = o1;
      descend<kTrace>(first, rd1, ctx);
    }
    if (rd2 <= ctx.top.worst() * detail::kPruneSlack) {
      off = o2;
      descend<kTrace>(second, rd2, ctx);
    }
    off = old;
  }

  friend void detail::kdtree_oracle(const Index&, const float*, float, SearchStats&);

  // The cost oracle's walk (search/cost.h): every node whose box is within bound (squared) of the
  // projected query, reached through such nodes, and in its leaves the points within it.
  void oracle_walk(std::int32_t ni, const float* qr, float bound, SearchStats& st) const {
    const Node& nd = nodes_[ni];
    ++st.nodes_visited;
    detail::touch(st, &nd, sizeof(Node));
    if (nd.dim < 0) {
      store_.count_within(nd.a, nd.count, qr, bound, base_, st);
      return;
    }
    float bb[2];
    const float* boxes = boxes_.data() + std::size_t(nd.a) * 2 * p_;
    simd::kernels().box2(boxes, p_, qr, bb);
    st.bound_evals += 2;
    detail::touch(st, boxes, sizeof(float) * 4 * p_);
    if (bb[0] <= bound) oracle_walk(nd.a, qr, bound, st);
    if (bb[1] <= bound) oracle_walk(nd.a + 1, qr, bound, st);
  }

  int leaf_, pcs_;
  bool pca_;
  Split split_;
  bool residual_;
  bool box_;
  bool halves_;  // codes=f16: leaf scans read the store's half-precision copy (projection.h, BlockStore::halves)
  std::vector<float> boxes_;  // bounds=box: node i's box is lo at [2 p i, 2 p i + p), hi at [2 p i + p, 2 p (i + 1))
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

}  // namespace

void detail::kdtree_oracle(const Index& index, const float* q, float kth_dist, SearchStats& st) {
  const auto* tree = dynamic_cast<const KdTree*>(&index);
  if (!tree || !tree->box_) throw SearchError("cost oracle: needs a built kdtree with bounds=box");
  if (tree->base_.rows <= 0) throw SearchError("cost oracle: the kdtree is not built");
  std::vector<float> qr(static_cast<std::size_t>(tree->p_));
  tree->proj_.apply(q, qr.data());
  tree->proj_.touch(st);
  const double r2 = static_cast<double>(kth_dist) * kth_dist * detail::kPruneSlack;
  const float bound = r2 >= static_cast<double>(std::numeric_limits<float>::max())
                          ? std::numeric_limits<float>::infinity()
                          : static_cast<float>(r2);
  tree->oracle_walk(0, qr.data(), bound, st);
}

namespace {

std::unique_ptr<Index> make_kdtree(const ParamMap& p) {
  const int leaf = param_int(p, "leaf"), pcs = param_int(p, "pcs");
  const std::string rotate = param_string(p, "rotate"), split = param_string(p, "split");
  if (leaf < 1 || leaf > 4096) throw SearchError("kdtree: leaf must be in [1, 4096], got " + std::to_string(leaf));
  if (pcs < 1) throw SearchError("kdtree: pcs must be >= 1, got " + std::to_string(pcs));
  if (rotate != "pca" && rotate != "none")
    throw SearchError("kdtree: rotate must be 'pca' or 'none', got '" + rotate + "'");
  if (split != "median" && split != "midpoint")
    throw SearchError("kdtree: split must be 'median' or 'midpoint', got '" + split + "'");
  const std::string residual = param_string(p, "residual");
  if (residual != "norm" && residual != "none")
    throw SearchError("kdtree: residual must be 'norm' or 'none', got '" + residual + "'");
  const std::string bounds = param_string(p, "bounds");
  if (bounds != "box" && bounds != "cuts")
    throw SearchError("kdtree: bounds must be 'box' or 'cuts', got '" + bounds + "'");
  const std::string codes = param_string(p, "codes");
  if (codes != "f32" && codes != "f16") throw SearchError("kdtree: codes must be 'f32' or 'f16', got '" + codes + "'");
  return std::make_unique<KdTree>(leaf, pcs, rotate == "pca", split == "median" ? Split::Median : Split::Midpoint,
                                  residual == "norm", bounds == "box", codes == "f16");
}

}  // namespace

POSEBENCH_REGISTER_INDEX(MethodInfo{
    "kdtree", "posebench",
    "exact kd-tree on principal axes: leaf-aligned median splits, incremental cell bounds, SIMD leaf blocks",
    {ParamInfo{"bounds", "box", ParamInfo::Kind::Build,
               "box: each node's bounding box over every projected coordinate; cuts: the cuts above it only"},
     ParamInfo{"codes", "f32", ParamInfo::Kind::Build,
               "leaf scans' projected coordinates: f32, or f16 (half the bytes read; the bound widened by each "
               "block's rounding error, so still exact)"},
     ParamInfo{"leaf", "64", ParamInfo::Kind::Build, "points per leaf (a multiple of 16 fills SIMD blocks)"},
     ParamInfo{"pcs", "16", ParamInfo::Kind::Build,
               "principal coordinates kept for splits and lower bounds (clamped to d; residual=norm adds one)"},
     ParamInfo{"residual", "norm", ParamInfo::Kind::Build,
               "norm: one more coordinate, the norm of what the pcs axes miss (tree splits and bounds use it)"},
     ParamInfo{"rotate", "pca", ParamInfo::Kind::Build, "pca: split along principal axes; none: original axes"},
     ParamInfo{"split", "median", ParamInfo::Kind::Build,
               "median: leaf-aligned median of the widest coordinate; midpoint: sliding midpoint"},
     detail::threads_param(KdQueryParams{}.threads)},
    make_kdtree,
    MethodTraits::always_exact({"kdtree", "kdtree(leaf=1)", "kdtree(leaf=40,pcs=3)",
                                "kdtree(rotate=none,split=midpoint)", "kdtree(pcs=64)", "kdtree(pcs=47,leaf=16)",
                                "kdtree(bounds=cuts,residual=none,leaf=16)", "kdtree(bounds=cuts,leaf=1)",
                                "kdtree(residual=none,leaf=16,pcs=3)", "kdtree(codes=f16)",
                                "kdtree(codes=f16,leaf=1,bounds=cuts)"})
        .can_be_saved()});

}  // namespace posebench::search
