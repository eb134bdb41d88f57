// `posebench search`: build one index over a feature matrix, answer a query matrix, write the answers
// and their timing. `posebench search --list` prints every registered method (ours and the peers').
//
// Timing: build_s is the wall time of Index::build. Latency is per query: each query is answered by its
// own single-query search() call (after an untimed warm-up pass over up to 100 queries), so the figures
// are what one game-frame lookup costs. With --threads N > 1 a batch call over all queries on N OpenMP
// threads is timed too (batch_s, qps_batch); the single-query latencies always run one at a time.
// With --stream the query rows are time-ordered streams (--stream-starts: int64 row offsets where each
// begins; default one stream) answered through Index::open_stream; the cold single-query pass runs
// too, on the same index and queries, so timing.json carries the speed-up over cold search() of this
// run and whether every answer was identical to it (docs/streams.md).
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "bench/cli/command.h"
#include "bench/harness/config.h"
#include "bench/harness/metrics.h"
#include "bench/harness/streams.h"
#include "datasets_tools/durable.h"
#include "datasets_tools/npy.h"
#include "search/registry.h"
#include "search/simd.h"

namespace {

struct SearchArgs {
  std::string spec;
  std::string base;
  std::string queries;
  std::string out;
  int k = 10;
  int threads = 1;
  bool list = false;
  bool stream = false;
  std::string stream_starts;
  std::string save_index, load_index;  // saved indexes (search/saved.h)
};

const char* kind_name(posebench::search::ParamInfo::Kind k) {
  return k == posebench::search::ParamInfo::Kind::Build ? "build" : "query";
}

void print_methods() {
  using namespace posebench::search;
  for (const MethodInfo& m : registered_methods()) {
    std::printf("%s  [%s]\n    %s\n", m.name.c_str(), m.library.c_str(), m.description.c_str());
    if (m.params.empty()) std::printf("    (no parameters)\n");
    for (const ParamInfo& p : m.params)
      std::printf("    %-16s %-6s default %-10s %s\n", p.name.c_str(), kind_name(p.kind), p.default_value.c_str(),
                  p.help.c_str());
  }
  std::printf("\nSpec syntax: name(param=value,...), e.g. kdtree(leaf=16), bbd(eps=0.2), "
              "decoupled(kj=8,sub=kdtree(leaf=8)).\nQuery parameters can be given in the spec; "
              "distances are true Euclidean distances.\n");
}

// Percentiles on bench/harness/metrics.h's scale (p in 0..100); an empty latency list reads 0.
double latency_percentile(const std::vector<double>& v, double p) {
  return v.empty() ? 0.0 : posebench::bench::percentile(v, p);
}

void run_search(const SearchArgs& a) {
  using namespace posebench;
  using clock = std::chrono::steady_clock;
  const bool quiet = cli::global_options().quiet;
  if (a.spec.empty()) throw std::runtime_error("posebench search: --index SPEC is required (see --list)");
  if (a.base.empty() || a.queries.empty() || a.out.empty())
    throw std::runtime_error("posebench search: --base, --queries and --out are required");
  if (a.k <= 0) throw std::runtime_error("posebench search: --k must be at least 1, got " + std::to_string(a.k));
  if (a.threads <= 0) throw std::runtime_error("posebench search: --threads must be at least 1");

  const search::ParsedSpec parsed = search::parse_spec(a.spec);
  const auto base = data::read_npy<float>(a.base);
  const auto queries = data::read_npy<float>(a.queries);
  if (base.rows == 0) throw std::runtime_error("posebench search: " + a.base + " holds no rows");
  if (queries.cols != base.cols)
    throw std::runtime_error("posebench search: queries " + a.queries + " have " + std::to_string(queries.cols) +
                             " columns, the base " + a.base + " has " + std::to_string(base.cols));
  try {
    (void)bench::result_buffer_bytes(queries.rows, a.k);  // before building: k = 10^9 is an error, not bad_alloc
  } catch (const std::exception& e) {
    throw std::runtime_error("posebench search: --k: " + std::string(e.what()));
  }
  if (!a.stream && !a.stream_starts.empty())
    throw std::runtime_error("posebench search: --stream-starts needs --stream");
  std::vector<std::int64_t> starts{0};
  if (!a.stream_starts.empty()) {
    try {
      starts = bench::read_stream_starts(a.stream_starts, queries.rows);
    } catch (const std::exception& e) {
      throw std::runtime_error("posebench search: --stream-starts: " + std::string(e.what()));
    }
  } else if (a.stream && queries.rows == 0) {
    throw std::runtime_error("posebench search: --stream: " + a.queries + " holds no query rows");
  }
  omp_set_num_threads(a.threads);

  const search::MatrixView bv{base.data.data(), base.rows, base.cols};
  const search::MatrixView qv{queries.data.data(), queries.rows, queries.cols};
  auto index = search::make_index(a.spec);
  const auto qparams = index->make_query_params(parsed.query);  // needs no built index: fail before building
  const auto t0 = clock::now();
  double build_s = 0, load_s = 0, save_s = 0;
  if (!a.load_index.empty()) {  // a saved index instead of a build; it must be the one --index names
    auto loaded = search::Index::load(a.load_index, bv);
    load_s = std::chrono::duration<double>(clock::now() - t0).count();
    if (loaded->spec() != index->spec())
      throw std::runtime_error("posebench search: --load-index " + a.load_index + " holds '" + loaded->spec() +
                               "', --index asks for '" + index->spec() + "'");
    index = std::move(loaded);
  } else {
    index->build(bv);
    build_s = std::chrono::duration<double>(clock::now() - t0).count();
  }
  if (!a.save_index.empty()) {
    const auto s0 = clock::now();
    index->save(a.save_index);
    save_s = std::chrono::duration<double>(clock::now() - s0).count();
  }
  if (!quiet)
    std::fprintf(stderr, "posebench search: %s %s over %lld x %lld in %.3f s (%.2f MB beyond the base)\n",
                 a.load_index.empty() ? "built" : "loaded", index->spec().c_str(), static_cast<long long>(base.rows),
                 static_cast<long long>(base.cols), a.load_index.empty() ? build_s : load_s,
                 index->memory_bytes() / 1e6);

  const std::int64_t m = queries.rows;
  const int k = a.k;
  std::vector<std::int64_t> ids(static_cast<std::size_t>(m * k));
  std::vector<float> dists(static_cast<std::size_t>(m * k));
  // Warm-up (untimed): caches, page faults, thread-local scratch.
  for (std::int64_t q = 0; q < std::min<std::int64_t>(m, 100); ++q)
    index->search({qv.row(q), 1, qv.cols}, k, ids.data() + q * k, dists.data() + q * k, qparams.get(), nullptr);
  std::vector<double> lat_us(static_cast<std::size_t>(m));
  search::SearchStats stats;
  auto last_report = clock::now();
  for (std::int64_t q = 0; q < m; ++q) {
    const auto s = clock::now();
    index->search({qv.row(q), 1, qv.cols}, k, ids.data() + q * k, dists.data() + q * k, qparams.get(), &stats);
    lat_us[q] = std::chrono::duration<double, std::micro>(clock::now() - s).count();
    if (!quiet && std::chrono::duration<double>(clock::now() - last_report).count() > 5.0) {
      std::fprintf(stderr, "posebench search: %lld / %lld queries\n", static_cast<long long>(q + 1),
                   static_cast<long long>(m));
      last_report = clock::now();
    }
  }
  double batch_s = 0.0;
  if (a.threads > 1 && m > 0) {
    std::vector<std::int64_t> bids(ids.size());
    std::vector<float> bd(dists.size());
    const auto b0 = clock::now();
    index->search(qv, k, bids.data(), bd.data(), qparams.get(), nullptr);
    batch_s = std::chrono::duration<double>(clock::now() - b0).count();
  }

  nlohmann::json stream_json;
  if (a.stream) {
    search::StreamOptions so;
    bench::StreamPass cold;
    cold.ids = ids;
    cold.dists = dists;
    bench::StreamPass warm = bench::time_stream(*index, qv, starts, k, qparams.get(), so);
    const double warm_mean = warm.mean_us();
    double cold_mean = 0;
    for (double v : lat_us) cold_mean += v;
    cold_mean = m ? cold_mean / double(m) : 0.0;
    const std::vector<double> steps = bench::stream_steps(qv, starts);
    stream_json = {{"streams", starts.size()},
                   {"latency_us_mean", warm_mean},
                   {"latency_us_p50", latency_percentile(warm.latency_us, 50)},
                   {"latency_us_p99", latency_percentile(warm.latency_us, 99)},
                   {"cold_latency_us_mean", cold_mean},
                   {"speedup_vs_cold", warm_mean > 0 ? cold_mean / warm_mean : 0.0},
                   {"warm_fraction", m ? double(warm.stats.warm_queries) / double(m) : 0.0},
                   {"dist_evals_mean", double(warm.stats.dist_evals) / double(std::max<std::int64_t>(m, 1))},
                   {"nodes_visited_mean", double(warm.stats.nodes_visited) / double(std::max<std::int64_t>(m, 1))},
                   {"candidates_mean", double(warm.stats.candidates) / double(std::max<std::int64_t>(m, 1))},
                   {"mismatches_vs_cold", bench::count_mismatches(warm, cold)},
                   {"step_m_median", latency_percentile(steps, 50)}};
    ids = std::move(warm.ids);  // the stream's answers are the outputs
    dists = std::move(warm.dists);
    if (!quiet)
      std::fprintf(stderr, "posebench search: stream: %zu streams, %.1f us/query mean (cold %.1f, %.2fx), %.0f%% warm, "
                   "%lld cells differ from cold\n", starts.size(), warm_mean, cold_mean,
                   stream_json["speedup_vs_cold"].get<double>(), 100 * stream_json["warm_fraction"].get<double>(),
                   static_cast<long long>(stream_json["mismatches_vs_cold"].get<std::int64_t>()));
  }

  // timing.json is written last and marks a complete output. The old outputs go first, so a failure
  // can never leave new ids beside an old timing.json; on failure this call's files are removed.
  std::filesystem::create_directories(a.out);
  const std::string outputs[] = {a.out + "/timing.json", a.out + "/ids.npy", a.out + "/dists.npy"};
  for (const auto& f : outputs) std::filesystem::remove(f);
  double mean = 0;
  for (double v : lat_us) mean += v;
  mean = m ? mean / double(m) : 0.0;
  const double md = m ? double(m) : 1.0;
  nlohmann::json t = {
      {"spec", a.spec},
      {"index_spec", index->spec()},
      {"query_params", parsed.query},
      {"n_base", base.rows},
      {"n_queries", m},
      {"dim", base.cols},
      {"k", k},
      {"threads", a.threads},
      {"simd", search::simd::name(search::simd::level())},
      {"build_s", build_s},
      {"us_per_query_mean", mean},
      {"us_per_query_p50", latency_percentile(lat_us, 50)},
      {"us_per_query_p99", latency_percentile(lat_us, 99)},
      {"index_bytes", index->memory_bytes()},
      {"dist_evals_mean", double(stats.dist_evals) / md},
      {"nodes_visited_mean", double(stats.nodes_visited) / md},
      {"candidates_mean", double(stats.candidates) / md},
      {"combine_us_mean", stats.combine_seconds * 1e6 / md},
  };
  if (a.stream) t["stream"] = stream_json;
  if (!a.load_index.empty()) {
    t["load_index"] = a.load_index;
    t["load_s"] = load_s;
  }
  if (!a.save_index.empty()) {
    t["save_index"] = a.save_index;
    t["save_s"] = save_s;
  }
  if (batch_s > 0) {
    t["batch_s"] = batch_s;
    t["qps_batch"] = double(m) / batch_s;
  }
  try {
    data::write_npy(a.out + "/ids.npy", ids.data(), m, k);
    data::write_npy(a.out + "/dists.npy", dists.data(), m, k);
    data::write_file_atomic(a.out + "/timing.json", t.dump(2) + "\n");
  } catch (const std::exception& e) {
    for (const auto& f : outputs) std::filesystem::remove(f);
    throw std::runtime_error(std::string("posebench search: ") + e.what());
  }
  if (!quiet)
    std::fprintf(stderr, "posebench search: %lld queries, k=%d: %.1f us/query mean (p50 %.1f, p99 %.1f), %.0f distance "
                 "evaluations/query -> %s\n",
                 static_cast<long long>(m), k, mean, latency_percentile(lat_us, 50), latency_percentile(lat_us, 99),
                 double(stats.dist_evals) / md, a.out.c_str());
}

}  // namespace

