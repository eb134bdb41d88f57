// Peer adapter: hnswlib 0.6.2 (header-only, Debian libhnswlib-dev), HierarchicalNSW<float> on L2Space.
//
// Spec: hnswlib(M=16, ef_construction=200, seed=100, order=shuffled ; ef=128, threads).
// Distances: hnswlib's L2Space returns SQUARED L2 (SIMD when built with -march=native); results leave
//       as true distances. ef below k is raised to k by hnswlib itself.
// Data: hnswlib stores its own copy of every vector inside its level-0 block; memory_bytes() counts it.
// Build: points are added one by one on one thread, so the graph is the same every run, in a seeded
//       random order by default (order=shuffled; labels stay the row ids). Why: our bases are clips laid
//       end to end, so id order inserts each clip's frames one after the other; hnswlib's neighbour
//       heuristic then links a new frame to its just-inserted predecessors and prunes the links to other
//       clips, leaving regions reachable only through few long edges, and recall on queries far from
//       the data (simulated poses) drops with the level seed. faiss's HNSW shuffles insertion order
//       within each level itself. order=id keeps the old id-order insertion (docs/benchmarks.md).
// Threads: hnswlib 0.6.2 keeps ef in the index (setEf), so a search cannot carry its own ef. Searches
//       with the index's current ef run concurrently under a shared lock (hnswlib's search is safe for
//       that: its visited lists come from a locked pool); a search asking for another ef takes the lock
//       exclusively to change it. A sweep (one ef at a time) therefore runs fully in parallel.
// Memory: computed from hnswlib's own allocation sizes (its public members): the level-0 block
//       (max_elements * size_data_per_element), the upper-level link lists (element_levels *
//       size_links_per_element each), the per-element pointer, level and lock arrays, the label map and
//       one visited list (n * 2 bytes) per concurrent searcher (one counted).
// Stats: dist_evals from hnswlib's metric_distance_computations counter (one per index), reported only
//       when no other search overlapped the call (SoleCallProbe), else 0; nodes_visited from metric_hops.
// Saving (Index::save / load, search/saved.h): the graph is written in our saved-index file, not in
//       hnswlib's own: hnswlib 0.6.2 saves only to a path of its own (no stream API) and its loadIndex
//       checks nothing but the file length, while our header checks the spec, the base and a payload
//       checksum. The state is hnswlib's saveIndex fields without the vectors: per element its level-0
//       link block and label, its level, and its upper-level link blocks. load_state checks the saved
//       sizes against those hnswlib derives from the spec's M, every neighbour id, level and label, and
//       only then constructs the index with the spec's parameters (confirming those sizes are its own) and
//       refills the vector copies from the base (checked by the header to be the one built over), so a
//       loaded graph answers bit for bit.
#if POSEBENCH_SANITIZED
// hnswlib 0.6.2's SSE prefetches read one element past the end of a neighbour list (hnswalg.h:214,
// `*(datal + j + 1)` on the last j). Harmless on real hardware, but AddressSanitizer stops there, so the
// sanitizer build compiles hnswlib without its manual vectorisation (timings never come from that build).
#define NO_MANUAL_VECTORIZATION
#endif
#include <hnswlib/hnswlib.h>  // defines non-inline helpers: include in exactly one translation unit

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <numeric>
#include <shared_mutex>
#include <stdexcept>

#include "search/random.h"
#include "search/saved.h"

#include "bench/peers/peer_common.h"

namespace posebench::peers {
namespace {

bool parse_order(const std::string& v) {
  if (v != "shuffled" && v != "id") throw SearchError("hnswlib: order must be 'shuffled' or 'id', got '" + v + "'");
  return v == "shuffled";
}

struct HnswQueryParams final : QueryParams {
  int ef = 128;
  int threads = 0;
};

class HnswIndex final : public search::Index {
 public:
  explicit HnswIndex(const ParamMap& p)
      : M_(positive_int(p, "M", "hnswlib")),
        ef_construction_(positive_int(p, "ef_construction", "hnswlib")),
        seed_(search::param_int(p, "seed")),
        shuffled_(parse_order(search::param_string(p, "order"))) {}

