// lsh: p-stable locality-sensitive hashing for L2 (Datar, Immorlica, Indyk & Mirrokni, "Locality-
// sensitive hashing scheme based on p-stable distributions", SoCG 2004) with query-directed multi-probe
// (Lv, Josephson, Wang, Charikar & Li, "Multi-probe LSH", VLDB 2007) and exact re-ranking.
//
// Each of `tables` tables hashes a point x by `bits` functions h_i(x) = floor((a_i . x + b_i) / w),
// a_i ~ N(0, I_d), b_i ~ U[0, w); the bucket key is a linear 64-bit mix of the bits integers (a
// collision of two different tuples only adds candidates). w is in the feature space's units (metres):
// two points at distance r collide in one function with probability that falls with r / w.
// Multi-probe: besides the query's own bucket, each table probes the `probes` neighbouring buckets with
// the smallest query-directed score sum(distance to the crossed slab boundary)^2, generated in score
// order with the shift/expand heap of Lv et al. (a perturbation set never moves one function both ways).
// Candidates from all tables are deduplicated, then re-ranked by their exact distance on the base, so
// reported distances are true distances and recall is the only approximation.
// Storage: per table, the n ids sorted by bucket key (int32) and an open-addressing hash table from key
// to (first, count). Seeded (build param seed): equal seeds give identical tables.
// Bucket width: w=auto (the default) picks w at build time from a seeded sample of the base so that a
// query near the base re-ranks about `rerank` (default 10%) of the base at 4 probes (choose_width
// below), so one spec serves a dense base (bandai, neighbours a few centimetres away) and a sparse one
// (cmu 120 Hz heldout, tens of centimetres); an explicit w (metres) is still accepted.
// Probes: probes=auto (the default) visits buckets of all tables in ascending score until the query's
// candidates reach `rerank` of the base, as many buckets as that were probed, or the next bucket is
// unlikely to hold a point within the current k-th distance (auto_probe below). A width fitted to
// queries near the base is narrow for a query far from it (a pose of another style, another
// performer, a ragdoll), whose own buckets then hold almost nothing: a fixed probe count leaves such
// a query with a handful of candidates, the budget gives it the same share of the base as any other.
// A fixed count is still accepted (probes=N: the home bucket and N perturbations per table).
// Defaults tables=8, bits=12, w=auto, rerank=0.1, probes=auto.
#include <algorithm>
#include <cmath>
#include <numeric>
#include "search/common.h"
#include "search/random.h"
#include "search/registry.h"
#include "search/saved.h"

namespace posebench::search {
namespace {

// probes = kAutoProbes: probe until the query's candidates reach its budget (see search()).
constexpr int kAutoProbes = -1;
// The most extra buckets a table may be asked to probe, fixed or auto.
constexpr int kMaxProbes = 4096;
// The fixed probe count at which w=auto fits the width to `rerank`: a query near the base then fills
// its budget within a few buckets per table, and a far one, whose own buckets are nearly empty at that
// width, reaches its budget in fewer probes than at a width fitted to more (each probe is a random read).
constexpr int kCalibrationProbes = 4;
// probes=auto's stop: a bucket of score S (units of w^2) is skipped once S > kStopSigma2 (r_k / w)^2.
constexpr double kStopSigma2 = 4.0;

struct LshQueryParams final : QueryParams {
  int probes = kAutoProbes;  // the registered default (the registry reads it from here)
  int threads = 0;           // batch OpenMP threads; 0: OpenMP default
};

std::string probes_text(int probes) { return probes == kAutoProbes ? "auto" : std::to_string(probes); }


// floor(f), the slab a projection falls in, clamped into int64 first: a large (but accepted) feature
// value can project beyond int64's range, and converting such a float is undefined behaviour.
std::int64_t slab(float f) { return static_cast<std::int64_t>(std::clamp(std::floor(f), -9.0e18f, 9.0e18f)); }

// The bucket key of M projections f (offset, divided by w) under a table's M key multipliers.
std::uint64_t bucket_key(const float* f, int M, const std::uint64_t* mult) {
  std::uint64_t key = 0;
  for (int i = 0; i < M; ++i) key += static_cast<std::uint64_t>(slab(f[i])) * mult[i];
  return key;
}

// One table's bucket keys in probing order: the query's own bucket, then its perturbations by
// ascending query-directed score sum(distance to the crossed slab boundary)^2 (in units of w),
// generated lazily with the shift/expand min-heap of Lv et al. (Fig. 5), so probes=auto can go on as
// long as its budget asks. A perturbation set never moves one function both ways.
class ProbeSequence {
 public:
  /// f: the table's M projections (offset, divided by w); mult: its M key multipliers (kept by pointer:
  /// the index outlives the sequence).
  void start(const float* f, int M, const std::uint64_t* mult) {
    mult_ = mult;
    home_ = bucket_key(f, M, mult);
    // 2M single moves (function i, direction), sorted by the squared distance to the boundary crossed.
    nm_ = 2 * M;
    for (int i = 0; i < M; ++i) {
      const float frac = f[i] - std::floor(f[i]);
      moves_[2 * i] = {frac * frac, i, -1};
      moves_[2 * i + 1] = {(1.f - frac) * (1.f - frac), i, +1};
    }
    std::sort(moves_, moves_ + nm_, [](const Move& a, const Move& b) { return a.z2 < b.z2; });
    heap_.clear();
    heap_.emplace_back(moves_[0].z2, 1ull);
    home_done_ = false;
  }

