// ivf: inverted file on principal coordinates with bounded lists and exact re-rank (approximate; exact
// at nprobe=0).
//
// Build: the base is rotated onto its p leading principal axes (projection.h), k-means (seeded, on a
// sample) cuts the projected points into nlist cells, and each cell's points are stored contiguously
// in the SoA leaf store with the cell's bounding box in the p coordinates and the range of its points'
// residual norms |x - mean - R^T R (x - mean)| (what the p axes do not see). Each cell starts a block,
// and inside it the points are ordered by median splits into groups of 16 (kdtree.cpp's leaf-aligned
// splits over the p coordinates and the residual norm), so every 16-point block is compact and keeps
// its own box.
// Search: the query's distance to every centroid (in p coordinates) orders the cells; the nearest
// `nprobe` cells are visited in that order, but a cell whose bound (the larger of the squared distances
// from the query to its box and to its ball around the centroid, plus the squared gap between the
// query's residual norm and the cell's range: a lower bound of every point's true squared distance in
// it) exceeds the current k-th best is skipped. Inside a cell, a block whose box (p coordinates and
// residual range) is farther than the current k-th best is skipped, and partial distances over the p coordinates
// plus the squared gap between the point's and the query's residual norms filter points before their
// exact distance on the original row, so every reported distance is bit-identical to brute force's and
// recall is the only approximation. nprobe=0 visits every cell in that order with the same skipping:
// exact. Both bounds are lossless: they skip only what cannot enter the top k, so for a given nprobe
// they change the time, never the answer.
// Why this shape: on out-of-distribution poses (docs/benchmarks.md, hard sets) exact trees spend their
// time proving that far cells are empty; the true neighbours lie in the few cells whose centroids are
// nearest, and the partial-distance filter makes scanning those cells cheap.
// Distances: squared inside, true Euclidean in the output.
// Memory beyond the base: n × (p + 1) floats (leaf store, residual norms) + n int32 ids, 2 (p + 1) floats
// per block of 16 (up to 15 padding slots per cell), nlist × (4p + 3) floats (centroids twice, boxes).
// Threads: build is single-threaded; search is const, OpenMP over queries (`threads`).
#include <algorithm>
#include <cmath>
#include <numeric>

#include "search/common.h"
#include "search/projection.h"
#include "search/random.h"
#include "search/registry.h"
#include "search/simd.h"

namespace posebench::search {
namespace {

struct IvfQueryParams final : QueryParams {
  int nprobe = 96;  // the registered default
  int threads = 0;  // batch OpenMP threads; 0: OpenMP default
};

class IvfIndex final : public Index {
 public:
  IvfIndex(std::string nlist, int pcs, int iters, std::uint64_t seed)
      : nlist_text_(std::move(nlist)), pcs_(pcs), iters_(iters), seed_(seed) {}

  std::string spec() const override {
    return "ivf(iters=" + std::to_string(iters_) + ",nlist=" + nlist_text_ + ",pcs=" + std::to_string(pcs_) +
           ",seed=" + std::to_string(seed_) + ")";
  }