  std::string spec() const override {
    return "hnswlib(M=" + std::to_string(M_) + ",ef_construction=" + std::to_string(ef_construction_) +
           ",order=" + (shuffled_ ? "shuffled" : "id") + ",seed=" + std::to_string(seed_) + ")";
  }

  void build(MatrixView base) override {
    search::detail::validate_base(base, "hnswlib");
    if (base.rows > INT32_MAX) throw SearchError("hnswlib: more than 2^31 points");
    try {
      make_empty(base);
      std::vector<std::int64_t> order(static_cast<std::size_t>(base.rows));
      std::iota(order.begin(), order.end(), 0);
      if (shuffled_) {  // Fisher-Yates with the project's portable draws (search/random.h)
        search::random::Engine rng(static_cast<std::uint64_t>(seed_));
        for (std::size_t i = order.size(); i > 1; --i)
          std::swap(order[i - 1], order[search::random::uniform_below(rng, i)]);
      }
      for (std::int64_t i : order) hnsw_->addPoint(base.row(i), static_cast<hnswlib::labeltype>(i));
    } catch (const std::exception& e) {
      hnsw_.reset();
      throw SearchError(std::string("hnswlib: build failed: ") + e.what());
    }
    finish(base);
  }

  MatrixView saved_base() const override { return hnsw_ ? base_ : MatrixView{}; }

  void save_state(search::IndexWriter& out) const override {
    const auto& h = *hnsw_;
    const std::size_t n = h.cur_element_count;
    out.pod<std::uint64_t>(h.size_links_level0_);
    out.pod<std::uint64_t>(h.size_links_per_element_);
    out.pod<std::int32_t>(h.maxlevel_);
    out.pod<std::uint32_t>(h.enterpoint_node_);
    std::vector<char> level0(n * h.size_links_level0_);
    std::vector<std::uint64_t> labels(n);
    std::vector<std::int32_t> levels(n);
    std::vector<char> upper;
    for (std::size_t i = 0; i < n; ++i) {
      const auto id = static_cast<hnswlib::tableint>(i);
      std::memcpy(level0.data() + i * h.size_links_level0_, h.get_linklist0(id), h.size_links_level0_);
      labels[i] = h.getExternalLabel(id);
      levels[i] = h.element_levels_[i];
      const std::size_t bytes = static_cast<std::size_t>(levels[i]) * h.size_links_per_element_;
      if (bytes) upper.insert(upper.end(), h.linkLists_[i], h.linkLists_[i] + bytes);
    }
    out.vec(level0);
    out.vec(labels);
    out.vec(levels);
    out.vec(upper);
  }