  /// The next key and its score (0 for the home bucket); false once every perturbation set is spent.
  bool next(std::uint64_t& key) {
    float score = 0.f;
    return next(key, score);
  }
  bool next(std::uint64_t& key, float& score_out) {
    if (!home_done_) {
      home_done_ = true;
      key = home_;
      score_out = 0.f;
      return true;
    }
    auto cmp = [](const Set& a, const Set& b) { return a.first > b.first; };
    while (!heap_.empty()) {
      std::pop_heap(heap_.begin(), heap_.end(), cmp);
      const auto [score, set] = heap_.back();
      heap_.pop_back();
      const int m = 63 - __builtin_clzll(set);  // the highest move in the set
      if (m + 1 < nm_) {
        const std::uint64_t nxt = 1ull << (m + 1);
        heap_.emplace_back(score - moves_[m].z2 + moves_[m + 1].z2, (set & ~(1ull << m)) | nxt);  // shift
        std::push_heap(heap_.begin(), heap_.end(), cmp);
        heap_.emplace_back(score + moves_[m + 1].z2, set | nxt);  // expand
        std::push_heap(heap_.begin(), heap_.end(), cmp);
      }
      if (!valid(set)) continue;
      score_out = score;
      key = home_;
      for (std::uint64_t r = set; r; r &= r - 1) {
        const Move& mv = moves_[__builtin_ctzll(r)];
        key += static_cast<std::uint64_t>(static_cast<std::int64_t>(mv.dir)) * mult_[mv.fn];
      }
      return true;
    }
    return false;
  }

 private:
  struct Move {
    float z2;
    int fn;
    int dir;
  };
  using Set = std::pair<float, std::uint64_t>;  // (score, bitmask over the sorted moves)

  bool valid(std::uint64_t set) const {
    std::uint64_t fns = 0;
    for (std::uint64_t r = set; r; r &= r - 1) {
      const std::uint64_t b = 1ull << moves_[__builtin_ctzll(r)].fn;
      if (fns & b) return false;  // the same function moved both ways
      fns |= b;
    }
    return true;
  }

  const std::uint64_t* mult_ = nullptr;
  std::uint64_t home_ = 0;
  bool home_done_ = false;
  Move moves_[64];
  int nm_ = 0;
  std::vector<Set> heap_;
};

struct Slot {
  std::uint64_t key = 0;
  std::uint32_t first = 0;
  std::uint32_t count = 0;  // 0: empty slot
};

class LshIndex final : public Index {
 public:
  // search(..., params = nullptr) uses LshQueryParams' defaults, which are the registered ones.
  // w_auto: choose w at build time (w is then ignored).
  LshIndex(int tables, int bits, double w, bool w_auto, double rerank, std::uint64_t seed)
      : L_(tables), M_(bits), w_(w), auto_(w_auto), rerank_(rerank), seed_(seed) {}

  std::string spec() const override {
    char wbuf[32], rbuf[32];
    std::snprintf(wbuf, sizeof wbuf, "%g", w_);
    std::snprintf(rbuf, sizeof rbuf, "%g", rerank_);
    return "lsh(tables=" + std::to_string(L_) + ",bits=" + std::to_string(M_) +
           ",w=" + (auto_ ? std::string("auto") : std::string(wbuf)) + ",rerank=" + rbuf + ",seed=" + std::to_string(seed_) + ")";
  }