  void build(MatrixView base) override {
    detail::ProjectedBase pb = detail::project_base(base, pcs_, true, "ivf");
    base_ = base;
    proj_ = std::move(pb.proj);
    p_ = proj_.p;
    const std::int64_t n = base.rows;
    // nlist=auto: 2 sqrt(n) cells (about sqrt(n) / 2 points each), at most n.
    nlist_ = nlist_text_ == "auto" ? static_cast<int>(std::lround(2.0 * std::sqrt(static_cast<double>(n))))
                                   : std::stoi(nlist_text_);
    nlist_ = static_cast<int>(std::clamp<std::int64_t>(nlist_, 1, n));
    const std::vector<float>& coords = pb.coords;
    train(coords, n);
    // Centroids also in SoA blocks of 16, so one partial16 call measures 16 of them per query.
    cblocks_.assign(static_cast<std::size_t>((nlist_ + detail::kLanes - 1) / detail::kLanes) * p_ * detail::kLanes,
                    detail::BlockStore::kPad);
    for (int c = 0; c < nlist_; ++c)
      for (int a = 0; a < p_; ++a)
        cblocks_[(std::size_t(c / detail::kLanes) * p_ + a) * detail::kLanes + c % detail::kLanes] =
            centroids_[std::size_t(c) * p_ + a];
    // Assign every point to its nearest centroid, then store the cells one after the other.
    std::vector<std::int32_t> cell(static_cast<std::size_t>(n));
    for (std::int64_t i = 0; i < n; ++i) cell[i] = nearest_centroid(coords.data() + i * p_);
    std::vector<std::int32_t> order(static_cast<std::size_t>(n));
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(), [&](std::int32_t a, std::int32_t b) { return cell[a] < cell[b]; });
    store_ = detail::BlockStore{};
    store_.p = p_;
    first_.assign(static_cast<std::size_t>(nlist_ + 1), 0);
    end_.assign(static_cast<std::size_t>(nlist_), 0);
    boxes_.assign(static_cast<std::size_t>(nlist_) * (2 * p_ + 3), 0.f);
    std::vector<float> scratch;
    std::vector<float> all_resid(static_cast<std::size_t>(n));
    for (std::int64_t t = 0; t < n; ++t) all_resid[t] = residual_norm(base.row(t), coords.data() + t * p_);
    for (std::int64_t i = 0, c = 0; c < nlist_; ++c) {
      std::int64_t j = i;
      while (j < n && cell[order[j]] == c) ++j;
      // Each cell starts a block, and its points are ordered by median splits into groups of 16, so
      // each block is a compact group with a tight box.
      kd_order(order.data() + i, j - i, coords, all_resid);
      store_.slots = (store_.slots + detail::kLanes - 1) / detail::kLanes * detail::kLanes;
      first_[c] = store_.append(proj_, base_, order.data() + i, j - i, scratch);
      end_[c] = store_.slots;
      float* b = boxes_.data() + c * (2 * p_ + 3);
      std::fill(b, b + p_, std::numeric_limits<float>::infinity());
      std::fill(b + p_, b + 2 * p_, -std::numeric_limits<float>::infinity());
      float rlo = std::numeric_limits<float>::infinity(), rhi = 0.f, radius = 0.f;
      for (std::int64_t t = i; t < j; ++t) {
        const float* y = coords.data() + std::int64_t(order[t]) * p_;
        for (int a = 0; a < p_; ++a) {
          b[a] = std::min(b[a], y[a]);
          b[p_ + a] = std::max(b[p_ + a], y[a]);
        }
        const float r = all_resid[order[t]];
        rlo = std::min(rlo, r);
        rhi = std::max(rhi, r);
        radius = std::max(radius, std::sqrt(l2(y, centroids_.data() + c * p_)));
      }
      // Widened for rounding, as in kdtree.cpp: the bound may never exceed a true distance by more than
      // kPruneSlack allows.
      b[2 * p_] = std::max(0.f, rlo * (1.f - 1e-4f) - 1e-5f);
      b[2 * p_ + 1] = rhi * (1.f + 1e-4f) + 1e-5f;
      b[2 * p_ + 2] = radius * (1.f + 1e-4f) + 1e-5f;
      i = j;
    }
    first_[nlist_] = store_.slots;
    // Slot order is cell order, so the residual norms line up with the store's slots (padding lanes
    // keep 0: their partial distance is already huge).
    resid_.assign(store_.ids.size(), 0.f);
    for (std::int64_t s = 0; s < store_.slots; ++s)
      if (store_.ids[s] >= 0) resid_[s] = all_resid[store_.ids[s]];
    // Block boxes: p coordinates and the residual range (widened for rounding like the cells'),
    // real lanes only.
    const std::int64_t nblocks = static_cast<std::int64_t>(store_.ids.size()) / detail::kLanes;
    const int pb1 = p_ + 1;
    bbox_.assign(static_cast<std::size_t>(nblocks) * 2 * pb1 + 2 * pb1, 0.f);  // one spare box: pairs
    for (std::int64_t b = 0; b < nblocks; ++b) {
      float* lo = bbox_.data() + b * 2 * pb1;
      float* hi = lo + pb1;
      std::fill(lo, lo + pb1, std::numeric_limits<float>::infinity());
      std::fill(hi, hi + pb1, -std::numeric_limits<float>::infinity());
      for (int l = 0; l < detail::kLanes; ++l) {
        const std::int64_t s = b * detail::kLanes + l;
        if (store_.ids[s] < 0) continue;
        for (int a = 0; a < p_; ++a) {
          const float v = store_.values[(b * p_ + a) * detail::kLanes + l];
          lo[a] = std::min(lo[a], v);
          hi[a] = std::max(hi[a], v);
        }
        lo[p_] = std::min(lo[p_], resid_[s]);
        hi[p_] = std::max(hi[p_], resid_[s]);
      }
      lo[p_] = std::max(0.f, lo[p_] * (1.f - 1e-4f) - 1e-5f);
      hi[p_] = hi[p_] * (1.f + 1e-4f) + 1e-5f;
    }
    store_.values.shrink_to_fit();
    store_.ids.shrink_to_fit();
  }

