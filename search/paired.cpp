// paired: the composite of composite.h over groups of joints - explicit ("0+5;1+7;...") or automatic
// (auto:G, groups of G least-correlated joints). Group size is the accuracy/speed knob between
// `decoupled` (G = 1) and the plain sub-index (one group of every joint, which answers exactly as the
// sub-index alone when kj >= k).
#include "search/common.h"
#include "search/composite.h"
#include "search/registry.h"

namespace posebench::search {

POSEBENCH_REGISTER_INDEX(MethodInfo{
    "paired", "posebench",
    "joint-group composite: one index per group of joints (auto: least-correlated joints together), union, re-rank",
    {ParamInfo{"groups", "auto:2", ParamInfo::Kind::Build,
               "auto:G (greedy groups of G least-correlated joints) or explicit joint lists '0+5;1+7;...'"},
     ParamInfo{"sub", "kdtree", ParamInfo::Kind::Build, "sub-index spec per group, e.g. kdtree(leaf=8), brute"},
     ParamInfo{"joints", "auto", ParamInfo::Kind::Build,
               "joints J in the layout d = blocks x J x 3 (auto: 16 if d is a multiple of 48, else d/3)"},
     ParamInfo{"kj", param_text(detail::CompositeQueryParams{}.kj), ParamInfo::Kind::Query, "candidates taken from each group's index"},
     ParamInfo{"combine", "rerank", ParamInfo::Kind::Query,
               "rerank: exact full-pose distance of the union; vote: Borda count over the groups' lists"},
     detail::threads_param(detail::CompositeQueryParams{}.threads)},
    [](const ParamMap& p) -> std::unique_ptr<Index> {
      return std::make_unique<detail::GroupComposite>("paired", param_string(p, "groups"), param_string(p, "joints"),
                                                      param_string(p, "sub"));
    },
    MethodTraits::approximate({"paired", "paired(groups=auto:3,sub=bbd(leaf=8),kj=8)",
                               "paired(groups=0+1+2+3+4+5+6+7+8+9+10+11+12+13+14+15,sub=kdtree)"})
        .combine_timed_as({"paired"})
        .can_be_saved()});

}  // namespace posebench::search