  /// The bucket width in use (the one chosen at build time for w=auto; 0 before that build).
  double bucket_width() const { return auto_ && base_.rows == 0 ? 0.0 : w_; }

  void build(MatrixView base) override {
    detail::validate_base(base, "lsh");
    if (base.rows > std::numeric_limits<std::int32_t>::max())
      throw SearchError("lsh: at most 2^31-1 points, got " + std::to_string(base.rows));
    base_ = base;
    const std::int64_t n = base.rows, d = base.cols;
    const int H = L_ * M_;
    // search/random.h, not <random>'s distributions: the same seed gives the same tables everywhere.
    random::Engine rng(seed_);
    // Projections pre-divided by w so a hash is floor(a' . x + b').
    std::vector<double> raw(static_cast<std::size_t>(H * d));
    proj_.resize(static_cast<std::size_t>(H * d));
    offs_.resize(static_cast<std::size_t>(H));
    mult_.resize(static_cast<std::size_t>(H));
    for (int h = 0; h < H; ++h) {
      for (std::int64_t j = 0; j < d; ++j) raw[h * d + j] = random::normal(rng);
      offs_[h] = static_cast<float>(random::uniform01(rng));  // b ~ U[0, w), pre-divided by w
      mult_[h] = rng() | 1ull;
    }
    if (auto_) w_ = choose_width(base, raw);
    for (std::size_t i = 0; i < raw.size(); ++i) proj_[i] = static_cast<float>(raw[i] / w_);
    ids_.assign(static_cast<std::size_t>(L_ * n), 0);
    tables_.assign(static_cast<std::size_t>(L_), {});
    std::vector<std::uint64_t> keys(static_cast<std::size_t>(n));
    std::vector<float> f(static_cast<std::size_t>(H));
    std::vector<std::uint64_t> all_keys(static_cast<std::size_t>(L_ * n));
    for (std::int64_t i = 0; i < n; ++i) {
      project(base.row(i), f.data());
      for (int t = 0; t < L_; ++t) all_keys[t * n + i] = key_of(f.data(), t);
    }
    std::vector<std::int32_t> order(static_cast<std::size_t>(n));
    for (int t = 0; t < L_; ++t) {
      const std::uint64_t* k = all_keys.data() + t * n;
      std::iota(order.begin(), order.end(), 0);
      std::stable_sort(order.begin(), order.end(), [&](std::int32_t a, std::int32_t b) { return k[a] < k[b]; });
      std::int32_t* out = ids_.data() + t * n;
      std::copy(order.begin(), order.end(), out);
      std::int64_t buckets = 0;
      for (std::int64_t i = 0; i < n; ++i) buckets += (i == 0 || k[order[i]] != k[order[i - 1]]);
      std::size_t cap = 16;
      while (cap < static_cast<std::size_t>(2 * buckets)) cap <<= 1;
      auto& table = tables_[t];
      table.assign(cap, Slot{});
      for (std::int64_t i = 0; i < n;) {
        std::int64_t j = i;
        while (j < n && k[order[j]] == k[order[i]]) ++j;
        insert(table, k[order[i]], static_cast<std::uint32_t>(i), static_cast<std::uint32_t>(j - i));
        i = j;
      }
    }
  }

