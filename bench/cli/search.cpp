// `posebench search`: build one index over a feature matrix, answer a query matrix, write the answers
// and their timing. `posebench search --list` prints every registered method (ours and the peers').
//
// Timing is the harness's (bench/harness/measure.h, as one sweep point of `posebench run`): build_s is
// the wall time of Index::build; the answers and the work statistics come from one batch on one
// thread; latency is per query, each query answered by its own single-query search() call, so the
// figures are what one game-frame lookup costs. With --threads N > 1 the best of repeated batches with
// the queries split over N threads is timed too (batch_s, qps_batch).
// Recall: when the queries are a database query set (gt_ids.npy beside queries.npy) or --ground-truth
// names a ground-truth id file, the answers are scored with the harness's tie-tolerant recall@k
// (bench::accuracy_metrics) against distances recomputed from those ids, so a stale distance file can
// never flatter a method.
// With --stream the query rows are time-ordered streams (--stream-starts: int64 row offsets where each
// begins; default one stream) answered through Index::open_stream, beside the cold pass on the same
// index and queries, so timing.json's "stream" block (the fields of the harness's stream records,
// bench::stream_fields) carries the speed-up over cold search() of this run and whether every answer
// was identical to it (docs/streams.md).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <tuple>
#include <utility>
#include <nlohmann/json.hpp>

#include "bench/cli/command.h"
#include "bench/harness/config.h"
#include "bench/harness/cost.h"
#include "bench/harness/measure.h"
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
  bool json = false;  // with --list: one JSON document instead of the text listing
  std::string ground_truth;  // --ground-truth: int64 m x g ids; empty: gt_ids.npy beside --queries, if any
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

// The same listing as print_methods, for scripts: every method with its library, description, whether
// the registry calls it exact, its guarantee and its parameters.
void print_methods_json() {
  using namespace posebench::search;
  nlohmann::json methods = nlohmann::json::array();
  for (const MethodInfo& m : registered_methods()) {
    nlohmann::json params = nlohmann::json::array();
    for (const ParamInfo& p : m.params)
      params.push_back({{"name", p.name}, {"kind", kind_name(p.kind)}, {"default", p.default_value}, {"help", p.help}});
    const char* exact = m.traits.exact == MethodTraits::Exact::Always      ? "always"
                        : m.traits.exact == MethodTraits::Exact::WhenParam ? "when-param"
                                                                            : "never";
    nlohmann::json entry = {{"name", m.name},        {"library", m.library}, {"description", m.description},
                            {"exact", exact},        {"guarantee", m.traits.guarantee},
                            {"saveable", m.traits.saveable}, {"params", params}};
    if (m.traits.exact == MethodTraits::Exact::WhenParam)
      entry["exact_when"] = {{"param", m.traits.exact_param}, {"value", m.traits.exact_value}};
    methods.push_back(std::move(entry));
  }
  std::cout << nlohmann::json{{"methods", methods}}.dump(2) << "\n";
}

// Percentiles on bench/harness/metrics.h's scale (p in 0..100); an empty latency list reads 0.
double latency_percentile(const std::vector<double>& v, double p) {
  return v.empty() ? 0.0 : posebench::bench::percentile(v, p);
}

// A wrong command line is a usage error (exit 2); what the files hold is checked when they are read.
void check_args(const SearchArgs& a) {
  using posebench::cli::UsageError;
  if (a.json) throw UsageError("posebench search: --json goes with --list");
  if (a.spec.empty()) throw UsageError("posebench search: --index SPEC is required (see --list)");
  if (a.base.empty() || a.queries.empty() || a.out.empty())
    throw UsageError("posebench search: --base, --queries and --out are required");
  if (a.k <= 0) throw UsageError("posebench search: --k must be at least 1, got " + std::to_string(a.k));
  if (a.threads <= 0) throw UsageError("posebench search: --threads must be at least 1");
  if (!a.stream && !a.stream_starts.empty()) throw UsageError("posebench search: --stream-starts needs --stream");
  // A saved index never replaces an input.
  if (!a.save_index.empty()) {
    std::error_code ec;
    const auto save = std::filesystem::weakly_canonical(a.save_index, ec);
    for (const std::string* in : {&a.base, &a.queries, &a.stream_starts, &a.load_index})
      if (!in->empty() && std::filesystem::weakly_canonical(*in, ec) == save)
        throw std::runtime_error("posebench search: --save-index " + a.save_index + " is an input (" + *in +
                                 "); refusing to overwrite it: save the index elsewhere");
  }
}