  void search(MatrixView queries, int k, std::int64_t* ids, float* dists, const QueryParams* params,
              SearchStats* stats) const override {
    detail::validate_queries(queries, base_.rows, base_.cols, k, ids, dists, "ivf");
    // A copy: with params == nullptr, params_or returns the temporary defaults, gone after this line.
    const IvfQueryParams qp = detail::params_or(params, IvfQueryParams{}, "ivf");
    const int probes = qp.nprobe == 0 ? nlist_ : std::min(qp.nprobe, nlist_);
    detail::for_each_query(queries.rows, qp.threads, stats, [&](std::int64_t qi, SearchStats& local) {
      const float* q = queries.row(qi);
      std::vector<float> qr(static_cast<std::size_t>(p_));
      proj_.apply(q, qr.data());
      const float rq = residual_norm(q, qr.data());
      proj_.touch(local);
      detail::touch(local, cblocks_.data(), sizeof(float) * cblocks_.size());
      qr.push_back(rq);  // qr[p] = rq: the block boxes' last coordinate
      std::vector<std::pair<float, std::int32_t>> order(static_cast<std::size_t>(nlist_));
      alignas(64) float part[detail::kLanes];
      const simd::Kernels& kern = simd::kernels();
      for (int b = 0; b * detail::kLanes < nlist_; ++b) {
        kern.partial16(cblocks_.data() + std::size_t(b) * p_ * detail::kLanes, p_, qr.data(), part);
        for (int l = 0; l < detail::kLanes && b * detail::kLanes + l < nlist_; ++l)
          order[b * detail::kLanes + l] = {part[l], b * detail::kLanes + l};
      }
      local.bound_evals += static_cast<std::uint64_t>(nlist_);  // one centroid distance per cell
      std::nth_element(order.begin(), order.begin() + (probes - 1), order.end());
      std::sort(order.begin(), order.begin() + probes);
      detail::TopK top(k);
      for (int i = 0; i < probes; ++i) {
        const std::int32_t c = order[i].second;
        ++local.nodes_visited;
        ++local.bound_evals;
        detail::touch(local, boxes_.data() + std::size_t(c) * (2 * p_ + 3), sizeof(float) * (2 * p_ + 3));
        if (cell_bound(c, qr.data(), rq, order[i].first) > top.worst() * detail::kPruneSlack) continue;
        scan(first_[c], end_[c], qr.data(), rq, q, top, local);
      }
      top.write(ids + qi * k, dists + qi * k);
    });
  }

  std::unique_ptr<QueryParams> make_query_params(const ParamMap& given) const override {
    const ParamMap p = detail::query_params_with_defaults("ivf", given);
    auto out = std::make_unique<IvfQueryParams>();
    out->nprobe = param_int(p, "nprobe");
    if (out->nprobe < 0) throw SearchError("ivf: nprobe must be >= 0 (0 = every cell: exact), got " + p.at("nprobe"));
    out->threads = detail::parse_threads(p, "ivf");
    return out;
  }

