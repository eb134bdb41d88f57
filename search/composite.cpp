#include "search/composite.h"

#include "search/saved.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <set>

#include "search/common.h"
#include "search/registry.h"
#include "search/saved.h"

namespace posebench::search::detail {

int resolve_joints(const std::string& joints_text, std::int64_t d, const std::string& method) {
  int J = 0;
  if (joints_text == "auto") {
    if (d % 48 == 0) J = 16;
    else if (d % 3 == 0) J = static_cast<int>(d / 3);
    else
      throw SearchError(method + ": feature dimension " + std::to_string(d) +
                        " is not a multiple of 3, so it cannot be read as joints of 3 columns");
  } else {
    J = param_int({{"joints", joints_text}}, "joints");
    if (J < 1 || d % (3 * static_cast<std::int64_t>(J)) != 0)
      throw SearchError(method + ": joints=" + joints_text + " does not divide the feature dimension " +
                        std::to_string(d) + " into blocks of joints x 3 columns");
  }
  return J;
}

namespace {

std::vector<std::int64_t> columns_of(const std::vector<int>& joints, int J, int B) {
  std::vector<std::int64_t> cols;
  for (int b = 0; b < B; ++b)
    for (int j : joints)
      for (int c = 0; c < 3; ++c) cols.push_back(std::int64_t(b) * 3 * J + 3 * j + c);
  std::sort(cols.begin(), cols.end());
  return cols;
}

std::vector<std::vector<int>> parse_explicit_groups(const std::string& text, int J, const std::string& method) {
  std::vector<std::vector<int>> groups;
  std::set<int> used;
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t end = std::min(text.find(';', start), text.size());
    const std::string part = text.substr(start, end - start);
    std::vector<int> g;
    std::size_t a = 0;
    while (a <= part.size()) {
      const std::size_t b = std::min(part.find('+', a), part.size());
      const std::string tok = part.substr(a, b - a);
      int j = -1;
      try {
        j = param_int({{"joint", tok}}, "joint");
      } catch (const SearchError&) {
        throw SearchError(method + ": group '" + part + "' in groups='" + text + "': '" + tok +
                          "' is not a joint index (expected e.g. 0+5;1+7)");
      }
      if (j < 0 || j >= J)
        throw SearchError(method + ": joint " + std::to_string(j) + " in group '" + part + "' is out of range [0, " +
                          std::to_string(J) + ")");
      if (!used.insert(j).second)
        throw SearchError(method + ": joint " + std::to_string(j) + " appears in more than one group of '" + text + "'");
      g.push_back(j);
      a = b + 1;
    }
    groups.push_back(g);
    start = end + 1;
  }
  return groups;
}

}  // namespace

std::vector<std::vector<int>> auto_groups(MatrixView base, int J, int B, int size) {
  const std::int64_t n = base.rows, d = base.cols;
  std::vector<double> mean(d, 0.0), sd(d, 0.0);
  for (std::int64_t i = 0; i < n; ++i)
    for (std::int64_t c = 0; c < d; ++c) mean[c] += base.row(i)[c];
  for (auto& m : mean) m /= double(n);
  for (std::int64_t i = 0; i < n; ++i)
    for (std::int64_t c = 0; c < d; ++c) sd[c] += (base.row(i)[c] - mean[c]) * (base.row(i)[c] - mean[c]);
  for (auto& s : sd) s = std::sqrt(s / double(n));
  // corr[a][b] = mean over matching columns (block, axis) of |Pearson|; a constant column (the root's
  // aligned x and z) carries no information and counts as uncorrelated.
  std::vector<double> corr(static_cast<std::size_t>(J * J), 0.0);
  for (int a = 0; a < J; ++a)
    for (int b = a + 1; b < J; ++b) {
      double total = 0;
      for (int blk = 0; blk < B; ++blk)
        for (int ax = 0; ax < 3; ++ax) {
          const std::int64_t ca = std::int64_t(blk) * 3 * J + 3 * a + ax, cb = std::int64_t(blk) * 3 * J + 3 * b + ax;
          if (sd[ca] <= 1e-12 || sd[cb] <= 1e-12) continue;
          double cov = 0;
          for (std::int64_t i = 0; i < n; ++i) cov += (base.row(i)[ca] - mean[ca]) * (base.row(i)[cb] - mean[cb]);
          total += std::fabs(cov / double(n) / (sd[ca] * sd[cb]));
        }
      corr[a * J + b] = corr[b * J + a] = total / (3.0 * B);
    }
  std::vector<bool> taken(J, false);
  std::vector<std::vector<int>> groups;
  for (int start = 0; start < J; ++start) {
    if (taken[start]) continue;
    std::vector<int> g{start};
    taken[start] = true;
    while (static_cast<int>(g.size()) < size) {
      int best = -1;
      double best_score = 0;
      for (int u = 0; u < J; ++u) {
        if (taken[u]) continue;
        double worst = 0;  // the candidate's strongest correlation with the group so far
        for (int m : g) worst = std::max(worst, corr[u * J + m]);
        if (best < 0 || worst < best_score) {
          best = u;
          best_score = worst;
        }
      }
      if (best < 0) break;
      taken[best] = true;
      g.push_back(best);
    }
    std::sort(g.begin(), g.end());
    groups.push_back(g);
  }
  return groups;
}

