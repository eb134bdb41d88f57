// Links posebench::search from an install tree with no whole-archive flag and checks that every method
// registered itself (a dropped object file would drop its method) and that a search answers exactly.
#include <cstdio>
#include <random>
#include <vector>

#include "search/registry.h"

int main() {
  using namespace posebench::search;
  const std::int64_t n = 2000, d = 48, m = 20;
  const int k = 10;
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::vector<float> base(n * d), queries(m * d);
  for (float& v : base) v = u(rng);
  for (float& v : queries) v = u(rng);
  const MatrixView bv{base.data(), n, d}, qv{queries.data(), m, d};

  auto brute = make_index("brute");
  brute->build(bv);
  std::vector<std::int64_t> want(m * k), got(m * k);
  std::vector<float> want_d(m * k), got_d(m * k);
  brute->search(qv, k, want.data(), want_d.data());

  int methods = 0, checked = 0;
  for (const MethodInfo& info : registered_methods()) {
    ++methods;
    for (const std::string& spec : info.traits.examples) {
      if (!is_exact(spec)) continue;
      const ParsedSpec parsed = parse_spec(spec);
      auto index = make_index(spec);
      const auto params = index->make_query_params(parsed.query);
      index->build(bv);
      index->search(qv, k, got.data(), got_d.data(), params.get());
      if (got != want || got_d != want_d) {
        std::fprintf(stderr, "consumer: %s differs from brute force\n", spec.c_str());
        return 1;
      }
      ++checked;
    }
  }
  std::printf("consumer: %d methods registered, %d exact specs equal brute force\n", methods, checked);
  // kdtree, bbd, brute, lsh, ivf and the composites: far more than the one file main() references.
  if (methods < 7 || checked < 5) {
    std::fprintf(stderr, "consumer: too few methods registered (%d) or checked (%d)\n", methods, checked);
    return 1;
  }
  return 0;
}