  void search(MatrixView queries, int k, std::int64_t* ids, float* dists, const QueryParams* params,
              SearchStats* stats) const override {
    detail::validate_queries(queries, base_.rows, base_.cols, k, ids, dists, "lsh");
    // A copy: with params == nullptr, params_or returns the temporary defaults, gone after this line.
    const LshQueryParams qp = detail::params_or(params, LshQueryParams{}, "lsh");
    const int probes = qp.probes;
    const std::int64_t n = base_.rows;
    const std::size_t budget = static_cast<std::size_t>(std::max<double>(k, std::ceil(rerank_ * static_cast<double>(n))));
    detail::for_each_query(queries.rows, qp.threads, stats, [&](std::int64_t qi, SearchStats& local) {
      const float* q = queries.row(qi);
      std::vector<float> f(static_cast<std::size_t>(L_ * M_));
      project(q, f.data());
      detail::touch(local, proj_.data(), sizeof(float) * proj_.size());
      detail::touch(local, offs_.data(), sizeof(float) * offs_.size());
      std::vector<std::uint64_t> seen(static_cast<std::size_t>((n + 63) / 64), 0);
      std::vector<std::int32_t> cand;
      cand.reserve(1024);
      std::vector<ProbeSequence> seqs(static_cast<std::size_t>(L_));
      for (int t = 0; t < L_; ++t) seqs[t].start(f.data() + t * M_, M_, mult_.data() + t * M_);
      // Appends bucket `key` of table t's new ids to cand (at most `room` of them).
      auto visit = [&](int t, std::uint64_t key, std::size_t room) {
        ++local.nodes_visited;
        const Slot* s = find(tables_[t], key);
        // The cost pass records the home slot (a probe's first read) and, when found, the slot and its ids.
        detail::touch(local, tables_[t].data() + slot_of(key, tables_[t].size() - 1), sizeof(Slot));
        if (!s) return;
        const std::int32_t* bucket = ids_.data() + t * n + s->first;
        detail::touch(local, s, sizeof(Slot));
        detail::touch(local, bucket, sizeof(std::int32_t) * std::min<std::size_t>(s->count, room));
        for (std::uint32_t c = 0; c < s->count && room > 0; ++c) {
          const std::int32_t id = bucket[c];
          std::uint64_t& word = seen[id >> 6];
          const std::uint64_t bit = 1ull << (id & 63);
          if (!(word & bit)) {
            word |= bit;
            cand.push_back(id);
            --room;
          }
        }
      };
      detail::TopK top(k);
      if (probes != kAutoProbes) {
        // Round r visits every table's r-th bucket (round 0: the query's own buckets).
        for (int t = 0; t < L_; ++t)
          for (int r = 0; r <= probes; ++r) {
            std::uint64_t key = 0;
            if (!seqs[t].next(key)) break;
            visit(t, key, cand.max_size());
          }
        detail::rerank(q, base_, cand.data(), cand.size(), top, local);
      } else {
        auto_probe(q, seqs, budget, visit, cand, top, local);
      }
      local.candidates += cand.size();
      top.write(ids + qi * k, dists + qi * k);
    });
  }

  std::unique_ptr<QueryParams> make_query_params(const ParamMap& given) const override {
    const ParamMap p = detail::query_params_with_defaults("lsh", given);
    auto out = std::make_unique<LshQueryParams>();
    const std::string probes = param_string(p, "probes");
    if (probes == "auto") {
      out->probes = kAutoProbes;
    } else {
      const std::string allowed = "lsh: probes must be 'auto' or in [0, " + std::to_string(kMaxProbes) + "], got ";
      try {
        out->probes = param_int(p, "probes");
      } catch (const SearchError&) {
        throw SearchError(allowed + "'" + probes + "'");
      }
      if (out->probes < 0 || out->probes > kMaxProbes) throw SearchError(allowed + std::to_string(out->probes));
    }
    out->threads = detail::parse_threads(p, "lsh");
    return out;
  }

  std::size_t memory_bytes() const override {
    std::size_t b = detail::bytes_of(proj_) + detail::bytes_of(offs_) + detail::bytes_of(mult_) + detail::bytes_of(ids_);
    for (const auto& t : tables_) b += detail::bytes_of(t);
    return b + detail::bytes_of(tables_);
  }
  std::int64_t size() const override { return base_.rows; }
  std::int64_t dim() const override { return base_.cols; }

  // Saved state (search/saved.h): the width in use, projections, offsets, key multipliers, tables.
  MatrixView saved_base() const override { return base_; }
  void save_state(IndexWriter& out) const override {
    out.pod(w_);
    out.vec(proj_);
    out.vec(offs_);
    out.vec(mult_);
    out.vec(ids_);
    for (const auto& t : tables_) out.vec(t);
  }
  void load_state(IndexReader& in, MatrixView base) override {
    const std::int64_t n = base.rows, d = base.cols, H = std::int64_t(L_) * M_;
    w_ = in.pod<double>("lsh width");
    proj_ = in.vec<float>("lsh projections");
    offs_ = in.vec<float>("lsh offsets");
    mult_ = in.vec<std::uint64_t>("lsh multipliers");
    ids_ = in.vec<std::int32_t>("lsh ids");
    in.check(w_ > 0 && std::isfinite(w_) && std::int64_t(proj_.size()) == H * d && std::int64_t(offs_.size()) == H &&
                 std::int64_t(mult_.size()) == H && std::int64_t(ids_.size()) == L_ * n,
             "lsh: arrays of the wrong size");
    // A NaN or infinite projection would make a bucket key from NaN (converting it is undefined).
    for (const auto* a : {&proj_, &offs_})
      for (float v : *a) in.check(std::isfinite(v), "lsh: a projection or offset is not finite");
    for (std::int32_t id : ids_) in.check(id >= 0 && id < n, "lsh: id " + std::to_string(id) + " out of range");
    tables_.assign(static_cast<std::size_t>(L_), {});
    for (auto& t : tables_) {
      t = in.vec<Slot>("lsh table");
      in.check(!t.empty() && (t.size() & (t.size() - 1)) == 0, "lsh: a table's size is not a power of two");
      for (const Slot& sl : t) in.check(std::int64_t(sl.first) + sl.count <= n, "lsh: a bucket is out of range");
    }
    base_ = base;
  }