GroupComposite::GroupComposite(std::string method, std::string groups_text, std::string joints_text,
                               std::string sub_spec)
    : method_(std::move(method)),
      groups_text_(std::move(groups_text)),
      joints_text_(std::move(joints_text)),
      sub_spec_(std::move(sub_spec)) {
  // Fail at construction, not build, on a bad sub-index spec or group syntax.
  const ParsedSpec sub = parse_spec(sub_spec_);
  if (sub.method == "decoupled" || sub.method == "paired")
    throw SearchError(method_ + ": sub-index '" + sub_spec_ + "' cannot itself be a composite");
  if (groups_text_.rfind("auto:", 0) == 0) {
    const int g = param_int({{"groups", groups_text_.substr(5)}}, "groups");
    if (g < 1) throw SearchError(method_ + ": auto group size must be >= 1, got '" + groups_text_ + "'");
  } else if (!groups_text_.empty()) {
    parse_explicit_groups(groups_text_, 1 << 20, method_);
  }
  const ParamMap q = query_params_with_defaults(method_, {});
  defaults_.kj = param_int(q, "kj");
  defaults_.combine = param_string(q, "combine") == "vote" ? Combine::Vote : Combine::Rerank;
}

std::string GroupComposite::spec() const {
  std::string s = method_ + "(";
  if (method_ == "paired") s += "groups=" + groups_text_ + ",";
  return s + "joints=" + joints_text_ + ",sub=" + sub_spec_ + ")";
}

void GroupComposite::build(MatrixView base) {
  validate_base(base, method_);
  if (base.rows > std::numeric_limits<std::int32_t>::max())
    throw SearchError(method_ + ": at most 2^31-1 points, got " + std::to_string(base.rows));
  joints_ = resolve_joints(joints_text_, base.cols, method_);
  blocks_ = static_cast<int>(base.cols / (3 * joints_));
  if (groups_text_.empty()) {
    groups_.clear();
    for (int j = 0; j < joints_; ++j) groups_.push_back({j});
  } else if (groups_text_.rfind("auto:", 0) == 0) {
    const int g = param_int({{"groups", groups_text_.substr(5)}}, "groups");
    groups_ = auto_groups(base, joints_, blocks_, std::min(g, joints_));
  } else {
    groups_ = parse_explicit_groups(groups_text_, joints_, method_);
  }
  prepare_groups(base, [&](std::size_t gi, MatrixView view) { subs_[gi].index->build(view); });
}

void GroupComposite::prepare_groups(MatrixView base, const std::function<void(std::size_t, MatrixView)>& ready) {
  base_ = base;
  joints_ = resolve_joints(joints_text_, base.cols, method_);
  blocks_ = static_cast<int>(base.cols / (3 * joints_));
  subs_.clear();
  subs_.resize(groups_.size());
  for (std::size_t gi = 0; gi < groups_.size(); ++gi) {
    Group& g = subs_[gi];
    g.columns = columns_of(groups_[gi], joints_, blocks_);
    const std::int64_t c = static_cast<std::int64_t>(g.columns.size());
    MatrixView view = base;
    if (c != base.cols) {
      g.values.resize(static_cast<std::size_t>(base.rows * c));
      for (std::int64_t i = 0; i < base.rows; ++i)
        for (std::int64_t j = 0; j < c; ++j) g.values[i * c + j] = base.row(i)[g.columns[j]];
      view = MatrixView{g.values.data(), base.rows, c};
    }
    g.index = make_index(sub_spec_);
    ready(gi, view);
  }
}

void GroupComposite::save_state(IndexWriter& out) const {
  out.pod<std::uint64_t>(groups_.size());
  for (const auto& g : groups_) out.vec(g);
  for (const Group& g : subs_) {
    if (g.index->saved_base().data == nullptr)
      throw SearchError(method_ + ": cannot save: its sub-index '" + g.index->spec() + "' has no save/load");
    g.index->save_state(out);
  }
}

void GroupComposite::load_state(IndexReader& in, MatrixView base) {
  int joints = 0;
  try {
    joints = resolve_joints(joints_text_, base.cols, method_);
  } catch (const SearchError& e) {
    in.fail(e.what());
  }
  const auto count = in.pod<std::uint64_t>("composite group count");
  in.check(count >= 1 && count <= std::uint64_t(joints), method_ + ": " + std::to_string(count) + " groups for " +
                                                             std::to_string(joints) + " joints");
  groups_.assign(static_cast<std::size_t>(count), {});
  std::vector<bool> used(static_cast<std::size_t>(joints), false);
  for (auto& g : groups_) {
    g = in.vec<int>("composite group", static_cast<std::uint64_t>(joints));
    in.check(!g.empty(), method_ + ": an empty joint group");
    for (int j : g) {
      in.check(j >= 0 && j < joints && !used[j], method_ + ": joint " + std::to_string(j) + " out of range or repeated");
      used[j] = true;
    }
  }
  prepare_groups(base, [&](std::size_t gi, MatrixView view) { subs_[gi].index->load_state(in, view); });
}