struct SearchInputs {
  posebench::data::Array2D<float> base, queries;
  std::vector<std::int64_t> starts{0};  // stream starts (with --stream)
  std::string gt_path;                  // the ground truth scored against; empty: none
  posebench::data::Array2D<std::int64_t> gt_ids;
  std::vector<float> gt_dists;          // recomputed from gt_ids: m x gt_ids.cols, +inf for -1 padding
  posebench::search::MatrixView base_view() const { return {base.data.data(), base.rows, base.cols}; }
  posebench::search::MatrixView query_view() const { return {queries.data.data(), queries.rows, queries.cols}; }
};

// --ground-truth, else gt_ids.npy beside the queries (a database query set); checks its shape against
// the queries, k and the base, naming the file, and recomputes the true distance of every id.
void read_ground_truth(const SearchArgs& a, SearchInputs& in) {
  using namespace posebench;
  namespace fs = std::filesystem;
  std::string path = a.ground_truth;
  if (path.empty()) {
    const fs::path beside = fs::path(a.queries).parent_path() / "gt_ids.npy";
    if (!fs::is_regular_file(beside)) return;
    path = beside.string();
  }
  const std::string what = "posebench search: ground truth " + path;
  try {
    in.gt_ids = data::read_npy<std::int64_t>(path);
  } catch (const std::exception& e) {
    throw std::runtime_error(what + ": " + e.what());
  }
  const auto& g = in.gt_ids;
  const std::string shape = std::to_string(g.rows) + " x " + std::to_string(g.cols);
  if (g.rows != in.queries.rows)
    throw std::runtime_error(what + " holds " + shape + " ids: " + std::to_string(g.rows) + " rows for the " +
                             std::to_string(in.queries.rows) + " queries of " + a.queries + " (one row per query)");
  if (g.cols < a.k && a.ground_truth.empty()) {  // found, not asked for: a deeper search is still answered
    std::fprintf(stderr, "posebench search: no recall: %s holds %lld neighbours per query, fewer than --k %d\n",
                 path.c_str(), static_cast<long long>(g.cols), a.k);
    return;
  }
  if (g.cols < a.k)
    throw std::runtime_error(what + " holds " + shape + " ids: " + std::to_string(g.cols) +
                             " neighbours per query, fewer than --k " + std::to_string(a.k));
  const search::MatrixView base = in.base_view(), queries = in.query_view();
  in.gt_dists.assign(static_cast<std::size_t>(g.rows * g.cols), std::numeric_limits<float>::infinity());
  for (std::int64_t q = 0; q < g.rows; ++q)
    for (std::int64_t j = 0; j < g.cols; ++j) {
      const std::int64_t id = g.data[q * g.cols + j];
      if (id == -1) continue;  // padding: the base has fewer rows than the ground truth's width
      if (id < 0 || id >= base.rows)
        throw std::runtime_error(what + " holds id " + std::to_string(id) + " (query " + std::to_string(q) +
                                 "), outside the " + std::to_string(base.rows) + " rows of " + a.base);
      in.gt_dists[q * g.cols + j] = static_cast<float>(bench::true_distance(base, queries.row(q), id));
    }
  // Nearest first, by the recomputed distances: recall's threshold is the k-th of them, whatever order
  // the file lists its ids in.
  std::vector<std::pair<float, std::int64_t>> row(static_cast<std::size_t>(g.cols));
  for (std::int64_t q = 0; q < g.rows; ++q) {
    for (std::int64_t j = 0; j < g.cols; ++j) row[j] = {in.gt_dists[q * g.cols + j], in.gt_ids.data[q * g.cols + j]};
    std::stable_sort(row.begin(), row.end(), [](const auto& x, const auto& y) { return x.first < y.first; });
    for (std::int64_t j = 0; j < g.cols; ++j)
      std::tie(in.gt_dists[q * g.cols + j], in.gt_ids.data[q * g.cols + j]) = row[j];
  }
  in.gt_path = path;
}

