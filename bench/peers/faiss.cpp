// Peer adapters: FAISS 1.7.3 (Debian libfaiss-dev, CPU, OpenBLAS).
//
// Specs (build ; query):
//   faiss-flat( ; threads)                           IndexFlatL2, exhaustive
//   faiss-hnsw(M=32, ef_construction=40 ; ef_search=128, threads)   IndexHNSWFlat
//   faiss-ivf(nlist=128 ; nprobe=8, threads)          IndexIVFFlat over an IndexFlatL2 coarse quantizer
//   faiss-lsh(nbits=128 ; k_factor=10, threads)       IndexLSH (random rotation + sign bits), with an exact
//                                                     re-rank of k * k_factor Hamming candidates
// Distances: FAISS returns SQUARED L2; results leave as true distances. Two exceptions, both because
//       FAISS's own numbers are not Euclidean distances of the returned points:
//   - faiss-flat: for batches of >= 20 queries FAISS computes |x|^2 + |y|^2 - 2<x,y> with BLAS in float,
//     which loses most digits for near neighbours (squared distances ~1e-4 against norms ~10). Its ids
//     are kept as FAISS ranks them; their distances are recomputed exactly (and re-sorted) here.
//   - faiss-lsh: IndexLSH ranks by Hamming distance; candidates are re-ranked by exact distance.
// Data: every FAISS index here stores its own copy of the vectors (FAISS has no non-owning storage);
//       memory_bytes() counts it.
// Memory: measured from FAISS's own containers: codes vectors (IndexFlatCodes::codes), HNSW neighbour /
//       level / offset tables, the IVF inverted lists (codes + ids per list) and quantizer centroids, the
//       LSH rotation matrix and thresholds. Capacities, in bytes.
// efSearch: FAISS 1.7.3 caps a per-call SearchParametersHNSW::efSearch at the index's own hnsw.efSearch
//       (checked on random data: params ef 128 and 512 give exactly the recall of the default 16). So the
//       adapter sets hnsw.efSearch itself, as hnswlib's adapter sets ef: searches with the index's current
//       efSearch share a lock; a search asking for another one takes it exclusively to change it.
// Threads: FAISS CPU indexes support concurrent searches; each batch is parallelised by FAISS's own
//       OpenMP loops, with OpenMP's thread count set to `threads` for the call (0: leave it).
//       Note: the FAISS reference figure is IndexFlatL2 answering one query per call (m = 1).
// Stats: faiss-flat and faiss-lsh count their scans exactly (n per query; LSH: n Hamming codes scanned
//       as nodes_visited, re-ranked candidates as dist_evals). faiss-ivf reads FAISS's process-wide
//       indexIVF_stats.ndis before and after the call, reported only when no other search of the same
//       adapter overlapped (SoleCallProbe), else 0. faiss-hnsw: FAISS 1.7.3 leaves hnsw_stats.ndis at 0
//       in IndexHNSW::search (checked), so no distance count is available (0).
// Saving (Index::save / load, search/saved.h): every kind. The state is FAISS's own serialisation
//       (faiss::write_index into memory, read back with faiss::read_index), inside our saved-index file,
//       whose header checks the spec, the base and the payload checksum before FAISS reads a byte. FAISS
//       keeps its own copy of the vectors, so its bytes hold them (the file is about the base's size).
//       Loading checks that FAISS read an index of the spec's kind and parameters over the base's shape.
#include <faiss/IndexFlat.h>
#include <faiss/IndexHNSW.h>
#include <faiss/IndexIVF.h>
#include <faiss/IndexIVFFlat.h>
#include <faiss/IndexLSH.h>
#include <faiss/impl/FaissException.h>
#include <faiss/impl/io.h>
#include <faiss/index_io.h>
#include <faiss/invlists/InvertedLists.h>

#include <mutex>
#include <shared_mutex>

#include "bench/peers/peer_common.h"
#include "search/saved.h"