  std::size_t memory_bytes() const override {
    return store_.memory_bytes() + proj_.memory_bytes() + detail::bytes_of(centroids_) + detail::bytes_of(cblocks_) + detail::bytes_of(boxes_) +
           detail::bytes_of(resid_) + detail::bytes_of(bbox_) + detail::bytes_of(end_) +
           detail::bytes_of(first_);
  }
  std::int64_t size() const override { return base_.rows; }
  std::int64_t dim() const override { return base_.cols; }

 private:
  float l2(const float* a, const float* b) const {
    float s = 0.f;
#pragma omp simd reduction(+ : s)
    for (int j = 0; j < p_; ++j) s += (a[j] - b[j]) * (a[j] - b[j]);
    return s;
  }

  std::int32_t nearest_centroid(const float* y) const {
    std::int32_t best = 0;
    float bd = std::numeric_limits<float>::infinity();
    for (int c = 0; c < nlist_; ++c) {
      const float d = l2(y, centroids_.data() + c * p_);
      if (d < bd) bd = d, best = c;
    }
    return best;
  }

  // Lloyd's k-means on a seeded sample of at most 32 points per cell; an emptied cell takes a random
  // sample point. Deterministic for a seed.
  void train(const std::vector<float>& coords, std::int64_t n) {
    random::Engine rng(seed_);
    const std::int64_t ns = std::min<std::int64_t>(n, std::int64_t{32} * nlist_);
    std::vector<std::int64_t> idx(static_cast<std::size_t>(n));
    std::iota(idx.begin(), idx.end(), 0);
    for (std::int64_t i = 0; i < ns; ++i) std::swap(idx[i], idx[random::uniform_int(rng, i, n - 1)]);
    idx.resize(static_cast<std::size_t>(ns));
    centroids_.assign(static_cast<std::size_t>(nlist_) * p_, 0.f);
    for (int c = 0; c < nlist_; ++c)
      std::copy_n(coords.data() + idx[c] * p_, p_, centroids_.data() + c * p_);
    std::vector<std::int32_t> assign(static_cast<std::size_t>(ns));
    std::vector<double> sum(static_cast<std::size_t>(nlist_) * p_);
    std::vector<std::int64_t> count(static_cast<std::size_t>(nlist_));
    for (int it = 0; it < iters_; ++it) {
      for (std::int64_t i = 0; i < ns; ++i) assign[i] = nearest_centroid(coords.data() + idx[i] * p_);
      std::fill(sum.begin(), sum.end(), 0.0);
      std::fill(count.begin(), count.end(), 0);
      for (std::int64_t i = 0; i < ns; ++i) {
        ++count[assign[i]];
        for (int a = 0; a < p_; ++a) sum[assign[i] * p_ + a] += coords[idx[i] * p_ + a];
      }
      for (int c = 0; c < nlist_; ++c) {
        if (count[c] == 0) {
          std::copy_n(coords.data() + idx[random::uniform_int(rng, 0, ns - 1)] * p_, p_, centroids_.data() + c * p_);
          continue;
        }
        for (int a = 0; a < p_; ++a) centroids_[c * p_ + a] = static_cast<float>(sum[c * p_ + a] / count[c]);
      }
    }
  }

  // |x - mean - R^T y| over the p axes (the same arithmetic as the tree's residual coordinate).
  float residual_norm(const float* x, const float* y) const { return proj_.residual_norm(x, y, p_); }