 private:
  // probes=auto. Buckets are visited in ascending score over all tables together (each table's
  // sequence is already in score order), their new points re-ranked at once, until the first of:
  //   - the candidates reach the budget (rerank_ of the base): the re-ranked share is bounded;
  //   - as many buckets were probed as the budget allows candidates: a probe costs about what a
  //     re-rank does (one random read), so the work stays within twice the budget's;
  //   - the next bucket is unlikely to hold anything within the current k-th distance r_k.
  // The last test: a point at distance r from the query projects onto a random Gaussian direction
  // at a N(0, r^2) offset, so it lies in a bucket whose boundaries are z_i * w away (score S = sum z_i^2,
  // in units of w^2) with probability about exp(-S w^2 / (2 r^2)). Beyond S > kStopSigma2 * (r_k / w)^2
  // that chance is below exp(-kStopSigma2 / 2) for every point that could still enter the top k. A
  // query near the base (small r_k) stops after a few buckets; one far from it (a cross-set or
  // ragdoll pose, large r_k at a width fitted near the base) keeps probing up to its budget.
  template <class Visit>
  void auto_probe(const float* q, std::vector<ProbeSequence>& seqs, std::size_t budget, Visit& visit,
                  std::vector<std::int32_t>& cand, detail::TopK& top, SearchStats& local) const {
    using Entry = std::pair<float, int>;  // (score of the table's next bucket, table)
    std::vector<Entry> heap;
    heap.reserve(seqs.size());
    std::vector<std::uint64_t> pending(seqs.size());
    for (int t = 0; t < L_; ++t) {
      float sc = 0.f;
      if (seqs[t].next(pending[t], sc)) heap.emplace_back(sc, t);
    }
    auto cmp = [](const Entry& a, const Entry& b) { return a.first > b.first; };
    std::make_heap(heap.begin(), heap.end(), cmp);
    const double inv_w2 = 1.0 / (w_ * w_);
    std::vector<int> done(seqs.size(), 0);
    std::size_t probed = 0, ranked = 0;
    while (!heap.empty() && cand.size() < budget && probed < budget) {
      std::pop_heap(heap.begin(), heap.end(), cmp);
      const auto [score, t] = heap.back();
      heap.pop_back();
      if (top.full() && static_cast<double>(score) > kStopSigma2 * static_cast<double>(top.worst()) * inv_w2) break;
      visit(t, pending[t], budget - cand.size());
      ++probed;
      detail::rerank(q, base_, cand.data() + ranked, cand.size() - ranked, top, local);
      ranked = cand.size();
      float sc = 0.f;
      if (++done[t] <= kMaxProbes && seqs[t].next(pending[t], sc)) {
        heap.emplace_back(sc, t);
        std::push_heap(heap.begin(), heap.end(), cmp);
      }
    }
  }

