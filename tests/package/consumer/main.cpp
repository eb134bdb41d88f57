// Links posebench::search from an install tree with no whole-archive flag and checks that every method
// registered itself (a dropped archive member would drop its method), that a search answers exactly,
// and that a warm stream answers as search() does. Includes every installed header, as a user may, so
// each resolves in the installed layout. Prints the answers' digest: run.cmake compares the runs under
// each POSEBENCH_SIMD path.
#include <posebench/index.h>
#include <posebench/recall.h>
#include <posebench/registry.h>
#include <posebench/saved.h>
#include <posebench/version.h>

#include <cstdint>
#include <cstdio>
#include <random>
#include <vector>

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
  // A walk through the base (small steps from row to row), answered by kdtree's warm stream: the code
  // the package once failed to build at plain x86-64 (its inner loops now pick AVX2 or scalar at run time).
  auto tree = make_index("kdtree");
  tree->build(bv);
  auto stream = tree->open_stream(k);
  std::vector<float> q(d);
  std::uint64_t digest = 1469598103934665603ull;
  int streamed = 0;
  for (std::int64_t i = 0; i + 1 < 200; ++i) {
    for (std::int64_t j = 0; j < d; ++j) q[j] = 0.9f * base[i * d + j] + 0.1f * base[(i + 1) * d + j];
    stream->next(q.data(), got.data(), got_d.data());
    brute->search({q.data(), 1, d}, k, want.data(), want_d.data());
    for (int j = 0; j < k; ++j) {
      if (got[j] != want[j] || got_d[j] != want_d[j]) {
        std::fprintf(stderr, "consumer: stream query %lld differs from brute force\n", static_cast<long long>(i));
        return 1;
      }
      digest = (digest ^ static_cast<std::uint64_t>(got[j])) * 1099511628211ull;
    }
    ++streamed;
  }
  std::printf("consumer: posebench %s, %d methods registered, %d exact specs equal brute force, %d stream queries\n",
              posebench::version_string, methods, checked, streamed);
  std::printf("digest %016llx\n", static_cast<unsigned long long>(digest));
  // kdtree, bbd, brute, lsh, ivf and the composites: far more than the one file main() references.
  if (methods < 7 || checked < 5) {
    std::fprintf(stderr, "consumer: too few methods registered (%d) or checked (%d)\n", methods, checked);
    return 1;
  }
  return 0;
}