namespace posebench::peers {
namespace {

enum class Kind { Flat, Hnsw, Ivf, Lsh };

const char* name_of(Kind k) {
  switch (k) {
    case Kind::Flat: return "faiss-flat";
    case Kind::Hnsw: return "faiss-hnsw";
    case Kind::Ivf: return "faiss-ivf";
    case Kind::Lsh: return "faiss-lsh";
  }
  return "faiss";
}

struct FaissQueryParams final : QueryParams {
  int ef_search = 128;
  int nprobe = 8;
  int k_factor = 10;
  int threads = 0;
};

constexpr int kFaissDefaultEfSearch = 16;  // faiss::HNSW's own default

template <class T>
std::size_t cap_bytes(const std::vector<T>& v) {
  return v.capacity() * sizeof(T);
}

std::size_t codes_bytes(const faiss::Index* index) {
  const auto* flat = dynamic_cast<const faiss::IndexFlatCodes*>(index);
  return flat ? cap_bytes(flat->codes) : 0;
}

class FaissIndex final : public search::Index {
 public:
  FaissIndex(Kind kind, const ParamMap& p) : kind_(kind), name_(name_of(kind)) {
    switch (kind) {
      case Kind::Flat: spec_ = name_; break;
      case Kind::Hnsw:
        M_ = positive_int(p, "M", name_);
        ef_construction_ = positive_int(p, "ef_construction", name_);
        spec_ = name_ + "(M=" + std::to_string(M_) + ",ef_construction=" + std::to_string(ef_construction_) + ")";
        break;
      case Kind::Ivf:
        nlist_ = positive_int(p, "nlist", name_);
        spec_ = name_ + "(nlist=" + std::to_string(nlist_) + ")";
        break;
      case Kind::Lsh:
        nbits_ = positive_int(p, "nbits", name_);
        spec_ = name_ + "(nbits=" + std::to_string(nbits_) + ")";
        break;
    }
  }

  std::string spec() const override { return spec_; }

  void build(MatrixView base) override {
    search::detail::validate_base(base, name_);
    if (kind_ == Kind::Ivf && nlist_ > base.rows)
      throw SearchError(name_ + ": nlist=" + std::to_string(nlist_) + " exceeds the " + std::to_string(base.rows) +
                        " base points (k-means needs at least one point per list)");
    index_.reset();
    quantizer_.reset();
    base_ = base;
    const auto d = static_cast<faiss::Index::idx_t>(base.cols);
    try {
      switch (kind_) {
        case Kind::Flat: index_ = std::make_unique<faiss::IndexFlatL2>(d); break;
        case Kind::Hnsw: {
          auto h = std::make_unique<faiss::IndexHNSWFlat>(static_cast<int>(d), M_);
          h->hnsw.efConstruction = ef_construction_;
          index_ = std::move(h);
          break;
        }
        case Kind::Ivf: {
          quantizer_ = std::make_unique<faiss::IndexFlatL2>(d);
          auto ivf = std::make_unique<faiss::IndexIVFFlat>(quantizer_.get(), static_cast<std::size_t>(d),
                                                          static_cast<std::size_t>(nlist_));
          ivf->cp.verbose = false;
          index_ = std::move(ivf);
          break;
        }
        case Kind::Lsh:
          index_ = std::make_unique<faiss::IndexLSH>(d, nbits_, /*rotate_data=*/true, /*train_thresholds=*/true);
          break;
      }
      if (!index_->is_trained) index_->train(base.rows, base.data);
      index_->add(base.rows, base.data);
    } catch (const faiss::FaissException& e) {
      index_.reset();
      throw SearchError(name_ + ": FAISS failed to build: " + e.what());
    }
  }