  void load_state(search::IndexReader& in, MatrixView base) override {
    hnsw_.reset();
    // Everything is read and checked before hnswlib's index is constructed: its constructor allocates
    // and clears 65,536 update locks plus per-point arrays, so a file refused later would have paid that
    // for nothing (and a fuzzer feeding mostly bad files runs ten times slower). The sizes below are
    // hnswlib's own formulas (HierarchicalNSW's constructor); make_empty's index is checked against them.
    const auto n = static_cast<std::size_t>(base.rows);
    const auto max_m = static_cast<std::size_t>(std::min(M_, 10000));  // hnswlib caps M at 10,000
    const std::size_t want_link0 = 2 * max_m * sizeof(hnswlib::tableint) + sizeof(hnswlib::linklistsizeint);
    const std::size_t want_link_up = max_m * sizeof(hnswlib::tableint) + sizeof(hnswlib::linklistsizeint);
    const auto link0 = in.pod<std::uint64_t>("hnswlib level-0 link block size");
    const auto link_up = in.pod<std::uint64_t>("hnswlib upper link block size");
    in.check(link0 == want_link0 && link_up == want_link_up,
             "hnswlib link blocks of " + std::to_string(link0) + " / " + std::to_string(link_up) +
                 " bytes, the spec's M gives " + std::to_string(want_link0) + " / " + std::to_string(want_link_up));
    const auto maxlevel = in.pod<std::int32_t>("hnswlib top level");
    const auto entry = in.pod<std::uint32_t>("hnswlib entry point");
    const auto level0 = in.vec<char>("hnswlib level-0 links");
    const auto labels = in.vec<std::uint64_t>("hnswlib labels", n);
    const auto levels = in.vec<std::int32_t>("hnswlib levels", n);
    const auto upper = in.vec<char>("hnswlib upper links");
    in.check(level0.size() == n * link0 && labels.size() == n && levels.size() == n,
             "hnswlib state for another number of points than the base's " + std::to_string(n));
    // Every list must stay inside the graph: a count within the block, ids of existing points, and at
    // level l only points that reach level l (searchKnn reads a level-l neighbour's level-l list: a
    // point of a lower level has none, and hnswlib would read through a null pointer).
    const auto check_list = [&](const char* block, std::size_t max_links, int level, const std::string& where) {
      hnswlib::linklistsizeint head;
      std::memcpy(&head, block, sizeof head);
      in.check(head <= max_links, where + ": " + std::to_string(head) + " links, at most " + std::to_string(max_links));
      for (std::size_t j = 0; j < head; ++j) {
        hnswlib::tableint id;
        std::memcpy(&id, block + sizeof head + j * sizeof id, sizeof id);
        in.check(id < n, where + ": neighbour id " + std::to_string(id) + " out of range");
        in.check(levels[id] >= level, where + ": neighbour " + std::to_string(id) + " of level " +
                                          std::to_string(levels[id]) + " listed at level " + std::to_string(level));
      }
    };
    std::vector<bool> seen(n, false);
    std::size_t upper_bytes = 0;
    for (std::size_t i = 0; i < n; ++i) {
      in.check(labels[i] < n && !seen[labels[i]], "hnswlib label " + std::to_string(labels[i]) +
                                                      " out of range or repeated");
      seen[labels[i]] = true;
      in.check(levels[i] >= 0 && levels[i] <= maxlevel, "hnswlib level " + std::to_string(levels[i]) + " of point " +
                                                            std::to_string(i) + " outside [0, " +
                                                            std::to_string(maxlevel) + "]");
      check_list(level0.data() + i * link0, 2 * max_m, 0, "hnswlib level-0 list of point " + std::to_string(i));
      for (int l = 0; l < levels[i]; ++l) {
        in.check(upper_bytes + link_up <= upper.size(), "hnswlib upper links shorter than the levels announce");
        check_list(upper.data() + upper_bytes, max_m, l + 1,
                   "hnswlib level-" + std::to_string(l + 1) + " list of point " + std::to_string(i));
        upper_bytes += link_up;
      }
    }
    in.check(upper_bytes == upper.size(), "hnswlib upper links longer than the levels announce");
    in.check(n > 0 && entry < n && levels[entry] == maxlevel, "hnswlib entry point " + std::to_string(entry) +
                                                                 " is not a point of the top level");
    try {
      make_empty(base);
    } catch (const std::exception& e) {
      hnsw_.reset();
      in.fail(std::string("hnswlib: cannot allocate the index: ") + e.what());
    }
    auto& h = *hnsw_;
    if (h.size_links_level0_ != want_link0 || h.size_links_per_element_ != want_link_up || h.maxM_ != max_m ||
        h.maxM0_ != 2 * max_m)  // this hnswlib derives its sizes otherwise than the checks above assumed
      throw std::logic_error("hnswlib adapter: link-block sizes disagree with hnswlib's own; update load_state");
    // Checked: fill the graph. Each upper list is assigned as it is allocated, and cur_element_count
    // grows with it, so hnswlib's destructor frees exactly what was allocated if malloc fails midway.
    std::size_t at = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const auto id = static_cast<hnswlib::tableint>(i);
      std::memcpy(h.get_linklist0(id), level0.data() + i * link0, link0);
      std::memcpy(h.getDataByInternalId(id), base.row(static_cast<std::int64_t>(labels[i])), h.data_size_);
      h.setExternalLabel(id, labels[i]);
      h.element_levels_[i] = levels[i];
      h.linkLists_[i] = nullptr;
      if (levels[i] > 0) {
        const std::size_t bytes = static_cast<std::size_t>(levels[i]) * link_up;
        h.linkLists_[i] = static_cast<char*>(std::malloc(bytes));
        if (!h.linkLists_[i]) {
          h.element_levels_[i] = 0;
          h.cur_element_count = i;
          in.fail("hnswlib: out of memory for the upper link lists");
        }
        std::memcpy(h.linkLists_[i], upper.data() + at, bytes);
        at += bytes;
      }
      h.cur_element_count = i + 1;
      h.label_lookup_[labels[i]] = id;  // internal-id order is insertion order: the built map's history
    }
    h.maxlevel_ = maxlevel;
    h.enterpoint_node_ = entry;
    finish(base);
  }

