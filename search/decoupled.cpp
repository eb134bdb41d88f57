// decoupled: the seed's per-joint search - one 3-D index per joint position (3 columns per block, see
// composite.h), kj candidates from each, a separately timed combine (exact full-pose re-rank by
// default, or Borda voting). It is `paired` with groups of one joint; all machinery is in composite.h.
#include "search/common.h"
#include "search/composite.h"
#include "search/registry.h"

namespace posebench::search {

POSEBENCH_REGISTER_INDEX(MethodInfo{
    "decoupled", "posebench",
    "per-joint composite: one small index per joint, kj candidates each, union, exact re-rank or vote",
    {ParamInfo{"sub", "kdtree", ParamInfo::Kind::Build, "sub-index spec per joint, e.g. kdtree(leaf=8), brute"},
     ParamInfo{"joints", "auto", ParamInfo::Kind::Build,
               "joints J in the layout d = blocks x J x 3 (auto: 16 if d is a multiple of 48, else d/3)"},
     ParamInfo{"kj", param_text(detail::CompositeQueryParams{}.kj), ParamInfo::Kind::Query, "candidates taken from each joint's index"},
     ParamInfo{"combine", "rerank", ParamInfo::Kind::Query,
               "rerank: exact full-pose distance of the union; vote: Borda count over the joints' lists"},
     detail::threads_param(detail::CompositeQueryParams{}.threads)},
    [](const ParamMap& p) -> std::unique_ptr<Index> {
      return std::make_unique<detail::GroupComposite>("decoupled", "", param_string(p, "joints"),
                                                      param_string(p, "sub"));
    },
    MethodTraits::approximate({"decoupled", "decoupled(combine=vote)", "decoupled(sub=lsh(tables=2,bits=6))"})
        .combine_timed_as({"decoupled", "decoupled(combine=vote)"})
        .can_be_saved()});

}  // namespace posebench::search
