// Micro-benchmarks of single queries through the search registry, on real pose data
// (bench/micro/pose_data.h), one thread (OpenMP set to 1), heldout queries cycled one per iteration.
//   BM_Query/spec:S/k:10     one k-NN query of method spec S: our kd-tree and bbd-tree, LSH, the
//                            decoupled / paired composites, brute force, and the peers side by side.
//                            Counters: recall@k (tie-tolerant, over the whole heldout set, from the
//                            database's exact ground truth), dist_evals and nodes_visited per query (0
//                            where a peer exposes no counter), index_bytes, build_s.
//   BM_Combine/spec:S/k:10   the composites' combine step alone (re-rank or vote of the union of per-joint
//                            candidates), timed by the composite itself (SearchStats::combine_seconds)
//                            and reported as manual time; counter combine_share = combine / whole query.
// Specs are registry strings, so a method appears here as soon as it is registered; a spec whose method
// is not registered skips with a message. Builds happen once per spec, outside the timed loop.
#include <benchmark/benchmark.h>
#include <omp.h>

#include <chrono>
#include <map>
#include <memory>
#include <vector>

#include "bench/micro/pose_data.h"
#include "search/recall.h"
#include "search/registry.h"

namespace {

using posebench::micro::pose_data;
namespace ps = posebench::search;

constexpr int kK = 10;

// The specs come from the registry's traits (MethodTraits::timed, combine_timed), so a registered
// method is timed here without editing this file; a method can opt out (flann-auto's autotuning).

struct Built {
  std::unique_ptr<ps::Index> index;
  std::unique_ptr<ps::QueryParams> params;
  double build_s = 0.0;
  double recall = 0.0;
  std::string error;
};

double recall_at_k(const std::vector<std::int64_t>& ids, const std::vector<float>& dists,
                   const posebench::data::QuerySet& qs, int k) {
  return ps::tie_tolerant_recall(dists.data(), ids.data(), qs.queries.rows, k, qs.gt_dists.data.data(),
                                 static_cast<int>(qs.gt_dists.cols));
}

// One built index per spec (build params part of the spec); query params from the spec too.
Built& built(const std::string& spec) {
  static std::map<std::string, Built> cache;
  auto it = cache.find(spec);
  if (it != cache.end()) return it->second;
  Built& b = cache[spec];
  try {
    const ps::ParsedSpec parsed = ps::parse_spec(spec);
    const auto& pd = pose_data();
    b.index = ps::make_index(spec);
    const auto t0 = std::chrono::steady_clock::now();
    b.index->build(pd.db->view());
    b.build_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    b.params = b.index->make_query_params(parsed.query);
    const auto& qs = *pd.heldout;
    std::vector<std::int64_t> ids(static_cast<std::size_t>(qs.queries.rows * kK));
    std::vector<float> d(ids.size());
    b.index->search(qs.view(), kK, ids.data(), d.data(), b.params.get());
    b.recall = recall_at_k(ids, d, qs, kK);
  } catch (const std::exception& e) {
    b.index.reset();
    b.error = "spec '" + spec + "': " + e.what();
  }
  return b;
}

// Common set-up of the single-query benchmarks: one thread, the database and the built index, or a skip
// with the reason (no database, a spec that does not build); nullptr when skipped.
Built* prepare(benchmark::State& state, const std::string& spec) {
  omp_set_num_threads(1);
  const auto& pd = pose_data();
  if (!pd.db) {
    state.SkipWithError(pd.label.c_str());
    return nullptr;
  }
  Built& b = built(spec);
  if (!b.index) {
    state.SkipWithError(b.error.c_str());
    return nullptr;
  }
  return &b;
}

void BM_Query(benchmark::State& state, const std::string& spec) {
  Built* prepared = prepare(state, spec);
  if (!prepared) return;
  Built& b = *prepared;
  const auto& pd = pose_data();
  const int k = static_cast<int>(state.range(0));
  const auto queries = pd.heldout->view();
  std::vector<std::int64_t> ids(static_cast<std::size_t>(k));
  std::vector<float> d(static_cast<std::size_t>(k));
  ps::SearchStats stats;
  std::int64_t q = 0;
  for (auto _ : state) {
    b.index->search(ps::MatrixView{queries.row(q), 1, queries.cols}, k, ids.data(), d.data(), b.params.get(), &stats);
    benchmark::DoNotOptimize(ids.data());
    q = (q + 1) % queries.rows;
  }
  const double it = static_cast<double>(state.iterations());
  state.counters["recall@10"] = b.recall;
  state.counters["dist_evals"] = static_cast<double>(stats.dist_evals) / it;
  state.counters["nodes_visited"] = static_cast<double>(stats.nodes_visited) / it;
  state.counters["index_bytes"] = static_cast<double>(b.index->memory_bytes());
  state.counters["build_s"] = b.build_s;
  state.SetLabel(pd.label);
}

void BM_Combine(benchmark::State& state, const std::string& spec) {
  Built* prepared = prepare(state, spec);
  if (!prepared) return;
  Built& b = *prepared;
  const auto& pd = pose_data();
  const int k = static_cast<int>(state.range(0));
  const auto queries = pd.heldout->view();
  std::vector<std::int64_t> ids(static_cast<std::size_t>(k));
  std::vector<float> d(static_cast<std::size_t>(k));
  {  // manual time of 0 would make the benchmark loop forever: a non-composite is refused up front
    ps::SearchStats probe;
    b.index->search(ps::MatrixView{queries.row(0), 1, queries.cols}, k, ids.data(), d.data(), b.params.get(), &probe);
    if (!(probe.combine_seconds > 0.0)) {
      state.SkipWithError(("spec '" + spec + "' reports no combine_seconds (not a composite?)").c_str());
      return;
    }
  }
  double combine_total = 0.0, whole_total = 0.0;
  std::int64_t q = 0;
  for (auto _ : state) {
    ps::SearchStats stats;
    const auto t0 = std::chrono::steady_clock::now();
    b.index->search(ps::MatrixView{queries.row(q), 1, queries.cols}, k, ids.data(), d.data(), b.params.get(), &stats);
    whole_total += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    combine_total += stats.combine_seconds;
    state.SetIterationTime(stats.combine_seconds);
    q = (q + 1) % queries.rows;
  }
  state.counters["combine_share"] = whole_total > 0 ? combine_total / whole_total : 0.0;
  state.counters["recall@10"] = b.recall;
  state.SetLabel(pd.label);
}

// Registered from code in main, after static initialisation has registered every method (a static
// initialiser here could run before the methods' own).
void register_query_benchmarks() {
  for (const auto& spec : ps::timed_specs())
    benchmark::RegisterBenchmark(("BM_Query/spec:" + spec).c_str(), BM_Query, spec)
        ->ArgName("k")
        ->Arg(kK)
        ->Unit(benchmark::kMicrosecond);
  for (const auto& spec : ps::combine_timed_specs())
    benchmark::RegisterBenchmark(("BM_Combine/spec:" + spec).c_str(), BM_Combine, spec)
        ->ArgName("k")
        ->Arg(kK)
        ->UseManualTime()
        ->Unit(benchmark::kMicrosecond);
}

}  // namespace

int main(int argc, char** argv) {
  register_query_benchmarks();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
