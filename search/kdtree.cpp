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
#include "search/saved.h"
#include "search/tree_stream.h"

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

class KdTree final : public Index, private detail::StreamTree {
 public:
  KdTree(int leaf, int pcs, bool pca, Split split) : leaf_(leaf), pcs_(pcs), pca_(pca), split_(split) {}

  std::string spec() const override {
    return "kdtree(leaf=" + std::to_string(leaf_) + ",pcs=" + std::to_string(pcs_) +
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
    store_ = detail::BlockStore{};
    store_.p = p_;
    nodes_.reserve(static_cast<std::size_t>(2 * (n / leaf_ + 1)));
    build_node(0, n);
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
      descend(0, 0.f, ctx);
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
    return detail::bytes_of(nodes_) + store_.memory_bytes() + proj_.memory_bytes();
  }
  std::int64_t size() const override { return base_.rows; }
  std::int64_t dim() const override { return base_.cols; }

  // Saved state (search/saved.h): projection, leaf blocks, nodes.
  MatrixView saved_base() const override { return base_; }
  void save_state(IndexWriter& out) const override {
    detail::save_projection(out, proj_);
    detail::save_block_store(out, store_);
    out.vec(nodes_);
  }
  void load_state(IndexReader& in, MatrixView base) override {
    proj_ = detail::load_projection(in, base.cols);
    p_ = proj_.p;
    store_ = detail::load_block_store(in, p_, base.rows);
    nodes_ = in.vec<Node>("kdtree nodes");
    const auto nn = static_cast<std::int64_t>(nodes_.size());
    in.check(nn > 0, "kdtree: no nodes");
    for (std::int64_t i = 0; i < nn; ++i) {
      const Node& nd = nodes_[i];
      const bool ok = nd.dim < 0 ? nd.a >= 0 && nd.a + std::int64_t(nd.count) <= store_.slots
                                 : nd.dim < p_ && nd.a > i + 1 && nd.a < nn && i + 1 < nn;
      in.check(ok, "kdtree: node " + std::to_string(i) + " is inconsistent");
    }
    base_ = base;
  }

 protected:
  std::unique_ptr<StreamSearch> make_stream(int k, const QueryParams* params, const StreamOptions& o) const override {
    return detail::make_tree_stream(*this, *this, k, params, o);
  }

 private:
  // Warm-stream hooks (search/tree_stream.h): the stream keeps its own bounds over store_.
  const detail::Projection& stream_projection() const override { return proj_; }
  const detail::BlockStore& stream_store() const override { return store_; }
  MatrixView stream_base() const override { return base_; }
  void stream_search_bounded(const float* q, const float* qr, detail::TopK& top, SearchStats& st) const override {
    Query ctx{q, std::move(top), std::vector<float>(static_cast<std::size_t>(2 * p_), 0.f), &st};
    std::copy(qr, qr + p_, ctx.buf.begin());
    descend(0, 0.f, ctx);
    top = std::move(ctx.top);
  }
  struct Query {
    const float* q;
    detail::TopK top;
    std::vector<float> buf;  // [0, p): projected query; [p, 2p): offset of the query to the cell per coordinate
    SearchStats* stats;
  };

  void build_node(std::int64_t lo, std::int64_t hi) {
    const std::int64_t count = hi - lo;
    const std::int32_t me = static_cast<std::int32_t>(nodes_.size());
    nodes_.emplace_back();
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

  int leaf_, pcs_;
  bool pca_;
  Split split_;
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
  return std::make_unique<KdTree>(leaf, pcs, rotate == "pca", split == "median" ? Split::Median : Split::Midpoint);
}

}  // namespace

POSEBENCH_REGISTER_INDEX(MethodInfo{
    "kdtree", "posebench",
    "exact kd-tree on principal axes: leaf-aligned median splits, incremental cell bounds, SIMD leaf blocks",
    {ParamInfo{"leaf", "16", ParamInfo::Kind::Build, "points per leaf (a multiple of 16 fills SIMD blocks)"},
     ParamInfo{"pcs", "16", ParamInfo::Kind::Build,
               "principal coordinates kept for splits and leaf lower bounds (clamped to d)"},
     ParamInfo{"rotate", "pca", ParamInfo::Kind::Build, "pca: split along principal axes; none: original axes"},
     ParamInfo{"split", "median", ParamInfo::Kind::Build,
               "median: leaf-aligned median of the widest coordinate; midpoint: sliding midpoint"},
     ParamInfo{"threads", "0", ParamInfo::Kind::Query, "OpenMP threads for a batch (0: OpenMP default)"}},
    make_kdtree,
    MethodTraits::always_exact({"kdtree", "kdtree(leaf=1)", "kdtree(leaf=40,pcs=3)",
                                "kdtree(rotate=none,split=midpoint)", "kdtree(pcs=64)"})});

}  // namespace posebench::search
