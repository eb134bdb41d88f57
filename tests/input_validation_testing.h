// Checks shared by tests/test_search_input.cpp (our methods) and tests/test_peers_input.cpp (the peer
// adapters): values whose squared distances would overflow float are rejected at build() and search()
// with an error naming the matrix, row, column and value, and values just inside the limit still give
// real neighbours (never the -1 / +inf padding a base with rows must not produce).
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "search/common.h"
#include "search/registry.h"
#include "tests/search_testing.h"

namespace posebench::search::testing {

/// Registered method names of `library` ("posebench" for ours), or of every other library if `other`.
inline std::vector<std::string> methods_of(const std::string& library, bool other = false) {
  std::vector<std::string> out;
  for (const auto& m : registered_methods())
    if ((m.library == library) != other) out.push_back(m.name);
  return out;
}

/// A base of pose-like width (d = 48, what the composites' default joint layout expects), with enough
/// rows for every peer's build (faiss-ivf: one per list, flann-auto: 100).
inline Matrix validation_base(float scale = 1.f) { return random_matrix(300, 48, 3, scale); }

inline std::string message_of_build(const std::string& spec, const Matrix& base) {
  auto index = make_index(spec);
  try {
    index->build(base.view());
  } catch (const SearchError& e) {
    return e.what();
  }
  return "(accepted)";
}

inline void expect_huge_base_rejected(const std::string& spec) {
  Matrix base = validation_base();
  base.values[5 * 48 + 7] = 1e30f;
  const std::string m = message_of_build(spec, base);
  EXPECT_NE(m.find("base row 5, column 7 is 1e+30"), std::string::npos) << spec << ": " << m;
  EXPECT_NE(m.find("overflow"), std::string::npos) << spec << ": " << m;
  base.values[5 * 48 + 7] = -3e20f;  // negative values count by magnitude
  EXPECT_NE(message_of_build(spec, base).find("base row 5, column 7 is -3e+20"), std::string::npos) << spec;
}

inline void expect_huge_query_rejected(const std::string& spec) {
  const Matrix base = validation_base();
  auto index = make_index(spec);
  index->build(base.view());
  Matrix q = random_matrix(3, 48, 4);
  q.values[1 * 48 + 3] = 1e30f;
  std::vector<std::int64_t> ids(3 * 4);
  std::vector<float> dists(3 * 4);
  try {
    index->search(q.view(), 4, ids.data(), dists.data());
    ADD_FAILURE() << spec << ": a query value of 1e30 was accepted (ids[4] = " << ids[4] << ")";
  } catch (const SearchError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("query 1, column 3 is 1e+30"), std::string::npos) << spec << ": " << m;
  }
}

/// Values a little inside the limit for d = 48 (see detail::max_abs_value) must still be searched.
inline void expect_large_values_searched(const std::string& spec) {
  const float scale = static_cast<float>(detail::max_abs_value(48) / 8);  // Gaussian: |x| < 8 sigma
  const Matrix base = validation_base(scale);
  // A bucket width (lsh's w, in feature units) is scaled with the data, so buckets hold neighbours.
  std::string full = spec;
  for (const auto& p : method_info(spec).params)
    if (p.name == "w") {
      char w[64];
      std::snprintf(w, sizeof w, "(w=%g)", 1000.0 * scale);
      full = spec + w;
    }
  auto index = make_index(full);
  index->build(base.view());
  const Matrix q = random_matrix(5, 48, 5, scale);
  const Result r = run(*index, q, 3);
  for (std::size_t i = 0; i < r.ids.size(); ++i) {
    EXPECT_GE(r.ids[i], 0) << full << " slot " << i;
    EXPECT_TRUE(std::isfinite(r.dists[i])) << full << " slot " << i << ": " << r.dists[i];
  }
}

}  // namespace posebench::search::testing