// Reads and checks the base, the queries and the stream starts, before anything is built.
SearchInputs read_inputs(const SearchArgs& a) {
  using namespace posebench;
  SearchInputs in;
  in.base = data::read_npy<float>(a.base);
  in.queries = data::read_npy<float>(a.queries);
  if (in.base.rows == 0) throw std::runtime_error("posebench search: " + a.base + " holds no rows");
  if (in.queries.cols != in.base.cols)
    throw std::runtime_error("posebench search: queries " + a.queries + " have " + std::to_string(in.queries.cols) +
                             " columns, the base " + a.base + " has " + std::to_string(in.base.cols));
  try {
    (void)bench::result_buffer_bytes(in.queries.rows, a.k);  // before building: k = 10^9 is an error, not bad_alloc
  } catch (const std::exception& e) {
    throw std::runtime_error("posebench search: --k: " + std::string(e.what()));
  }
  if (!a.stream_starts.empty()) {
    try {
      in.starts = bench::read_stream_starts(a.stream_starts, in.queries.rows);
    } catch (const std::exception& e) {
      throw std::runtime_error("posebench search: --stream-starts: " + std::string(e.what()));
    }
  } else if (a.stream && in.queries.rows == 0) {
    throw std::runtime_error("posebench search: --stream: " + a.queries + " holds no query rows");
  }
  read_ground_truth(a, in);
  return in;
}

struct ObtainedIndex {
  std::unique_ptr<posebench::search::Index> index;
  double build_s = 0, load_s = 0, save_s = 0;
};

// Builds the index --index names (or loads it from --load-index, which must hold that spec), then
// saves it to --save-index.
ObtainedIndex obtain_index(const SearchArgs& a, const posebench::search::MatrixView& base,
                           std::unique_ptr<posebench::search::Index> index) {
  using clock = std::chrono::steady_clock;
  ObtainedIndex out;
  const auto t0 = clock::now();
  if (!a.load_index.empty()) {
    auto loaded = posebench::search::Index::load(a.load_index, base);
    out.load_s = std::chrono::duration<double>(clock::now() - t0).count();
    if (loaded->spec() != index->spec())
      throw std::runtime_error("posebench search: --load-index " + a.load_index + " holds '" + loaded->spec() +
                               "', --index asks for '" + index->spec() + "'");
    index = std::move(loaded);
  } else {
    index->build(base);
    out.build_s = std::chrono::duration<double>(clock::now() - t0).count();
  }
  if (!a.save_index.empty()) {
    const auto s0 = clock::now();
    index->save(a.save_index);
    out.save_s = std::chrono::duration<double>(clock::now() - s0).count();
  }
  out.index = std::move(index);
  if (!posebench::cli::global_options().quiet)
    std::fprintf(stderr, "posebench search: %s %s over %lld x %lld in %.3f s (%.2f MB beyond the base)\n",
                 a.load_index.empty() ? "built" : "loaded", out.index->spec().c_str(),
                 static_cast<long long>(base.rows), static_cast<long long>(base.cols),
                 a.load_index.empty() ? out.build_s : out.load_s, out.index->memory_bytes() / 1e6);
  return out;
}

// --stream: times the stream over the query rows against the cold pass measure_point already made
// (its one-thread batch answers and single-query latencies), and makes the stream's answers the
// outputs. Returns timing.json's "stream" block (bench::stream_fields, the harness's names).
nlohmann::json time_stream_pass(const SearchArgs& a, const posebench::search::Index& index, const SearchInputs& in,
                                const posebench::search::QueryParams* qp, posebench::bench::PointMeasurement& pm) {
  using namespace posebench;
  bench::StreamPass cold{pm.ids, pm.dists, pm.latency_us, pm.stats};
  bench::StreamPass warm = bench::time_stream(index, in.query_view(), in.starts, a.k, qp, search::StreamOptions{});
  nlohmann::json s = bench::stream_fields(warm, cold, bench::count_mismatches(warm, cold), in.query_view(),
                                          in.starts, a.k);
  s.update(bench::stream_cost_json(index, in.query_view(), in.starts, a.k, qp, search::StreamOptions{}, in.base_view()));
  pm.ids = std::move(warm.ids);
  pm.dists = std::move(warm.dists);
  if (!cli::global_options().quiet)
    std::fprintf(stderr, "posebench search: stream: %zu streams, %.1f us/query mean (cold %.1f, %.2fx), %.0f%% warm, "
                 "%lld cells differ from cold\n", in.starts.size(), s["latency_us_mean"].get<double>(),
                 s["cold_latency_us_mean"].get<double>(), s["speedup_vs_cold"].get<double>(),
                 100 * s["warm_fraction"].get<double>(), static_cast<long long>(s["mismatched_cells"].get<std::int64_t>()));
  return s;
}