  // Orders ids[0, count) by median splits of the widest of the p coordinates and the residual norm
  // into groups of kLanes (leaf-aligned, as in kdtree.cpp), so consecutive blocks are compact.
  void kd_order(std::int32_t* ids, std::int64_t count, const std::vector<float>& coords,
                const std::vector<float>& resid) const {
    if (count <= detail::kLanes) return;
    auto coord = [&](std::int32_t id, int a) { return a < p_ ? coords[std::size_t(id) * p_ + a] : resid[id]; };
    int dim = 0;
    float width = -1.f;
    for (int a = 0; a <= p_; ++a) {
      float mn = std::numeric_limits<float>::infinity(), mx = -mn;
      for (std::int64_t i = 0; i < count; ++i) {
        const float v = coord(ids[i], a);
        mn = std::min(mn, v);
        mx = std::max(mx, v);
      }
      if (mx - mn > width) width = mx - mn, dim = a;
    }
    const std::int64_t groups = (count + detail::kLanes - 1) / detail::kLanes;
    const std::int64_t mid = std::min(count - 1, ((groups + 1) / 2) * detail::kLanes);
    std::nth_element(ids, ids + mid, ids + count,
                     [&](std::int32_t a, std::int32_t b) { return coord(a, dim) < coord(b, dim); });
    kd_order(ids, mid, coords, resid);
    kd_order(ids + mid, count - mid, coords, resid);
  }

  // A lower bound of every point's true squared distance in cell c: in the p coordinates the larger of
  // the box's and the ball's (centroid distance minus radius; dc = squared centroid distance), plus the
  // squared gap between the query's residual norm and the cell's range (the residual is orthogonal to
  // the p axes, so the two add).
  float cell_bound(std::int32_t c, const float* qr, float rq, float dc) const {
    const float* b = boxes_.data() + std::size_t(c) * (2 * p_ + 3);
    float s = 0.f;
#pragma omp simd reduction(+ : s)
    for (int j = 0; j < p_; ++j) {
      const float below = b[j] - qr[j], above = qr[j] - b[p_ + j];
      const float g = below > above ? (below > 0.f ? below : 0.f) : (above > 0.f ? above : 0.f);
      s += g * g;
    }
    const float ball = std::max(std::sqrt(dc) * (1.f - 1e-4f) - b[2 * p_ + 2], 0.f);
    const float gr = std::max(std::max(b[2 * p_] - rq, rq - b[2 * p_ + 1]), 0.f);
    return std::max(s, ball * ball) + gr * gr;
  }

  // Slots [start, end) of the store: a point is measured exactly only if its partial distance plus the
  // squared gap between its residual norm and the query's (a lower bound of its true squared distance,
  // as in cell_bound) can beat the current k-th. Far queries have large residuals that the p
  // coordinates do not see, and this gap is what keeps them from measuring most of a cell.
  void scan(std::int64_t start, std::int64_t end, const float* qr, float rq, const float* q, detail::TopK& top,
            SearchStats& stats) const {
    alignas(64) float part[detail::kLanes];
    const simd::Kernels& kern = simd::kernels();
    float bb[2] = {0.f, 0.f};
    const std::int64_t b0 = start / detail::kLanes;
    for (std::int64_t b = b0; b * detail::kLanes < end; ++b) {
      // Block boxes two at a time (the pair's boxes lie side by side); a block whose box is farther than
      // the current k-th best cannot hold a better point.
      if ((b - b0) % 2 == 0) {
        kern.box2(bbox_.data() + b * 2 * (p_ + 1), p_ + 1, qr, bb);
        stats.bound_evals += 2;
        detail::touch(stats, bbox_.data() + b * 2 * (p_ + 1), sizeof(float) * 4 * (p_ + 1));
      }
      if (bb[(b - b0) % 2] > top.worst() * detail::kPruneSlack) continue;
      kern.partial16(store_.values.data() + b * p_ * detail::kLanes, p_, qr, part);
      const float* br = resid_.data() + b * detail::kLanes;
      detail::touch(stats, store_.values.data() + b * p_ * detail::kLanes, sizeof(float) * p_ * detail::kLanes);
      detail::touch(stats, br, sizeof(float) * detail::kLanes);
#pragma omp simd
      for (int l = 0; l < detail::kLanes; ++l) {
        // Shrunk for rounding of both norms, so the bound stays below the true distance.
        const float g = std::max(std::abs(rq - br[l]) - (1e-5f + 1e-4f * (rq + br[l])), 0.f);
        part[l] += g * g;
      }
      const int l0 = static_cast<int>(std::max<std::int64_t>(start - b * detail::kLanes, 0));
      const int l1 = static_cast<int>(std::min<std::int64_t>(end - b * detail::kLanes, detail::kLanes));
      const std::int32_t* bid = store_.ids.data() + b * detail::kLanes;
      stats.bound_evals += static_cast<std::uint64_t>(l1 - l0);
      detail::touch(stats, bid + l0, sizeof(std::int32_t) * (l1 - l0));
      int pass[detail::kLanes];
      int np = 0;
      const float bound = top.worst() * detail::kPruneSlack;
      for (int l = l0; l < l1; ++l)
        if (part[l] <= bound) {
          pass[np++] = l;
          detail::prefetch_row(base_.row(bid[l]), base_.cols);
        }
      for (int i = 0; i < np; ++i) {
        const int l = pass[i];
        if (part[l] > top.worst() * detail::kPruneSlack) continue;
        top.push(kern.l2sq(q, base_.row(bid[l]), base_.cols), bid[l]);
        ++stats.dist_evals;
        detail::touch(stats, base_.row(bid[l]), sizeof(float) * base_.cols);
      }
    }
  }

