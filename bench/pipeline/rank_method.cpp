#include "bench/pipeline/rank_method.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <regex>
#include <utility>

namespace posebench::pipeline {

bool is_rank_spec(const std::string& spec) { return spec.rfind("rank(", 0) == 0 || spec == "rank"; }

int parse_rank_spec(const std::string& spec) {
  static const std::regex re(R"(rank\(r=([0-9]{1,6})\))");
  std::smatch m;
  if (!std::regex_match(spec, m, re) || std::stoi(m[1].str()) < 1)
    throw search::SearchError("rank method: bad spec '" + spec + "' (expected rank(r=R) with an integer R >= 1)");
  return std::stoi(m[1].str());
}

bool is_ratio_spec(const std::string& spec) { return spec.rfind("ratio(", 0) == 0 || spec == "ratio"; }

double parse_ratio_spec(const std::string& spec) {
  static const std::regex re(R"(ratio\(eps=([0-9]+(\.[0-9]+)?)\))");
  std::smatch m;
  if (!std::regex_match(spec, m, re) || std::stod(m[1].str()) > 100)
    throw search::SearchError("ratio method: bad spec '" + spec + "' (expected ratio(eps=E) with a number 0 <= E <= 100)");
  return std::stod(m[1].str());
}

std::unique_ptr<RankIndex> RankIndex::ratio(double eps, std::vector<int> row_clip, std::vector<double> row_time_s,
                                            double min_gap_s) {
  if (!std::isfinite(eps) || eps < 0) throw search::SearchError("ratio method: eps must be finite and >= 0");
  auto ix = std::make_unique<RankIndex>(1, std::move(row_clip), std::move(row_time_s), min_gap_s);
  ix->eps_ = eps;
  return ix;
}

RankIndex::RankIndex(int r, std::vector<int> row_clip, std::vector<double> row_time_s, double min_gap_s)
    : r_(r), clip_(std::move(row_clip)), time_(std::move(row_time_s)), gap_(min_gap_s) {
  if (r_ < 1) throw search::SearchError("rank method: r must be >= 1 (got " + std::to_string(r_) + ")");
  if (clip_.size() != time_.size())
    throw search::SearchError("rank method: " + std::to_string(clip_.size()) + " clip ids but " +
                              std::to_string(time_.size()) + " row times");
}

std::string RankIndex::spec() const {
  if (eps_ >= 0) {
    char buf[48];
    std::snprintf(buf, sizeof buf, "ratio(eps=%g)", eps_);
    return buf;
  }
  return "rank(r=" + std::to_string(r_) + ")";
}

// The answer's row from squared distances `dist` (kNoId when there is none); `order` is scratch.
std::int64_t RankIndex::answer(const std::vector<double>& dist, std::vector<std::int64_t>& order) const {
  const std::int64_t n = static_cast<std::int64_t>(dist.size());
  if (eps_ >= 0) {
    std::int64_t best = 0;
    for (std::int64_t i = 1; i < n; ++i)
      if (dist[static_cast<std::size_t>(i)] < dist[static_cast<std::size_t>(best)]) best = i;
    const auto b = static_cast<std::size_t>(best);
    const double bound = (1 + eps_) * (1 + eps_) * dist[b];
    std::int64_t worst = best;
    double worst_d = -1;
    for (std::int64_t i = 0; i < n; ++i) {
      const auto u = static_cast<std::size_t>(i);
      if (dist[u] > bound || (clip_[u] == clip_[b] && std::abs(time_[u] - time_[b]) < gap_)) continue;
      if (dist[u] > worst_d) worst = i, worst_d = dist[u];
    }
    return worst;
  }
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](std::int64_t a, std::int64_t b) {
    return dist[static_cast<std::size_t>(a)] != dist[static_cast<std::size_t>(b)]
               ? dist[static_cast<std::size_t>(a)] < dist[static_cast<std::size_t>(b)]
               : a < b;
  });
  std::vector<std::int64_t> kept;
  for (std::int64_t i : order) {
    const auto u = static_cast<std::size_t>(i);
    bool distinct = true;
    for (std::int64_t kk : kept) {
      const auto v = static_cast<std::size_t>(kk);
      if (clip_[v] == clip_[u] && std::abs(time_[v] - time_[u]) < gap_) { distinct = false; break; }
    }
    if (!distinct) continue;
    kept.push_back(i);
    if (static_cast<int>(kept.size()) == r_) return i;
  }
  return search::kNoId;
}

void RankIndex::build(search::MatrixView base) {
  if (base.rows <= 0 || base.cols <= 0 || base.data == nullptr) throw search::SearchError("rank method: empty base");
  if (static_cast<std::size_t>(base.rows) != clip_.size())
    throw search::SearchError("rank method: base has " + std::to_string(base.rows) + " rows, row info has " +
                              std::to_string(clip_.size()));
  for (std::int64_t i = 0; i < base.rows * base.cols; ++i)
    if (!std::isfinite(base.data[i]))
      throw search::SearchError("rank method: non-finite value in base row " + std::to_string(i / base.cols));
  base_ = base;
}

void RankIndex::search(search::MatrixView queries, int k, std::int64_t* ids, float* dists,
                       const search::QueryParams*, search::SearchStats* stats) const {
  if (base_.data == nullptr) throw search::SearchError("rank method: search before build");
  if (k != 1) throw search::SearchError("rank method: k must be 1 (got " + std::to_string(k) + ")");
  if (queries.cols != base_.cols)
    throw search::SearchError("rank method: query dim " + std::to_string(queries.cols) + " != base dim " +
                              std::to_string(base_.cols));
  const std::int64_t n = base_.rows, d = base_.cols;
  std::vector<double> dist(static_cast<std::size_t>(n));
  std::vector<std::int64_t> order(static_cast<std::size_t>(n));
  for (std::int64_t q = 0; q < queries.rows; ++q) {
    const float* x = queries.row(q);
    for (std::int64_t c = 0; c < d; ++c)
      if (!std::isfinite(x[c])) throw search::SearchError("rank method: non-finite value in query " + std::to_string(q));
    for (std::int64_t i = 0; i < n; ++i) {
      const float* p = base_.row(i);
      double s = 0;
      for (std::int64_t c = 0; c < d; ++c) {
        const double e = static_cast<double>(p[c]) - x[c];
        s += e * e;
      }
      dist[static_cast<std::size_t>(i)] = s;
    }
    if (stats) stats->dist_evals += static_cast<std::uint64_t>(n);
    const std::int64_t id = answer(dist, order);
    if (id != search::kNoId) {
      ids[q] = id;
      dists[q] = static_cast<float>(std::sqrt(dist[static_cast<std::size_t>(id)]));
    } else {
      ids[q] = search::kNoId;
      dists[q] = search::kNoDistance;
    }
  }
}

std::size_t RankIndex::memory_bytes() const {
  return clip_.capacity() * sizeof(int) + time_.capacity() * sizeof(double);
}

}  // namespace posebench::pipeline
