// Index::open_stream, the cold default stream, and the warm tree stream (tree_stream.h explains it).
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "search/common.h"
#include "search/tree_stream.h"

namespace posebench::search {
namespace {

/// Every query through the index's own search(): what a method without a warm start does.
class ColdStream final : public StreamSearch {
 public:
  ColdStream(const Index& index, int k, const QueryParams* params) : index_(index), k_(k), params_(params) {}
  void next(const float* query, std::int64_t* ids, float* dists, SearchStats* stats) override {
    index_.search({query, 1, index_.dim()}, k_, ids, dists, params_, stats);
  }
  void reset() override {}

 private:
  const Index& index_;
  int k_;
  const QueryParams* params_;
};

}  // namespace

std::unique_ptr<StreamSearch> Index::open_stream(int k, const QueryParams* params, const StreamOptions& options) const {
  if (size() <= 0) throw SearchError(spec() + ": open_stream() called before build()");
  if (k <= 0) throw SearchError(spec() + ": stream k must be at least 1, got " + std::to_string(k));
  if (k > size())
    throw SearchError(spec() + ": stream k = " + std::to_string(k) + " exceeds the " + std::to_string(size()) +
                      " points of the base; a stream answers exactly k neighbours");
  if (!(options.margin_steps > 0.0) || !std::isfinite(options.margin_steps))
    throw SearchError(spec() + ": stream margin_steps must be a finite number > 0");
  return make_stream(k, params, options);
}

std::unique_ptr<StreamSearch> Index::make_stream(int k, const QueryParams* params, const StreamOptions&) const {
  return std::make_unique<ColdStream>(*this, k, params);
}

namespace detail {
namespace {

// Relative safety factor of the exactness proof (r + s <= R): the candidate set, the distances and
// the step are all computed in float; 1e-3 is far above their rounding and costs almost nothing.
constexpr float kProofSlack = 1.0f + 1e-3f;
// Candidate sets are used while the mean step is at most this fraction of the k-th distance: above it
// their gathers cost more than they save (measured on real pose streams, docs/streams.md).
constexpr double kSetStepRatio = 0.25;
// How far ahead of the query (in margins, along its last step) a new candidate set is centred.
constexpr float kLead = 0.75f;
// Weight of the newest step in the running mean: a stream's speed changes within a clip.
constexpr double kStepEma = 0.1;

class TreeStream final : public StreamSearch {
 public:
  TreeStream(const Index& index, const StreamTree& tree, int k, const QueryParams* params, const StreamOptions& o)
      : index_(index), tree_(tree), proj_(tree.stream_projection()), store_(tree.stream_store()),
        base_(tree.stream_base()), k_(k), params_(params), opts_(o), p_(proj_.p), top_(k),
        qr_(static_cast<std::size_t>(p_)), cr_(static_cast<std::size_t>(p_)), prev_(static_cast<std::size_t>(k)),
        prev_q_(static_cast<std::size_t>(base_.cols)), centre_(static_cast<std::size_t>(base_.cols)),
        mark_(static_cast<std::size_t>(base_.rows), 0) {}

  void reset() override {
    unmark_seeds();
    have_prev_ = false;
    have_set_ = false;
    step_mean_ = 0.0;
    steps_ = 0;
  }

  void next(const float* q, std::int64_t* ids, float* dists, SearchStats* stats) override {
    SearchStats local;
    try {
      validate_queries({q, 1, base_.cols}, base_.rows, base_.cols, k_, ids, dists, index_.spec() + " stream");
      answer(q, ids, dists, local);
    } catch (...) {
      reset();  // a failed query leaves no half-updated state: the next one starts cold
      throw;
    }
    if (stats) *stats += local;
  }