  void search(MatrixView queries, int k, std::int64_t* ids, float* dists, const QueryParams* params,
              SearchStats* stats) const override {
    search::detail::validate_queries(queries, size(), dim(), k, ids, dists, name_);
    const auto& p = params_or(params, defaults_, name_);
    const std::int64_t m = queries.rows, n = base_.rows;
    if (m == 0) return;
    const int kk = static_cast<int>(std::min<std::int64_t>(k, n));
    // LSH asks FAISS for k * k_factor Hamming candidates to re-rank.
    const int kc = kind_ == Kind::Lsh ? static_cast<int>(std::min<std::int64_t>(std::int64_t(kk) * p.k_factor, n)) : kk;
    std::vector<faiss::Index::idx_t> lab(static_cast<std::size_t>(m * kc));
    std::vector<float> d2(static_cast<std::size_t>(m * kc));

    std::shared_lock<std::shared_mutex> ef_lock(ef_mutex_, std::defer_lock);
    if (kind_ == Kind::Hnsw) {
      auto* h = static_cast<faiss::IndexHNSW*>(index_.get());
      for (;;) {  // hold the lock shared with the wanted efSearch in place (see efSearch above)
        ef_lock.lock();
        if (h->hnsw.efSearch == p.ef_search) break;
        ef_lock.unlock();
        std::unique_lock<std::shared_mutex> exclusive(ef_mutex_);
        h->hnsw.efSearch = p.ef_search;
      }
    }
    const SoleCallProbe::Ticket ticket = probe_.enter();
    const std::size_t ndis_before = faiss::indexIVF_stats.ndis;
    try {
      with_omp_threads(p.threads, [&] {
        if (kind_ == Kind::Hnsw) {
          faiss::SearchParametersHNSW sp;
          sp.efSearch = p.ef_search;
          index_->search(m, queries.data, kc, d2.data(), lab.data(), &sp);
        } else if (kind_ == Kind::Ivf) {
          faiss::SearchParametersIVF sp;
          sp.nprobe = static_cast<std::size_t>(p.nprobe);
          index_->search(m, queries.data, kc, d2.data(), lab.data(), &sp);
        } else {
          index_->search(m, queries.data, kc, d2.data(), lab.data());
        }
      });
    } catch (const faiss::FaissException& e) {
      probe_.leave(ticket);
      throw SearchError(name_ + ": FAISS search failed: " + e.what());
    }
    const std::size_t ndis_after = faiss::indexIVF_stats.ndis;
    const bool sole = probe_.leave(ticket);

    SearchStats local;
    if (kind_ == Kind::Flat || kind_ == Kind::Lsh) {
      // Exact distances of FAISS's candidates (see Distances above), re-sorted.
      for (std::int64_t q = 0; q < m; ++q)
        local.dist_evals +=
            rerank_exact(base_, queries.row(q), lab.data() + q * kc, kc, k, ids + q * k, dists + q * k);
      if (kind_ == Kind::Flat) {
        local.dist_evals = static_cast<std::uint64_t>(m * n);  // the scan; the re-check is ours, not FAISS's
        local.nodes_visited = static_cast<std::uint64_t>(m * n);
      } else {
        local.nodes_visited = static_cast<std::uint64_t>(m * n);  // Hamming codes scanned
        local.candidates = local.dist_evals;
      }
    } else {
      for (std::int64_t q = 0; q < m; ++q)
        write_squared(k, kc, lab.data() + q * kc, d2.data() + q * kc, ids + q * k, dists + q * k);
      if (kind_ == Kind::Ivf && sole && ndis_after >= ndis_before) local.dist_evals = ndis_after - ndis_before;
    }
    if (stats) *stats += local;
  }

  std::unique_ptr<QueryParams> make_query_params(const ParamMap& given) const override {
    const ParamMap p = search::detail::query_params_with_defaults(name_, given);
    auto out = std::make_unique<FaissQueryParams>();
    if (p.count("ef_search")) out->ef_search = positive_int(p, "ef_search", name_);
    if (p.count("nprobe")) {
      out->nprobe = positive_int(p, "nprobe", name_);
      if (out->nprobe > nlist_)
        throw SearchError(name_ + ": nprobe=" + std::to_string(out->nprobe) + " exceeds nlist=" +
                          std::to_string(nlist_));
    }
    if (p.count("k_factor")) out->k_factor = positive_int(p, "k_factor", name_);
    out->threads = parse_threads(p, name_);
    return out;
  }