double mean_of(const std::vector<double>& v) {
  double sum = 0;
  for (double x : v) sum += x;
  return v.empty() ? 0.0 : sum / double(v.size());
}

nlohmann::json timing_json(const SearchArgs& a, const posebench::search::ParsedSpec& parsed, const SearchInputs& in,
                           const ObtainedIndex& ob, const posebench::bench::PointMeasurement& pm) {
  using namespace posebench;
  const std::int64_t m = in.queries.rows;
  const double md = m ? double(m) : 1.0;
  nlohmann::json t = {
      {"spec", a.spec},
      {"index_spec", ob.index->spec()},
      {"query_params", parsed.query},
      {"n_base", in.base.rows},
      {"n_queries", m},
      {"dim", in.base.cols},
      {"k", a.k},
      {"threads", a.threads},
      {"simd", search::simd::name(search::simd::level())},
      {"build_s", ob.build_s},
      {"us_per_query_mean", mean_of(pm.latency_us)},
      {"us_per_query_p50", latency_percentile(pm.latency_us, 50)},
      {"us_per_query_p99", latency_percentile(pm.latency_us, 99)},
      {"index_bytes", ob.index->memory_bytes()},
      {"dist_evals_mean", double(pm.stats.dist_evals) / md},
      {"nodes_visited_mean", double(pm.stats.nodes_visited) / md},
      {"candidates_mean", double(pm.stats.candidates) / md},
      {"combine_us_mean", pm.stats.combine_seconds * 1e6 / md},
  };
  if (!a.load_index.empty()) {
    t["load_index"] = a.load_index;
    t["load_s"] = ob.load_s;
  }
  if (!a.save_index.empty()) {
    t["save_index"] = a.save_index;
    t["save_s"] = ob.save_s;
  }
  if (a.threads > 1 && m > 0) {
    t["batch_s"] = double(m) / pm.qps_all;
    t["qps_batch"] = pm.qps_all;
  }
  if (!in.gt_path.empty()) {
    const bench::AccuracyMetrics acc = bench::accuracy_metrics(
        in.base_view(), in.query_view(), pm.ids.data(), pm.dists.data(), a.k, in.gt_ids.data.data(),
        in.gt_dists.data(), static_cast<int>(in.gt_ids.cols));
    t["ground_truth"] = in.gt_path;
    t["recall_at_k"] = acc.recall_at_k;
    t["recall_at_1"] = acc.recall_at_1;
    t["mean_dist_ratio"] = acc.mean_dist_ratio;
  }
  return t;
}

// timing.json is written last and marks a complete output. The old outputs go first, so a failure
// can never leave new ids beside an old timing.json; on failure this call's files are removed.
void write_outputs(const std::string& out, const posebench::bench::PointMeasurement& pm, std::int64_t m, int k,
                   const nlohmann::json& timing) {
  using namespace posebench;
  std::filesystem::create_directories(out);
  const std::string outputs[] = {out + "/timing.json", out + "/ids.npy", out + "/dists.npy"};
  for (const auto& f : outputs) std::filesystem::remove(f);
  try {
    data::write_npy(out + "/ids.npy", pm.ids.data(), m, k);
    data::write_npy(out + "/dists.npy", pm.dists.data(), m, k);
    data::write_file_atomic(out + "/timing.json", timing.dump(2) + "\n");
  } catch (const std::exception& e) {
    for (const auto& f : outputs) std::filesystem::remove(f);
    throw std::runtime_error(std::string("posebench search: ") + e.what());
  }
}