 private:
  void answer(const float* q, std::int64_t* ids, float* dists, SearchStats& st) {
    const simd::Kernels& kern = simd::kernels();
    const std::int64_t d = base_.cols;
    if (!opts_.warm || !have_prev_) {
      index_.search({q, 1, d}, k_, ids, dists, params_, &st);
      remember(q, ids, dists);
      have_set_ = false;
      return;
    }
    // Running mean of the step length (metres), which sets the margin of the next gather.
    const double step = std::sqrt(static_cast<double>(kern.l2sq(q, prev_q_.data(), d)));
    ++steps_;
    path_ += step * (1.0 + 1e-5);  // rounded up: the skip bound in scan_set must never be too high
    step_mean_ += (step - step_mean_) * std::max(kStepEma, 1.0 / static_cast<double>(steps_));
    proj_.apply(q, qr_.data());

    seed(q, st);
    if (have_set_) {
      const float s = std::sqrt(kern.l2sq(q, centre_.data(), d));
      scan_set(q, st);
      if (top_.full() && (std::sqrt(top_.worst()) + s) * kProofSlack <= radius_) {
        ++st.warm_queries;
        finish(q, ids, dists);
        return;
      }
      have_set_ = false;
      seed(q, st);  // the failed scan's candidates may reappear in a new set: start from the seeds again
    }
    // A new candidate set pays only while steps are small beside the k-th distance (its gather walks
    // the tree at that distance plus the margin); otherwise the seeded walk is the better warm start.
    if (!opts_.candidate_set || step_mean_ > kSetStepRatio * prev_kth_) {
      bounded_walk(q, ids, dists, st);
      return;
    }
    // Gather a new set around q: R covers the seeds' k-th distance (>= the true one) plus the margin.
    const float r_up = std::sqrt(top_.worst());
    // The centre leads q along its last step by kLead of the margin: a stream moving on keeps passing
    // near the centre, so the set proves about 1 + kLead times as many queries as one centred on q
    // (for the same radius). q itself is covered: the radius includes |q - centre|.
    const float margin = static_cast<float>(opts_.margin_steps * step_mean_);
    const float last = std::sqrt(kern.l2sq(q, prev_q_.data(), d));
    const float lead = last > 0.f ? kLead * margin / last : 0.f;
    for (std::int64_t j = 0; j < d; ++j) centre_[static_cast<std::size_t>(j)] = q[j] + lead * (q[j] - prev_q_[static_cast<std::size_t>(j)]);
    const float off = std::sqrt(kern.l2sq(q, centre_.data(), d));
    radius_ = r_up * kProofSlack * kProofSlack + off * kProofSlack + (1.f - kLead) * margin;
    gather(st);
    scan_set(q, st);
    if (!(top_.full() && (std::sqrt(top_.worst()) + off) * kProofSlack <= radius_)) {
      // Cannot happen (the set holds every seed-beating point by construction) unless rounding is
      // far worse than assumed; answer cold rather than risk a wrong answer.
      unmark_seeds();
      have_set_ = false;
      index_.search({q, 1, d}, k_, ids, dists, params_, &st);
      remember(q, ids, dists);
      return;
    }
    finish(q, ids, dists);
  }

  // The tree's own search, pruned from the start at the current k-th best (seeds, and whatever the set
  // scan found): k placeholders (that bound, ids above every real id) stand in for them.
  void bounded_walk(const float* q, std::int64_t* ids, float* dists, SearchStats& st) {
    const float bound = top_.worst();
    unmark_seeds();
    top_.clear();
    for (int i = 0; i < k_; ++i) top_.push(bound, std::numeric_limits<std::int64_t>::max() - i);
    tree_.stream_search_bounded(q, qr_.data(), top_, st);
    top_.write(ids, dists);
    // Every placeholder is displaced by construction (the k seeds are at or under the bound); if one
    // were left, answer cold rather than return it.
    if (std::any_of(ids, ids + k_, [&](std::int64_t id) { return id < 0 || id >= base_.rows; }))
      index_.search({q, 1, base_.cols}, k_, ids, dists, params_, &st);
    remember(q, ids, dists);
  }

  // Seeds: previous answer and each id's successor row, measured exactly and marked (so the set scan
  // skips them: TopK must not see an id twice).
  void seed(const float* q, SearchStats& st) {
    unmark_seeds();
    top_.clear();
    const simd::Kernels& kern = simd::kernels();
    auto add = [&](std::int64_t id) {
      if (id < 0 || id >= base_.rows || mark_[static_cast<std::size_t>(id)]) return;
      mark_[static_cast<std::size_t>(id)] = 1;
      seeds_.push_back(id);
      top_.push(kern.l2sq(q, base_.row(id), base_.cols), id);
      ++st.dist_evals;
    };
    for (std::int64_t id : prev_) add(id);
    for (std::int64_t id : prev_) add(id + 1);
  }

  void unmark_seeds() {
    for (std::int64_t id : seeds_) mark_[static_cast<std::size_t>(id)] = 0;
    seeds_.clear();
  }

  // Every point of the tree's leaves within radius_ of q (partial distance over the projection, a
  // lower bound of the true one) goes into the set, in SoA blocks like the tree's store.
  void gather(SearchStats& st) {
    proj_.apply(centre_.data(), cr_.data());
    set_values_.clear();
    set_ids_.clear();
    set_key_.clear();
    set_size_ = 0;
    const float r2 = radius_ * radius_ * kPruneSlack;
    alignas(64) float part[kLanes];
    const simd::Kernels& kern = simd::kernels();
    tree_.stream_leaves_within(cr_.data(), r2, [&](std::int64_t start, std::int64_t count) {
      const std::int64_t end = start + count;
      for (std::int64_t b = start / kLanes; b * kLanes < end; ++b) {
        const float* block = store_.values.data() + b * p_ * kLanes;
        kern.partial16(block, p_, cr_.data(), part);
        const int l0 = static_cast<int>(std::max<std::int64_t>(start - b * kLanes, 0));
        const int l1 = static_cast<int>(std::min<std::int64_t>(end - b * kLanes, kLanes));
        for (int l = l0; l < l1; ++l)
          if (part[l] <= r2) append(block, l, store_.ids[static_cast<std::size_t>(b * kLanes + l)]);
      }
    }, st);
    have_set_ = true;
  }