POSEBENCH_REGISTER_COMMAND(20, [](CLI::App& app) {
  auto args = std::make_shared<SearchArgs>();
  auto* c = app.add_subcommand(
      "search",
      "Build one index over a feature matrix and answer a query matrix:\n"
      "  posebench search --index 'kdtree(leaf=16)' --base DB/features.npy --queries DB/queries/heldout/queries.npy \\\n"
      "                   --k 10 --out OUT\n"
      "writes OUT/ids.npy (int64 m x k, -1 padding), OUT/dists.npy (float32 m x k, true Euclidean distances,\n"
      "+inf padding) and OUT/timing.json (build_s, us_per_query_mean/p50/p99 from single-query calls, threads,\n"
      "index_bytes beyond the base, dist_evals_mean, ...). `posebench search --list` prints every method.\n"
      "--stream answers the rows as time-ordered streams (warm-started; --stream-starts S.npy: int64 row offsets\n"
      "where each stream starts, default one stream); ids/dists are then the stream's answers and timing.json\n"
      "gains a \"stream\" block: latency_us_mean, cold_latency_us_mean, speedup_vs_cold, warm_fraction,\n"
      "mismatches_vs_cold (cells differing from cold search() in this run), and the work per query:\n"
      "dist_evals_mean, nodes_visited_mean, candidates_mean (docs/streams.md).");
  c->add_option("--index", args->spec, "index spec, e.g. kdtree, bbd(eps=0.2), lsh(tables=16,probes=4)");
  c->add_option("--base", args->base, "base features (.npy, float32 n x d, C order)");
  c->add_option("--queries", args->queries, "queries (.npy, float32 m x d)");
  c->add_option("--k", args->k, "neighbours per query")->capture_default_str();
  c->add_option("--out", args->out, "output folder (created)");
  c->add_option("--threads", args->threads, "OpenMP threads for batch calls (latency is single-query, one at a time)")
      ->capture_default_str();
  c->add_flag("--stream", args->stream, "treat the query rows as time-ordered streams (Index::open_stream)");
  c->add_option("--stream-starts", args->stream_starts, "int64 .npy of row offsets where each stream starts (with --stream)");
  c->add_option("--save-index", args->save_index,
                 "after building, save the index to this file (kdtree, bbd, lsh, decoupled, paired, hnswlib, faiss-*; "
                 "docs/library.md)");
  c->add_option("--load-index", args->load_index,
                "load the index from this file (saved over the same --base, with the same build parameters) "
                "instead of building it; timing.json then has load_s and build_s 0");
  c->add_flag("--list", args->list, "list every registered method with its parameters, defaults, kind and help");
  c->callback([args] {
    if (args->list) {
      print_methods();
      return;
    }
    run_search(*args);
  });
});