  std::string nlist_text_;
  int pcs_, iters_;
  std::uint64_t seed_;
  MatrixView base_;
  int p_ = 0, nlist_ = 0;
  detail::Projection proj_;
  detail::BlockStore store_;
  std::vector<float> centroids_;     // nlist × p
  std::vector<float> cblocks_;       // the centroids in SoA blocks of 16 (padding lanes kPad)
  std::vector<float> boxes_;         // nlist × (lo[p], hi[p], residual min, max, radius in p coordinates)
  std::vector<float> resid_;         // per store slot: the point's residual norm (0 in padding lanes)
  std::vector<float> bbox_;          // per block (+1 spare): lo[p + 1], hi[p + 1] over p coordinates and residual
  std::vector<std::int64_t> first_;  // nlist + 1 slot offsets into store_ (cell c starts a block at first_[c])
  std::vector<std::int64_t> end_;    // nlist: one past cell c's last slot (padding up to the next block follows)
};

std::unique_ptr<Index> make_ivf(const ParamMap& p) {
  const std::string nlist = param_string(p, "nlist");
  if (nlist != "auto") {
    const int v = param_int(p, "nlist");
    if (v < 1) throw SearchError("ivf: nlist must be 'auto' or >= 1, got " + nlist);
  }
  const int pcs = param_int(p, "pcs"), iters = param_int(p, "iters"), seed = param_int(p, "seed");
  if (pcs < 1) throw SearchError("ivf: pcs must be >= 1, got " + std::to_string(pcs));
  if (iters < 0 || iters > 1000) throw SearchError("ivf: iters must be in [0, 1000], got " + std::to_string(iters));
  if (seed < 0) throw SearchError("ivf: seed must be >= 0");
  return std::make_unique<IvfIndex>(nlist, pcs, iters, static_cast<std::uint64_t>(seed));
}

}  // namespace

POSEBENCH_REGISTER_INDEX(MethodInfo{
    "ivf", "posebench",
    "inverted file on principal coordinates: k-means cells with bounding boxes, nearest cells first, exact re-rank",
    {ParamInfo{"nlist", "auto", ParamInfo::Kind::Build, "k-means cells; auto: 2 sqrt(n)"},
     ParamInfo{"pcs", "16", ParamInfo::Kind::Build, "principal coordinates for cells and partial distances"},
     ParamInfo{"iters", "8", ParamInfo::Kind::Build, "k-means iterations (on a sample of 32 points per cell)"},
     ParamInfo{"seed", "1", ParamInfo::Kind::Build, "random seed of the k-means sample and start"},
     ParamInfo{"nprobe", param_text(IvfQueryParams{}.nprobe), ParamInfo::Kind::Query,
               "cells visited per query, nearest centroid first (0: every cell, exact)"},
     detail::threads_param(IvfQueryParams{}.threads)},
    make_ivf,
    MethodTraits::exact_when("nprobe", "0", MethodTraits::Bound::None, {"ivf", "ivf(nprobe=0)", "ivf(nlist=7,nprobe=0)"})});

}  // namespace posebench::search