  void append(const float* block, int lane, std::int32_t id) {
    const std::int64_t s = set_size_++;
    if (s % kLanes == 0) {
      set_values_.resize(set_values_.size() + static_cast<std::size_t>(p_ * kLanes), BlockStore::kPad);
      set_ids_.resize(set_ids_.size() + kLanes, -1);
      set_key_.resize(set_key_.size() + kLanes, -std::numeric_limits<double>::infinity());
    }
    const std::int64_t b = s / kLanes, l = s % kLanes;
    for (int j = 0; j < p_; ++j)
      set_values_[static_cast<std::size_t>((b * p_ + j) * kLanes + l)] = block[j * kLanes + lane];
    set_ids_[static_cast<std::size_t>(s)] = id;
  }

  // The set against the current top (seeded): partial distances filter, exact ones decide.
  void scan_set(const float* q, SearchStats& st) {
    alignas(64) float part[kLanes];
    const simd::Kernels& kern = simd::kernels();
    const std::int64_t blocks = (set_size_ + kLanes - 1) / kLanes;
    for (std::int64_t b = 0; b < blocks; ++b) {
      kern.partial16(set_values_.data() + b * p_ * kLanes, p_, qr_.data(), part);
      const std::int32_t* bid = set_ids_.data() + b * kLanes;
      int pass[kLanes];
      int np = 0;
      const float bound = top_.worst() * kPruneSlack;
      // A member measured at an earlier query (distance d_s, path length P_s) is at least
      // d_s - (P - P_s) from q: skip it, without touching its base row, when that beats nothing.
      const double known_bound = static_cast<double>(std::sqrt(top_.worst())) * kProofSlack + 1e-6;
      const double* key = set_key_.data() + b * kLanes;
      for (int l = 0; l < kLanes; ++l)
        if (part[l] <= bound && bid[l] >= 0 && !mark_[static_cast<std::size_t>(bid[l])] &&
            !(key[l] - path_ > known_bound)) {
          pass[np++] = l;
          prefetch_row(base_.row(bid[l]), base_.cols);
        }
      for (int i = 0; i < np; ++i) {
        const int l = pass[i];
        if (part[l] > top_.worst() * kPruneSlack) continue;
        const float d2 = kern.l2sq(q, base_.row(bid[l]), base_.cols);
        set_key_[static_cast<std::size_t>(b * kLanes + l)] = static_cast<double>(std::sqrt(d2)) + path_;
        top_.push(d2, bid[l]);
        ++st.dist_evals;
      }
    }
    st.candidates += static_cast<std::uint64_t>(set_size_);
  }

  void finish(const float* q, std::int64_t* ids, float* dists) {
    unmark_seeds();
    top_.write(ids, dists);
    remember(q, ids, dists);
  }

  void remember(const float* q, const std::int64_t* ids, const float* dists) {
    std::copy(ids, ids + k_, prev_.begin());
    prev_kth_ = dists[k_ - 1];
    std::copy(q, q + base_.cols, prev_q_.begin());
    have_prev_ = true;
  }

  const Index& index_;
  const StreamTree& tree_;
  const Projection& proj_;
  const BlockStore& store_;
  MatrixView base_;
  int k_;
  const QueryParams* params_;
  StreamOptions opts_;
  int p_;
  TopK top_;
  std::vector<float> qr_, cr_;  // projected query; projected centre of the candidate set
  std::vector<std::int64_t> prev_;
  std::vector<float> prev_q_, centre_;
  std::vector<char> mark_;  // per base row: 1 while it is a seed of the current query
  std::vector<std::int64_t> seeds_;
  std::vector<float> set_values_;  // candidate set, SoA blocks of kLanes (BlockStore layout)
  std::vector<std::int32_t> set_ids_;
  std::vector<double> set_key_;  // per member: last exact distance + path length then (-inf: never measured)
  double path_ = 0.0;            // length of the stream's path so far (sum of steps, metres)
  std::int64_t set_size_ = 0;
  float radius_ = 0.f;  // every base point within radius_ of centre_ is in the set
  bool have_prev_ = false, have_set_ = false;
  double step_mean_ = 0.0;  // running mean step length (exponential once past 1/kStepEma steps)
  std::int64_t steps_ = 0;
  double prev_kth_ = 0.0;   // k-th distance of the previous answer
};

}  // namespace

std::unique_ptr<StreamSearch> make_tree_stream(const Index& index, const StreamTree& tree, int k,
                                               const QueryParams* params, const StreamOptions& options) {
  return std::make_unique<TreeStream>(index, tree, k, params, options);
}

}  // namespace detail
}  // namespace posebench::search