  std::size_t memory_bytes() const override {
    if (!index_) return 0;
    switch (kind_) {
      case Kind::Flat: return codes_bytes(index_.get());
      case Kind::Hnsw: {
        const auto* h = static_cast<const faiss::IndexHNSW*>(index_.get());
        return codes_bytes(h->storage) + cap_bytes(h->hnsw.neighbors) + cap_bytes(h->hnsw.levels) +
               cap_bytes(h->hnsw.offsets) + cap_bytes(h->hnsw.assign_probas) +
               cap_bytes(h->hnsw.cum_nneighbor_per_level);
      }
      case Kind::Ivf: {
        const auto* ivf = static_cast<const faiss::IndexIVF*>(index_.get());
        std::size_t bytes = codes_bytes(quantizer_.get());
        if (const auto* lists = dynamic_cast<const faiss::ArrayInvertedLists*>(ivf->invlists)) {
          for (const auto& c : lists->codes) bytes += cap_bytes(c);
          for (const auto& i : lists->ids) bytes += cap_bytes(i);
        }
        return bytes;
      }
      case Kind::Lsh: {
        const auto* lsh = static_cast<const faiss::IndexLSH*>(index_.get());
        return codes_bytes(lsh) + cap_bytes(lsh->rrot.A) + cap_bytes(lsh->rrot.b) + cap_bytes(lsh->thresholds);
      }
    }
    return 0;
  }
  MatrixView saved_base() const override { return index_ ? base_ : MatrixView{}; }

  void save_state(search::IndexWriter& out) const override {
    faiss::VectorIOWriter w;
    try {
      // efSearch is a query knob the adapter sets per search; the file keeps FAISS's default, so the
      // bytes depend on the build alone.
      std::unique_lock<std::shared_mutex> lock(ef_mutex_);
      auto* h = dynamic_cast<faiss::IndexHNSW*>(index_.get());
      const int ef = h ? h->hnsw.efSearch : 0;
      if (h) h->hnsw.efSearch = kFaissDefaultEfSearch;
      faiss::write_index(index_.get(), &w);
      if (h) h->hnsw.efSearch = ef;
    } catch (const faiss::FaissException& e) {
      throw SearchError(name_ + ": FAISS failed to serialise the index: " + e.what());
    }
    out.vec(w.data);
  }

  void load_state(search::IndexReader& in, MatrixView base) override {
    index_.reset();
    quantizer_.reset();
    faiss::VectorIOReader r;
    r.data = in.vec<std::uint8_t>((name_ + " index bytes").c_str());
    std::unique_ptr<faiss::Index> loaded;
    try {
      loaded.reset(faiss::read_index(&r));
    } catch (const faiss::FaissException& e) {
      in.fail(name_ + ": FAISS cannot read its index: " + e.what());
    }
    in.check(r.rp == r.data.size(), name_ + ": " + std::to_string(r.data.size() - r.rp) +
                                        " bytes after FAISS's index");
    in.check(loaded->d == base.cols && loaded->ntotal == base.rows && loaded->is_trained,
             name_ + ": FAISS read a " + std::to_string(loaded->ntotal) + " x " + std::to_string(loaded->d) +
                 " index, the base is " + std::to_string(base.rows) + " x " + std::to_string(base.cols));
    const std::string other = name_ + ": FAISS read an index of another kind or parameters than '" + spec_ + "'";
    switch (kind_) {
      case Kind::Flat: in.check(dynamic_cast<faiss::IndexFlatL2*>(loaded.get()) != nullptr, other); break;
      case Kind::Hnsw: {
        auto* h = dynamic_cast<faiss::IndexHNSWFlat*>(loaded.get());
        in.check(h && h->hnsw.nb_neighbors(1) == M_ && h->hnsw.efConstruction == ef_construction_, other);
        break;
      }
      case Kind::Ivf: {
        auto* ivf = dynamic_cast<faiss::IndexIVFFlat*>(loaded.get());
        in.check(ivf && ivf->nlist == static_cast<std::size_t>(nlist_) && ivf->quantizer &&
                     dynamic_cast<faiss::IndexFlatL2*>(ivf->quantizer),
                 other);
        // The adapter owns the coarse quantizer, as after build().
        quantizer_.reset(ivf->quantizer);
        ivf->own_fields = false;
        break;
      }
      case Kind::Lsh: {
        auto* lsh = dynamic_cast<faiss::IndexLSH*>(loaded.get());
        in.check(lsh && lsh->nbits == nbits_, other);
        break;
      }
    }
    index_ = std::move(loaded);
    base_ = base;
  }

