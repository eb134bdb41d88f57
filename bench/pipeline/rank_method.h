// rank(r=R): the ladder of deliberately worse answers for the transitions pipeline. It returns brute
// force's R-th *distinct* nearest frame, where frames of one clip less than `min_gap_s` (0.5 s) apart
// count once: walking brute's order (distance, then row id), a frame is kept only if no kept frame of
// its clip lies within min_gap_s; the R-th kept frame is the answer (rank(r=1) = brute's match).
//
// ratio(eps=E): the worst answer a (1+E)-approximate method may give. The nearest frame's distance d*
// sets the bound; of the frames within (1+E)·d*, those of the nearest frame's clip less than min_gap_s
// from it excluded (as rank does), the farthest is the answer (ties: the lower row id); when none
// qualifies, the nearest frame.
//
// It needs each row's clip and source time, which the search interface does not carry, so it lives in
// the pipeline (built by TransitionRunner::make_method), not in search/ and its registry.
// Shapes: base n × d float32 row-major (kept by pointer: must outlive the index, as search/index.h);
// distances are Euclidean, accumulated in double. Thread safety: search() is const and re-entrant.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "search/index.h"

namespace posebench::pipeline {

/// True for specs of the form "rank(...)" (whether or not they are valid).
bool is_rank_spec(const std::string& spec);
/// R of "rank(r=R)", R an integer >= 1; anything else throws search::SearchError naming the spec.
int parse_rank_spec(const std::string& spec);
/// True for specs of the form "ratio(...)" (whether or not they are valid).
bool is_ratio_spec(const std::string& spec);
/// E of "ratio(eps=E)", E a finite number in [0, 100]; anything else throws search::SearchError.
double parse_ratio_spec(const std::string& spec);
/// Either ladder (rank or ratio): built by TransitionRunner::make_method, not the registry.
inline bool is_ladder_spec(const std::string& spec) { return is_rank_spec(spec) || is_ratio_spec(spec); }

class RankIndex : public search::Index {
 public:
  /// `row_clip[i]`, `row_time_s[i]`: clip id and time (s) of base row i (sizes must equal base.rows).
  RankIndex(int r, std::vector<int> row_clip, std::vector<double> row_time_s, double min_gap_s = 0.5);
  /// The ratio(eps=E) ladder over the same row info.
  static std::unique_ptr<RankIndex> ratio(double eps, std::vector<int> row_clip, std::vector<double> row_time_s, double min_gap_s = 0.5);

  std::string spec() const override;
  void build(search::MatrixView base) override;
  /// k must be 1 (the ladder answers one frame); ids[q] = the R-th distinct neighbour, or kNoId when
  /// fewer than R distinct frames exist.
  void search(search::MatrixView queries, int k, std::int64_t* ids, float* dists,
              const search::QueryParams* params = nullptr, search::SearchStats* stats = nullptr) const override;
  std::size_t memory_bytes() const override;
  std::int64_t size() const override { return base_.rows; }
  std::int64_t dim() const override { return base_.cols; }

 private:
  std::int64_t answer(const std::vector<double>& dist, std::vector<std::int64_t>& order) const;

  int r_;
  double eps_ = -1;  // >= 0: ratio(eps=eps_)
  std::vector<int> clip_;
  std::vector<double> time_;
  double gap_;
  search::MatrixView base_{};
};

}  // namespace posebench::pipeline