  // w=auto: the width at which a query re-ranks about rerank_ of the base at the default probes.
  // Estimated on a seeded sample: S base rows stand for the base, Q base rows (not in S's count: a row
  // never counts itself) for the queries; their raw projections a.x are computed once, and for each
  // trial width the S keys are sorted per table and every Q's probe keys looked up, counting distinct
  // S rows hit. The fraction grows with w, so w is found by bisection on log w. Recall is what that
  // budget buys: the wider the bucket, the farther a neighbour may lie and still collide, so the width
  // follows the base's own scale instead of a figure tuned on one database.
  double choose_width(MatrixView base, const std::vector<double>& raw) {
    const std::int64_t n = base.rows, d = base.cols;
    const int H = L_ * M_;
    random::Engine rng(seed_ ^ 0x5bd1e995u);
    const std::int64_t ns = std::min<std::int64_t>(n, 20000), nq = std::min<std::int64_t>(n, 200);
    auto pick = [&](std::int64_t count) {
      std::vector<std::int64_t> rows(static_cast<std::size_t>(count));
      for (auto& r : rows) r = random::uniform_int(rng, 0, n - 1);
      return rows;
    };
    const std::vector<std::int64_t> srows = pick(ns), qrows = pick(nq);
    auto projections = [&](const std::vector<std::int64_t>& rows) {
      std::vector<double> out(rows.size() * static_cast<std::size_t>(H));
      for (std::size_t i = 0; i < rows.size(); ++i) {
        const float* x = base.row(rows[i]);
        for (int h = 0; h < H; ++h) {
          double s = 0;
          for (std::int64_t j = 0; j < d; ++j) s += raw[h * d + j] * x[j];
          out[i * H + h] = s;
        }
      }
      return out;
    };
    const std::vector<double> ps = projections(srows), pq = projections(qrows);
    const int probes = kCalibrationProbes;
    std::vector<std::vector<std::pair<std::uint64_t, std::int32_t>>> keys(static_cast<std::size_t>(L_));
    std::vector<float> f(static_cast<std::size_t>(H));
    std::vector<std::uint32_t> stamp(static_cast<std::size_t>(ns), 0);
    std::uint32_t now = 0;
    auto fraction = [&](double w) {
      for (int t = 0; t < L_; ++t) keys[t].resize(static_cast<std::size_t>(ns));
      for (std::int64_t i = 0; i < ns; ++i) {
        for (int h = 0; h < H; ++h) f[h] = static_cast<float>(ps[i * H + h] / w) + offs_[h];
        for (int t = 0; t < L_; ++t) keys[t][i] = {key_of(f.data(), t), static_cast<std::int32_t>(i)};
      }
      for (auto& k : keys) std::sort(k.begin(), k.end());
      double hits = 0;
      for (std::int64_t qi = 0; qi < nq; ++qi) {
        ++now;
        for (int h = 0; h < H; ++h) f[h] = static_cast<float>(pq[qi * H + h] / w) + offs_[h];
        for (int t = 0; t < L_; ++t) {
          ProbeSequence seq;
          seq.start(f.data() + t * M_, M_, mult_.data() + t * M_);
          std::uint64_t key = 0;
          for (int r = 0; r <= probes && seq.next(key); ++r) {
            auto it = std::lower_bound(keys[t].begin(), keys[t].end(), std::make_pair(key, std::int32_t{-1}));
            for (; it != keys[t].end() && it->first == key; ++it)
              if (srows[it->second] != qrows[qi] && stamp[it->second] != now) {
                stamp[it->second] = now;
                hits += 1;
              }
          }
        }
      }
      return hits / (static_cast<double>(nq) * static_cast<double>(ns));
    };
    // The bracket follows the data's own scale, the spread of the sample's projections (whatever the
    // unit): at a millionth of it almost every point has its own bucket, at a thousand times it one
    // bucket holds them all.
    double spread2 = 0;
    for (int h = 0; h < H; ++h) {
      double m = 0, m2 = 0;
      for (std::int64_t i = 0; i < ns; ++i) {
        m += ps[i * H + h];
        m2 += ps[i * H + h] * ps[i * H + h];
      }
      m /= static_cast<double>(ns);
      spread2 += std::max(0.0, m2 / static_cast<double>(ns) - m * m);
    }
    const double spread = spread2 > 0 ? std::sqrt(spread2 / H) : 1.0;
    double lo = std::log(spread * 1e-6), hi = std::log(spread * 1e3);
    for (int it = 0; it < 40; ++it) {
      const double mid = 0.5 * (lo + hi);
      (fraction(std::exp(mid)) < rerank_ ? lo : hi) = mid;
    }
    return std::exp(0.5 * (lo + hi));
  }

  void project(const float* x, float* f) const {
    const std::int64_t d = base_.cols;
    for (int h = 0; h < L_ * M_; ++h) {
      const float* a = proj_.data() + h * d;
      float s = 0.f;
#pragma omp simd reduction(+ : s)
      for (std::int64_t j = 0; j < d; ++j) s += a[j] * x[j];
      f[h] = s + offs_[h];
    }
  }