void GroupComposite::search(MatrixView queries, int k, std::int64_t* ids, float* dists, const QueryParams* params,
                            SearchStats* stats) const {
  validate_queries(queries, base_.rows, base_.cols, k, ids, dists, method_);
  const CompositeQueryParams* p = &params_or(params, defaults_, method_);
  const int kj = p->kj;
  const Combine combine = p->combine;
  const std::int64_t n = base_.rows, d = base_.cols;
  for_each_query(queries.rows, p->threads, stats, [&](std::int64_t qi, SearchStats& local) {
    thread_local std::vector<std::uint64_t> seen;  // invariant: all zero between queries
    thread_local std::vector<float> votes;         // invariant: all zero between queries
    if (seen.size() < static_cast<std::size_t>((n + 63) / 64)) seen.assign(static_cast<std::size_t>((n + 63) / 64), 0);
    const float* q = queries.row(qi);
    std::vector<float> sub_q(static_cast<std::size_t>(d));
    std::vector<std::int64_t> sub_ids(static_cast<std::size_t>(kj));
    std::vector<float> sub_d(static_cast<std::size_t>(kj));
    std::vector<std::int32_t> cand;
    cand.reserve(subs_.size() * static_cast<std::size_t>(kj));
    if (combine == Combine::Vote && votes.size() < static_cast<std::size_t>(n)) votes.assign(static_cast<std::size_t>(n), 0.f);
    // Restores the all-zero invariant of the scratch on every exit, exceptions included.
    struct Clear {
      std::vector<std::int32_t>& cand;
      bool vote;
      ~Clear() {
        for (std::int32_t id : cand) {
          seen[id >> 6] = 0;
          if (vote) votes[id] = 0.f;
        }
      }
    } clear{cand, combine == Combine::Vote};
    for (const Group& g : subs_) {
      const std::int64_t c = static_cast<std::int64_t>(g.columns.size());
      for (std::int64_t j = 0; j < c; ++j) sub_q[j] = q[g.columns[j]];
      g.index->search(MatrixView{sub_q.data(), 1, c}, kj, sub_ids.data(), sub_d.data(), nullptr, &local);
      for (int r = 0; r < kj; ++r) {
        const std::int64_t id = sub_ids[r];
        if (id < 0) break;
        if (combine == Combine::Vote) votes[id] += static_cast<float>(kj - r);
        std::uint64_t& w = seen[id >> 6];
        const std::uint64_t bit = 1ull << (id & 63);
        if (!(w & bit)) {
          w |= bit;
          cand.push_back(static_cast<std::int32_t>(id));
        }
      }
    }
    // Combine step, timed apart from the sub-searches.
    const auto t0 = std::chrono::steady_clock::now();
    TopK top(k);
    if (combine == Combine::Rerank) {
      rerank(q, base_, cand.data(), cand.size(), top, local);
    } else {
      // Best k by votes (ties: smaller id), then their exact distances.
      const std::size_t keep = std::min<std::size_t>(static_cast<std::size_t>(k), cand.size());
      std::partial_sort(cand.begin(), cand.begin() + static_cast<std::ptrdiff_t>(keep), cand.end(),
                        [&](std::int32_t a, std::int32_t b) { return votes[a] != votes[b] ? votes[a] > votes[b] : a < b; });
      const simd::Kernels& kern = simd::kernels();
      for (std::size_t i = 0; i < keep; ++i) {
        top.push(kern.l2sq(q, base_.row(cand[i]), d), cand[i]);
        touch(local, base_.row(cand[i]), sizeof(float) * d);
      }
      local.dist_evals += keep;
    }
    top.write(ids + qi * k, dists + qi * k);
    local.candidates += cand.size();
    local.combine_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  });
}

std::unique_ptr<QueryParams> GroupComposite::make_query_params(const ParamMap& given) const {
  const ParamMap p = query_params_with_defaults(method_, given);
  auto out = std::make_unique<CompositeQueryParams>();
  out->kj = param_int(p, "kj");
  if (out->kj < 1 || out->kj > 100000)
    throw SearchError(method_ + ": kj must be in [1, 100000], got " + std::to_string(out->kj));
  const std::string c = param_string(p, "combine");
  if (c != "rerank" && c != "vote") throw SearchError(method_ + ": combine must be 'rerank' or 'vote', got '" + c + "'");
  out->combine = c == "vote" ? Combine::Vote : Combine::Rerank;
  out->threads = parse_threads(p, method_);
  return out;
}

std::size_t GroupComposite::memory_bytes() const {
  std::size_t b = 0;
  for (const Group& g : subs_) b += bytes_of(g.columns) + bytes_of(g.values) + (g.index ? g.index->memory_bytes() : 0);
  return b;
}

}  // namespace posebench::search::detail
