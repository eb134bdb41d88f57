// The per-group composite behind `decoupled` (one group per joint, the seed's per-joint search) and
// `paired` (groups of joints): one sub-index per group over that group's columns, kj candidates from
// each, the union, then a separately timed combine step (SearchStats::combine_seconds):
//   rerank (default): exact full-pose distance of every candidate, the k best returned;
//   vote:             Borda count (a candidate at rank r of a group's list scores kj - r; ties: smaller
//                     id), the k best-voted returned, sorted by their exact full-pose distance.
// Either way every reported distance is the TRUE full-pose distance of the returned id. Fewer than k
// distinct candidates in the union: the tail is padded (-1, +inf).
//
// Feature layout: d = B blocks × J joints × 3 columns, joint j owning columns b*3J + 3j + {0,1,2} of
// every block b (positions, then the optional velocity block, in canonical joint order; see
// datasets_tools/features.h). `joints=auto` reads d = 48·B as J = 16 joints (B = 1 positions only,
// B = 2 with velocities), any other multiple of 3 as J = d/3 single 3-column joints.
// Groups: decoupled = {{0}, {1}, ..., {J-1}}; paired: explicit "0+5;1+7;..." (disjoint joint indices;
// joints left out only count in the full-pose re-rank) or auto:G, greedy groups of G joints that are
// least correlated with each other (mean |Pearson| of matching coordinate columns over the base; the
// seed's tip: joints that move independently make complementary filters). A group's columns are used
// in ascending column order, so a single group holding every joint builds its sub-index over the base
// itself and, with kj >= k, answers exactly like that index alone.
// Memory: each group's n × c column copy (the sub-indexes need contiguous rows) plus the sub-indexes.
// Threads: search is const and reentrant; the dedup/vote scratch is thread_local and left zeroed.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "search/index.h"

namespace posebench::search::detail {

enum class Combine { Rerank, Vote };

struct CompositeQueryParams final : QueryParams {
  int kj = 32;
  Combine combine = Combine::Rerank;
  int threads = 0;  // batch OpenMP threads; 0: OpenMP default
};

class GroupComposite final : public Index {
 public:
  /// method: "decoupled" or "paired" (for messages and defaults); groups_text: "" (one per joint),
  /// "auto:G" or explicit; joints_text: "auto" or J; sub_spec: the sub-index spec, e.g. "kdtree".
  GroupComposite(std::string method, std::string groups_text, std::string joints_text, std::string sub_spec);

  std::string spec() const override;
  void build(MatrixView base) override;
  void search(MatrixView queries, int k, std::int64_t* ids, float* dists, const QueryParams* params,
              SearchStats* stats) const override;
  std::unique_ptr<QueryParams> make_query_params(const ParamMap& params) const override;
  std::size_t memory_bytes() const override;
  std::int64_t size() const override { return base_.rows; }
  std::int64_t dim() const override { return base_.cols; }

  /// The joint groups in use (after build for auto groups).
  const std::vector<std::vector<int>>& groups() const { return groups_; }

  // Saved state (search/saved.h): the groups, then each sub-index's state; the column copies are
  // taken from the base again on load. Saving needs a sub-index method that can be saved.
  MatrixView saved_base() const override { return base_; }
  void save_state(IndexWriter& out) const override;
  void load_state(IndexReader& in, MatrixView base) override;

 private:
  struct Group {
    std::vector<std::int64_t> columns;  // ascending
    std::vector<float> values;          // n × columns.size() copy (empty when the group is the whole base)
    std::unique_ptr<Index> index;
  };
  /// Sets base_, joints_, blocks_ and, from groups_, every group's columns, column copy and (unbuilt)
  /// sub-index, calling ready(group index, view it is built over) as soon as each group is prepared, so a
  /// load that fails on group g has not copied the columns of the groups after it.
  void prepare_groups(MatrixView base, const std::function<void(std::size_t, MatrixView)>& ready);

  std::string method_, groups_text_, joints_text_, sub_spec_;
  CompositeQueryParams defaults_;
  MatrixView base_;
  int joints_ = 0, blocks_ = 0;
  std::vector<std::vector<int>> groups_;
  std::vector<Group> subs_;
};

/// Joint count J for a d-column feature ("auto" or a number); throws SearchError naming the problem.
int resolve_joints(const std::string& joints_text, std::int64_t d, const std::string& method);

/// Greedy least-correlated grouping of J joints into groups of `size` (see above).
std::vector<std::vector<int>> auto_groups(MatrixView base, int joints, int blocks, int size);

}  // namespace posebench::search::detail