  std::uint64_t key_of(const float* f, int t) const { return bucket_key(f + t * M_, M_, mult_.data() + t * M_); }

  static std::size_t slot_of(std::uint64_t key, std::size_t mask) {
    std::uint64_t x = key ^ (key >> 31);
    x *= 0x9E3779B97F4A7C15ull;
    return static_cast<std::size_t>(x >> 17) & mask;
  }
  static void insert(std::vector<Slot>& table, std::uint64_t key, std::uint32_t first, std::uint32_t count) {
    const std::size_t mask = table.size() - 1;
    std::size_t s = slot_of(key, mask);
    while (table[s].count != 0) s = (s + 1) & mask;
    table[s] = Slot{key, first, count};
  }
  static const Slot* find(const std::vector<Slot>& table, std::uint64_t key) {
    const std::size_t mask = table.size() - 1;
    for (std::size_t s = slot_of(key, mask);; s = (s + 1) & mask) {
      if (table[s].count == 0) return nullptr;
      if (table[s].key == key) return &table[s];
    }
  }

  int L_, M_;
  double w_;
  bool auto_;
  double rerank_;
  std::uint64_t seed_;
  MatrixView base_;
  std::vector<float> proj_, offs_;
  std::vector<std::uint64_t> mult_;
  std::vector<std::int32_t> ids_;          // L × n, per table sorted by key
  std::vector<std::vector<Slot>> tables_;  // per table: key -> [first, first + count) of ids_
};

std::unique_ptr<Index> make_lsh(const ParamMap& p) {
  const int tables = param_int(p, "tables"), bits = param_int(p, "bits");
  const bool w_auto = param_string(p, "w") == "auto";
  const double w = w_auto ? 0.0 : param_double(p, "w");
  const double rerank = param_double(p, "rerank");
  const int seed = param_int(p, "seed");
  if (!(rerank > 0 && rerank <= 1)) throw SearchError("lsh: rerank must be in (0, 1], got " + p.at("rerank"));
  if (tables < 1 || tables > 1024) throw SearchError("lsh: tables must be in [1, 1024], got " + std::to_string(tables));
  if (bits < 1 || bits > 32) throw SearchError("lsh: bits must be in [1, 32], got " + std::to_string(bits));
  if (!w_auto && (!(w > 0) || !std::isfinite(w)))
    throw SearchError("lsh: w must be 'auto' or a positive number, got " + p.at("w"));
  if (seed < 0) throw SearchError("lsh: seed must be >= 0");
  return std::make_unique<LshIndex>(tables, bits, w, w_auto, rerank, static_cast<std::uint64_t>(seed));
}

}  // namespace

POSEBENCH_REGISTER_INDEX(MethodInfo{
    "lsh", "posebench",
    "p-stable LSH (Datar et al. 2004), query-directed multi-probe, exact re-rank of the candidates",
    {ParamInfo{"tables", "8", ParamInfo::Kind::Build, "number of hash tables L"},
     ParamInfo{"bits", "12", ParamInfo::Kind::Build, "projections concatenated per table M (<= 32)"},
     ParamInfo{"w", "auto", ParamInfo::Kind::Build,
               "bucket width in feature units (metres); auto: chosen at build time so a query re-ranks about "
               "`rerank` of the base"},
     ParamInfo{"rerank", "0.1", ParamInfo::Kind::Build,
               "share of the base a query re-ranks at most under probes=auto (its candidate budget), and the "
               "share w=auto fits the width to (queries near the base, 4 probes)"},
     ParamInfo{"seed", "1", ParamInfo::Kind::Build, "random seed of the projections"},
     ParamInfo{"probes", probes_text(LshQueryParams{}.probes), ParamInfo::Kind::Query,
               "extra buckets probed per table (multi-probe; 0 = classic LSH), or auto: buckets of all tables "
               "in score order until `rerank` of the base is re-ranked or the next bucket is unlikely to hold a "
               "point within the current k-th distance"},
     detail::threads_param(LshQueryParams{}.threads)},
    make_lsh,
    MethodTraits::approximate({"lsh", "lsh(probes=0)", "lsh(tables=4,bits=8,w=0.4,seed=7,probes=40)"})
        .can_be_saved()});

}  // namespace posebench::search