void run_search(const SearchArgs& a) {
  using namespace posebench;
  check_args(a);
  const search::ParsedSpec parsed = search::parse_spec(a.spec);
  const SearchInputs in = read_inputs(a);
  auto index = search::make_index(a.spec);
  const auto qparams = index->make_query_params(parsed.query);  // needs no built index: fail before building
  const ObtainedIndex ob = obtain_index(a, in.base_view(), std::move(index));
  // The harness's timing of one sweep point; batch throughput only with --threads N > 1, on N threads.
  const std::vector<int> batch_threads = a.threads > 1 ? std::vector<int>{a.threads} : std::vector<int>{};
  bench::PointMeasurement pm = bench::measure_point(*ob.index, in.query_view(), a.k, qparams.get(), batch_threads);
  // The cost pass (bench/harness/cost.h), apart from the timed passes; the minimum needs ground truth.
  std::vector<float> kth;
  std::unique_ptr<search::CostOracle> oracle;
  if (!in.gt_path.empty()) {
    for (std::int64_t i = 0; i < in.queries.rows; ++i) kth.push_back(in.gt_dists[i * in.gt_ids.cols + (a.k - 1)]);
    oracle = std::make_unique<search::CostOracle>(in.base_view());
  }
  const nlohmann::json cost = bench::cost_json(bench::measure_cost(*ob.index, in.query_view(), a.k, qparams.get(),
                                                                   in.base_view(), kth.empty() ? nullptr : kth.data(),
                                                                   oracle.get()));
  nlohmann::json stream;
  if (a.stream) stream = time_stream_pass(a, *ob.index, in, qparams.get(), pm);
  nlohmann::json timing = timing_json(a, parsed, in, ob, pm);
  if (a.stream) timing["stream"] = stream;
  timing.update(cost);
  write_outputs(a.out, pm, in.queries.rows, a.k, timing);
  if (!cli::global_options().quiet)
    std::fprintf(stderr, "posebench search: %lld queries, k=%d: %.1f us/query mean (p50 %.1f, p99 %.1f), %.0f distance "
                 "evaluations/query -> %s\n", static_cast<long long>(in.queries.rows), a.k, mean_of(pm.latency_us),
                 latency_percentile(pm.latency_us, 50), latency_percentile(pm.latency_us, 99),
                 timing["dist_evals_mean"].get<double>(), a.out.c_str());
  // The answer's quality is a result, not progress: printed even with --quiet.
  if (timing.contains("recall_at_k"))
    std::printf("recall@%d %.4f (against %s)\n", a.k, timing["recall_at_k"].get<double>(), in.gt_path.c_str());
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
      "index_bytes beyond the base, dist_evals_mean, ...). With ground truth (--ground-truth GT_IDS.npy, or the\n"
      "gt_ids.npy beside a database query set's queries.npy) it prints recall@k and timing.json gains recall_at_k,\n"
      "recall_at_1, mean_dist_ratio and ground_truth. `posebench search --list [--json]` prints every method.\n"
      "--stream answers the rows as time-ordered streams (warm-started; --stream-starts S.npy: int64 row offsets\n"
      "where each stream starts, default one stream); ids/dists are then the stream's answers and timing.json\n"
      "gains a \"stream\" block with the fields of posebench run's stream records: n_streams, latency_us_mean,\n"
      "cold_latency_us_mean, speedup_vs_cold, warm_fraction, mismatched_cells (cells differing from cold search()\n"
      "in this run), and the work per query: dist_evals_mean, nodes_visited_mean, candidates_mean (docs/streams.md).");
  c->add_option("--index", args->spec, "index spec, e.g. kdtree, bbd(eps=0.2), lsh(tables=16,probes=4)");
  c->add_option("--base", args->base, "base features (.npy, float32 n x d, C order)");
  c->add_option("--queries", args->queries, "queries (.npy, float32 m x d)");
  c->add_option("--k", args->k, "neighbours per query")->capture_default_str();
  c->add_option("--out", args->out, "output folder (created)");
  c->add_option("--threads", args->threads,
                "threads for a timed batch over all queries (latency is single-query, one at a time)")
      ->capture_default_str();
  c->add_flag("--stream", args->stream, "treat the query rows as time-ordered streams (Index::open_stream)");
  c->add_option("--stream-starts", args->stream_starts, "int64 .npy of row offsets where each stream starts (with --stream)");
  c->add_option("--save-index", args->save_index,
                 "after building, save the index to this file (kdtree, bbd, lsh, decoupled, paired, hnswlib, faiss-*; "
                 "docs/library.md)");
  c->add_option("--load-index", args->load_index,
                "load the index from this file (saved over the same --base, with the same build parameters) "
                "instead of building it; timing.json then has load_s and build_s 0");
  c->add_option("--ground-truth", args->ground_truth,
                "int64 .npy of the true neighbour ids per query (m x g, g >= k, nearest first; -1 padding): "
                "report recall@k in the output and timing.json. Default: gt_ids.npy beside --queries when the "
                "queries are a database query set");
  c->add_flag("--list", args->list, "list every registered method with its parameters, defaults, kind and help");
  c->add_flag("--json", args->json, "with --list: print the listing as one JSON document");
  c->callback([args] {
    if (args->list) {
      if (args->json)
        print_methods_json();
      else
        print_methods();
      return;
    }
    run_search(*args);
  });
});