  std::int64_t size() const override { return index_ ? base_.rows : 0; }
  std::int64_t dim() const override { return base_.cols; }

 private:
  Kind kind_;
  std::string name_, spec_;
  int M_ = 32, ef_construction_ = 40, nlist_ = 128, nbits_ = 128;
  MatrixView base_;
  std::unique_ptr<faiss::Index> quantizer_;  // IVF's coarse quantizer; declared first, destroyed last
  std::unique_ptr<faiss::Index> index_;
  mutable SoleCallProbe probe_;
  mutable std::shared_mutex ef_mutex_;  // guards hnsw.efSearch (faiss-hnsw only)
  FaissQueryParams defaults_;
};

std::unique_ptr<search::Index> make(Kind kind, const ParamMap& p) { return std::make_unique<FaissIndex>(kind, p); }

}  // namespace

POSEBENCH_REGISTER_INDEX(search::MethodInfo{
    "faiss-flat", "faiss", "FAISS IndexFlatL2: exhaustive scan (BLAS for batches >= 20 queries)",
    {threads_param(FaissQueryParams{}.threads)},
    [](const ParamMap& p) { return make(Kind::Flat, p); },
    search::MethodTraits::always_exact({"faiss-flat"}).can_be_saved()});

POSEBENCH_REGISTER_INDEX(search::MethodInfo{
    "faiss-hnsw", "faiss", "FAISS IndexHNSWFlat: HNSW graph over a flat copy",
    {ParamInfo{"M", "32", ParamInfo::Kind::Build, "graph neighbours per node (2M on layer 0)"},
     ParamInfo{"ef_construction", "40", ParamInfo::Kind::Build, "candidate list size while building"},
     ParamInfo{"ef_search", search::param_text(FaissQueryParams{}.ef_search), ParamInfo::Kind::Query, "candidate list size while searching (efSearch)"},
     threads_param(FaissQueryParams{}.threads)},
    [](const ParamMap& p) { return make(Kind::Hnsw, p); },
    search::MethodTraits::approximate({"faiss-hnsw", "faiss-hnsw(M=16,ef_construction=40,ef_search=128)"})
        .can_be_saved()});

POSEBENCH_REGISTER_INDEX(search::MethodInfo{
    "faiss-ivf", "faiss", "FAISS IndexIVFFlat: k-means inverted lists, exact distances within probed lists",
    {ParamInfo{"nlist", "128", ParamInfo::Kind::Build, "number of k-means lists (at most n)"},
     ParamInfo{"nprobe", search::param_text(FaissQueryParams{}.nprobe), ParamInfo::Kind::Query, "lists scanned per query (at most nlist)"}, threads_param(FaissQueryParams{}.threads)},
    [](const ParamMap& p) { return make(Kind::Ivf, p); },
    search::MethodTraits::approximate({"faiss-ivf(nlist=4,nprobe=2)", "faiss-ivf(nlist=16,nprobe=4)"}).can_be_saved()});

POSEBENCH_REGISTER_INDEX(search::MethodInfo{
    "faiss-lsh", "faiss", "FAISS IndexLSH (rotation + trained sign thresholds), exact re-rank of candidates",
    {ParamInfo{"nbits", "128", ParamInfo::Kind::Build, "bits per code"},
     ParamInfo{"k_factor", search::param_text(FaissQueryParams{}.k_factor), ParamInfo::Kind::Query, "Hamming candidates re-ranked: k * k_factor"},
     threads_param(FaissQueryParams{}.threads)},
    [](const ParamMap& p) { return make(Kind::Lsh, p); },
    search::MethodTraits::approximate({"faiss-lsh", "faiss-lsh(nbits=64,k_factor=4)"}).can_be_saved()});

}  // namespace posebench::peers