  void search(MatrixView queries, int k, std::int64_t* ids, float* dists, const QueryParams* params,
              SearchStats* stats) const override {
    search::detail::validate_queries(queries, size(), dim(), k, ids, dists, "hnswlib");
    const auto& p = params_or(params, defaults_, "hnswlib");
    const int kk = static_cast<int>(std::min<std::int64_t>(k, n_));
    std::shared_lock<std::shared_mutex> shared(ef_mutex_, std::defer_lock);
    for (;;) {  // hold the lock shared with the wanted ef in place
      shared.lock();
      if (current_ef_ == static_cast<std::size_t>(p.ef)) break;
      shared.unlock();
      std::unique_lock<std::shared_mutex> exclusive(ef_mutex_);
      current_ef_ = static_cast<std::size_t>(p.ef);
      hnsw_->setEf(current_ef_);
    }
    const SoleCallProbe::Ticket ticket = probe_.enter();
    const long evals_before = hnsw_->metric_distance_computations.load();
    const long hops_before = hnsw_->metric_hops.load();
    struct Leave {  // the probe must be left on every path, exceptions included
      SoleCallProbe& probe;
      SoleCallProbe::Ticket ticket;
      bool done = false;
      bool leave() { done = true; return probe.leave(ticket); }
      ~Leave() { if (!done) probe.leave(ticket); }
    } leave_guard{probe_, ticket};
    search::detail::for_each_query(queries.rows, p.threads, nullptr, [&](std::int64_t q, SearchStats&) {
      auto heap = hnsw_->searchKnn(queries.row(q), static_cast<std::size_t>(kk));  // farthest on top
      std::vector<std::int64_t> lab(heap.size());
      std::vector<float> d2(heap.size());
      for (std::size_t i = heap.size(); i-- > 0;) {
        d2[i] = heap.top().first;
        lab[i] = static_cast<std::int64_t>(heap.top().second);
        heap.pop();
      }
      write_squared(k, static_cast<int>(lab.size()), lab.data(), d2.data(), ids + q * k, dists + q * k);
    });
    const long evals_after = hnsw_->metric_distance_computations.load();
    const long hops_after = hnsw_->metric_hops.load();
    if (leave_guard.leave() && stats) {
      stats->dist_evals += static_cast<std::uint64_t>(evals_after - evals_before);
      stats->nodes_visited += static_cast<std::uint64_t>(hops_after - hops_before);
    }
  }

  std::unique_ptr<QueryParams> make_query_params(const ParamMap& given) const override {
    const ParamMap p = search::detail::query_params_with_defaults("hnswlib", given);
    auto out = std::make_unique<HnswQueryParams>();
    out->ef = positive_int(p, "ef", "hnswlib");
    out->threads = parse_threads(p, "hnswlib");
    return out;
  }

