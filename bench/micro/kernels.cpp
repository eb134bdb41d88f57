// Micro-benchmarks of the inner loops, on real pose rows (bench/micro/pose_data.h):
//   BM_Distance/kernel:0|1   squared distance of one heldout query to every base row: 0 = scalar loop
//                            (auto-vectorisation disabled), 1 = the search core's kernel on the active
//                            SIMD path (search/simd.h; POSEBENCH_SIMD picks it). Counter dist_evals/s.
//   BM_DistancePath/path:0|1|2   the same scan with each path's kernel: 0 = scalar, 1 = avx2, 2 = avx512
//                            (a path this CPU lacks is skipped, naming it).
//   BM_LshHash/tables:T/bits:M   p-stable LSH hashing of one query: T*M projections a.x + b, floor(/w),
//                            mixed into T bucket keys (what the `lsh` method does per table before probing).
//                            Counter hashes/s (projections per second).
// Output: --benchmark_format=json gives the counters per benchmark; see the README.
#include <benchmark/benchmark.h>

#include <cmath>
#include <string>
#include <vector>

#include "bench/micro/pose_data.h"
#include "search/common.h"
#include "search/random.h"
#include "search/simd.h"

namespace {

using posebench::micro::pose_data;

// The scalar reference: GCC must not vectorise it, or "scalar vs SIMD" would compare two SIMD loops.
__attribute__((optimize("no-tree-vectorize"))) float l2sq_scalar(const float* a, const float* b, std::int64_t d) {
  float r = 0.f;
  for (std::int64_t j = 0; j < d; ++j) {
    const float x = a[j] - b[j];
    r += x * x;
  }
  return r;
}

void BM_Distance(benchmark::State& state) {
  const auto& pd = pose_data();
  if (!pd.db) {
    state.SkipWithError(pd.label.c_str());
    return;
  }
  const bool simd = state.range(0) == 1;
  const auto base = pd.db->view();
  const auto queries = pd.heldout->view();
  std::int64_t q = 0;
  float sink = 0.f;
  for (auto _ : state) {
    const float* x = queries.row(q);
    for (std::int64_t i = 0; i < base.rows; ++i)
      sink += simd ? posebench::search::detail::l2sq(x, base.row(i), base.cols) : l2sq_scalar(x, base.row(i), base.cols);
    benchmark::DoNotOptimize(sink);
    q = (q + 1) % queries.rows;
  }
  state.counters["dist_evals"] =
      benchmark::Counter(static_cast<double>(state.iterations() * base.rows), benchmark::Counter::kIsRate);
  state.counters["n"] = static_cast<double>(base.rows);
  state.counters["d"] = static_cast<double>(base.cols);
  state.SetLabel(pd.label);
}
BENCHMARK(BM_Distance)->ArgName("kernel")->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

void BM_DistancePath(benchmark::State& state) {
  namespace simd = posebench::search::simd;
  const auto level = static_cast<simd::Level>(state.range(0));
  if (!simd::supported(level)) {
    state.SkipWithError((std::string("this CPU cannot run the ") + simd::name(level) + " path").c_str());
    return;
  }
  const auto& pd = pose_data();
  if (!pd.db) {
    state.SkipWithError(pd.label.c_str());
    return;
  }
  const simd::Kernels& kern = simd::kernels_for(level);
  const auto base = pd.db->view();
  const auto queries = pd.heldout->view();
  std::int64_t q = 0;
  float sink = 0.f;
  for (auto _ : state) {
    const float* x = queries.row(q);
    for (std::int64_t i = 0; i < base.rows; ++i) sink += kern.l2sq(x, base.row(i), base.cols);
    benchmark::DoNotOptimize(sink);
    q = (q + 1) % queries.rows;
  }
  state.counters["dist_evals"] =
      benchmark::Counter(static_cast<double>(state.iterations() * base.rows), benchmark::Counter::kIsRate);
  state.SetLabel(std::string(simd::name(level)) + " " + pd.label);
}
BENCHMARK(BM_DistancePath)->ArgName("path")->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond);

void BM_LshHash(benchmark::State& state) {
  const auto& pd = pose_data();
  if (!pd.db) {
    state.SkipWithError(pd.label.c_str());
    return;
  }
  const int tables = static_cast<int>(state.range(0)), bits = static_cast<int>(state.range(1));
  const std::int64_t d = pd.db->dim();
  const float w = 0.5f;  // the `lsh` default bucket width (metres)
  posebench::search::random::Engine rng(1);
  const int H = tables * bits;
  std::vector<float> a(static_cast<std::size_t>(H * d)), b(static_cast<std::size_t>(H));
  for (auto& x : a) x = static_cast<float>(posebench::search::random::normal(rng));
  for (auto& x : b) x = static_cast<float>(posebench::search::random::uniform(rng, 0.0, w));
  const auto queries = pd.heldout->view();
  std::vector<std::uint64_t> keys(static_cast<std::size_t>(tables));
  std::int64_t q = 0;
  for (auto _ : state) {
    const float* x = queries.row(q);
    for (int t = 0; t < tables; ++t) {
      std::uint64_t key = 0;
      for (int m = 0; m < bits; ++m) {
        const int h = t * bits + m;
        const float* ah = a.data() + static_cast<std::int64_t>(h) * d;
        float dot = 0.f;
        for (std::int64_t j = 0; j < d; ++j) dot += ah[j] * x[j];  // vectorised by the compiler
        const auto slot = static_cast<std::int64_t>(std::floor((dot + b[static_cast<std::size_t>(h)]) / w));
        key = key * 0x9E3779B97F4A7C15ull + static_cast<std::uint64_t>(slot);
      }
      keys[static_cast<std::size_t>(t)] = key;
    }
    benchmark::DoNotOptimize(keys.data());
    q = (q + 1) % queries.rows;
  }
  state.counters["hashes"] = benchmark::Counter(static_cast<double>(state.iterations() * H), benchmark::Counter::kIsRate);
  state.SetLabel(pd.label);
}
BENCHMARK(BM_LshHash)->ArgNames({"tables", "bits"})->Args({16, 12})->Args({8, 16})->Args({32, 8})->Unit(benchmark::kNanosecond);

}  // namespace
