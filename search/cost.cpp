// CostTrace's line count and CostOracle (search/cost.h); the oracle's walk is kdtree.cpp's.
#include "search/cost.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "search/registry.h"

namespace posebench::search {

CostTrace::CostTrace(MatrixView base) {
  if (base.data == nullptr || base.rows <= 0 || base.cols <= 0) return;
  const auto lo = reinterpret_cast<std::uintptr_t>(base.data);
  const auto bytes = static_cast<std::uintptr_t>(base.rows) * static_cast<std::uintptr_t>(base.cols) * sizeof(float);
  base_first_ = lo / kCacheLineBytes;
  base_last_ = (lo + bytes - 1) / kCacheLineBytes;
}

CostTrace::Lines CostTrace::distinct() {
  std::sort(spans_.begin(), spans_.end());
  Lines out;
  // Lines [a, b] split into the part inside the base's lines and the rest.
  auto add = [&](std::uintptr_t a, std::uintptr_t b) {
    const std::uint64_t all = b - a + 1;
    const std::uintptr_t lo = std::max(a, base_first_), hi = std::min(b, base_last_);
    const std::uint64_t in_base = lo <= hi ? hi - lo + 1 : 0;
    out.base += in_base;
    out.index += all - in_base;
  };
  bool open = false;
  std::uintptr_t a = 0, b = 0;
  for (const auto& [first, last] : spans_) {
    if (open && first <= b + 1) {
      b = std::max(b, last);
      continue;
    }
    if (open) add(a, b);
    a = first;
    b = last;
    open = true;
  }
  if (open) add(a, b);
  return out;
}

CostOracle::CostOracle(MatrixView base) : tree_(make_index("kdtree")) { tree_->build(base); }
CostOracle::~CostOracle() = default;

void CostOracle::count(const float* q, float kth_dist, SearchStats& st) const {
  if (std::isnan(kth_dist) || kth_dist < 0.f)
    throw SearchError("cost oracle: the k-th distance must be a number >= 0, got " + std::to_string(kth_dist));
  detail::kdtree_oracle(*tree_, q, kth_dist, st);
}

}  // namespace posebench::search