  std::size_t memory_bytes() const override {
    if (!hnsw_) return 0;
    const auto& h = *hnsw_;
    std::size_t upper = 0;
    for (int level : h.element_levels_) upper += static_cast<std::size_t>(level) * h.size_links_per_element_;
    const std::size_t per_element = sizeof(void*) /* linkLists_ */ + sizeof(std::mutex) /* link_list_locks_ */;
    const std::size_t label_map =
        h.label_lookup_.bucket_count() * sizeof(void*) +
        h.label_lookup_.size() * (sizeof(std::pair<const hnswlib::labeltype, hnswlib::tableint>) + sizeof(void*));
    return h.max_elements_ * h.size_data_per_element_ + upper + h.max_elements_ * per_element +
           h.element_levels_.capacity() * sizeof(int) + h.link_list_update_locks_.size() * sizeof(std::mutex) +
           label_map + h.max_elements_ * sizeof(hnswlib::vl_type);
  }
  std::int64_t size() const override { return hnsw_ ? n_ : 0; }
  std::int64_t dim() const override { return d_; }

 private:
  // An empty hnswlib index for base's shape with the spec's parameters (build and load start here).
  void make_empty(MatrixView base) {
    hnsw_.reset();
    space_ = std::make_unique<hnswlib::L2Space>(static_cast<std::size_t>(base.cols));
    hnsw_ = std::make_unique<hnswlib::HierarchicalNSW<float>>(space_.get(), static_cast<std::size_t>(base.rows),
                                                              static_cast<std::size_t>(M_),
                                                              static_cast<std::size_t>(ef_construction_),
                                                              static_cast<std::size_t>(seed_));
  }
  void finish(MatrixView base) {
    base_ = base;
    n_ = base.rows;
    d_ = base.cols;
    current_ef_ = 10;  // hnswlib's default
    hnsw_->setEf(current_ef_);
  }

  int M_, ef_construction_, seed_;
  bool shuffled_;
  std::int64_t n_ = 0, d_ = 0;
  MatrixView base_;  // what the graph was built over (saved_base); hnswlib keeps its own vector copies
  std::unique_ptr<hnswlib::L2Space> space_;  // must outlive hnsw_ (declared first, destroyed last)
  std::unique_ptr<hnswlib::HierarchicalNSW<float>> hnsw_;
  mutable std::shared_mutex ef_mutex_;
  mutable std::size_t current_ef_ = 10;
  mutable SoleCallProbe probe_;
  HnswQueryParams defaults_;
};

}  // namespace

POSEBENCH_REGISTER_INDEX(search::MethodInfo{
    "hnswlib", "hnswlib", "hnswlib HierarchicalNSW (L2Space, SIMD), approximate, ef-bounded",
    {ParamInfo{"M", "16", ParamInfo::Kind::Build, "graph neighbours per node (2M on layer 0)"},
     ParamInfo{"ef_construction", "200", ParamInfo::Kind::Build, "candidate list size while building"},
     ParamInfo{"seed", "100", ParamInfo::Kind::Build, "level-assignment seed (hnswlib's default 100); also seeds order=shuffled"},
     ParamInfo{"order", "shuffled", ParamInfo::Kind::Build,
               "insertion order: shuffled (seeded random, as faiss-hnsw does) or id (row order: clip after clip)"},
     ParamInfo{"ef", search::param_text(HnswQueryParams{}.ef), ParamInfo::Kind::Query, "candidate list size while searching (raised to k if smaller)"},
     threads_param(HnswQueryParams{}.threads)},
    [](const ParamMap& p) -> std::unique_ptr<search::Index> { return std::make_unique<HnswIndex>(p); },
    search::MethodTraits::approximate({"hnswlib", "hnswlib(ef=128)", "hnswlib(M=6,ef_construction=40,order=id,seed=7,ef=10)"})
        .can_be_saved()});

}  // namespace posebench::peers
