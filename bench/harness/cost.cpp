// The cost pass (cost.h). Cycles come from perf_event_open when the kernel allows it (user-space
// counting of this thread: perf_event_paranoid <= 2 is enough), else from rdtsc, which counts
// reference cycles at the nominal frequency rather than the core's.
#include "bench/harness/cost.h"

#include <linux/perf_event.h>
#include <omp.h>
#include <sys/ioctl.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cmath>
#include <cstring>

#if defined(__x86_64__) || defined(__i386__)
#include <x86intrin.h>
#define POSEBENCH_HAVE_RDTSC 1
#else
#define POSEBENCH_HAVE_RDTSC 0
#endif

using nlohmann::json;

namespace posebench::bench {
namespace {

// A group of hardware counters on this thread (cycles leads; instructions and cache misses join when
// the CPU exposes them). ok() is false when the kernel or a VM refuses the leader.
class PerfGroup {
 public:
  PerfGroup() {
    leader_ = open(PERF_COUNT_HW_CPU_CYCLES, -1);
    if (leader_ < 0) return;
    instr_ = open(PERF_COUNT_HW_INSTRUCTIONS, leader_);
    misses_ = open(PERF_COUNT_HW_CACHE_MISSES, leader_);
  }
  ~PerfGroup() {
    for (int fd : {misses_, instr_, leader_})
      if (fd >= 0) ::close(fd);
  }
  PerfGroup(const PerfGroup&) = delete;
  PerfGroup& operator=(const PerfGroup&) = delete;

  bool ok() const { return leader_ >= 0; }
  void start() {
    ioctl(leader_, PERF_EVENT_IOC_RESET, PERF_IOC_FLAG_GROUP);
    ioctl(leader_, PERF_EVENT_IOC_ENABLE, PERF_IOC_FLAG_GROUP);
  }
  // Counts since start(): cycles, instructions (-1 if absent), cache misses (-1 if absent).
  bool stop(double& cycles, double& instr, double& misses) {
    ioctl(leader_, PERF_EVENT_IOC_DISABLE, PERF_IOC_FLAG_GROUP);
    std::uint64_t buf[1 + 3] = {};
    const ssize_t got = ::read(leader_, buf, sizeof buf);
    if (got < static_cast<ssize_t>(2 * sizeof(std::uint64_t))) return false;
    const std::uint64_t nr = buf[0];
    cycles = static_cast<double>(buf[1]);
    int at = 2;
    instr = instr_ >= 0 && nr >= 2 ? static_cast<double>(buf[at++]) : -1;
    misses = misses_ >= 0 && nr >= static_cast<std::uint64_t>(at) ? static_cast<double>(buf[at]) : -1;
    return true;
  }

 private:
  static int open(std::uint64_t config, int group) {
    perf_event_attr a;
    std::memset(&a, 0, sizeof a);
    a.size = sizeof a;
    a.type = PERF_TYPE_HARDWARE;
    a.config = config;
    a.disabled = group < 0 ? 1 : 0;
    a.exclude_kernel = 1;
    a.exclude_hv = 1;
    a.read_format = PERF_FORMAT_GROUP;
    return static_cast<int>(syscall(SYS_perf_event_open, &a, 0, -1, group, 0));
  }
  int leader_ = -1, instr_ = -1, misses_ = -1;
};

std::uint64_t tsc() {
#if POSEBENCH_HAVE_RDTSC
  return __rdtsc();
#else
  return 0;
#endif
}

// Runs call(stats) with `trace` attached and adds its counters to `sum` and its distinct lines to
// index_lines / base_lines. Returns whether the call recorded any read.
template <class Call>
bool traced(search::CostTrace& trace, Call&& call, search::SearchStats& sum, std::uint64_t& index_lines,
            std::uint64_t& base_lines) {
  trace.clear();
  search::SearchStats st;
  st.trace = &trace;
  call(st);
  st.trace = nullptr;
  const search::CostTrace::Lines lines = trace.distinct();
  index_lines += lines.index;
  base_lines += lines.base;
  sum += st;
  return !trace.empty();
}

}  // namespace

CostMeasurement measure_cost(const search::Index& index, const search::MatrixView& qv, int k,
                             const search::QueryParams* qp, const search::MatrixView& base, const float* kth_dist,
                             const search::CostOracle* oracle) {
  CostMeasurement c;
  if (qv.rows <= 0) return c;
  omp_set_num_threads(1);
  const std::int64_t take = std::min(qv.rows, kCostQueries);
  std::vector<std::int64_t> ids(static_cast<std::size_t>(k));
  std::vector<float> dists(ids.size());
  PerfGroup perf;
  c.cycles_source = perf.ok() ? "perf" : (POSEBENCH_HAVE_RDTSC ? "rdtsc" : "");
  c.has_oracle = kth_dist != nullptr && oracle != nullptr;
  search::CostTrace trace(base);
  bool instr_ok = perf.ok(), misses_ok = perf.ok();
  double instr_sum = 0, misses_sum = 0;
  for (std::int64_t t = 0; t < take; ++t) {
    const std::int64_t i = t * qv.rows / take;
    const search::MatrixView one{qv.row(i), 1, qv.cols};
    // Untraced call under the counters.
    if (perf.ok()) {
      double cy = 0, in = -1, mi = -1;
      perf.start();
      index.search(one, k, ids.data(), dists.data(), qp, nullptr);
      if (perf.stop(cy, in, mi)) {
        c.cycles += cy;
        instr_ok = instr_ok && in >= 0;
        misses_ok = misses_ok && mi >= 0;
        instr_sum += in;
        misses_sum += mi;
      }
    } else {
      const std::uint64_t t0 = tsc();
      index.search(one, k, ids.data(), dists.data(), qp, nullptr);
      c.cycles += static_cast<double>(tsc() - t0);
    }
    // Traced call: counters and the lines read.
    c.traced = traced(trace, [&](search::SearchStats& st) { index.search(one, k, ids.data(), dists.data(), qp, &st); },
                      c.counted, c.index_lines, c.base_lines) ||
               c.traced;
    if (c.has_oracle)
      traced(trace, [&](search::SearchStats& st) { oracle->count(qv.row(i), kth_dist[i], st); }, c.oracle,
             c.oracle_index_lines, c.oracle_base_lines);
  }
  c.queries = take;
  if (c.cycles_source.empty()) c.cycles = -1;
  c.instructions = instr_ok ? instr_sum : -1;
  c.cache_misses = misses_ok ? misses_sum : -1;
  return c;
}

json cost_json(const CostMeasurement& c) {
  json j;
  const double m = static_cast<double>(std::max<std::int64_t>(1, c.queries));
  auto per = [&](double v) { return json(v / m); };
  auto opt = [&](bool have, double v) { return have ? per(v) : json(nullptr); };
  j["cost_queries"] = c.queries;
  j["cost_nodes_mean"] = per(static_cast<double>(c.counted.nodes_visited));
  j["cost_bounds_mean"] = per(static_cast<double>(c.counted.bound_evals));
  j["cost_dists_mean"] = per(static_cast<double>(c.counted.dist_evals));
  j["cost_index_bytes_mean"] = opt(c.traced, 64.0 * static_cast<double>(c.index_lines));
  j["cost_base_bytes_mean"] = opt(c.traced, 64.0 * static_cast<double>(c.base_lines));
  j["cost_cycles_source"] = c.cycles_source.empty() ? json(nullptr) : json(c.cycles_source);
  j["cost_cycles_mean"] = opt(c.cycles >= 0, c.cycles);
  j["cost_instructions_mean"] = opt(c.instructions >= 0, c.instructions);
  j["cost_cache_misses_mean"] = opt(c.cache_misses >= 0, c.cache_misses);
  j["oracle_dists_mean"] = opt(c.has_oracle, static_cast<double>(c.oracle.dist_evals));
  j["oracle_nodes_mean"] = opt(c.has_oracle, static_cast<double>(c.oracle.nodes_visited));
  j["oracle_bounds_mean"] = opt(c.has_oracle, static_cast<double>(c.oracle.bound_evals));
  j["oracle_index_bytes_mean"] = opt(c.has_oracle, 64.0 * static_cast<double>(c.oracle_index_lines));
  j["oracle_base_bytes_mean"] = opt(c.has_oracle, 64.0 * static_cast<double>(c.oracle_base_lines));
  return j;
}

json stream_cost_json(const search::Index& index, const search::MatrixView& qv, const std::vector<std::int64_t>& starts,
                      int k, const search::QueryParams* qp, const search::StreamOptions& options,
                      const search::MatrixView& base) {
  CostMeasurement c;
  auto stream = index.open_stream(k, qp, options);
  std::vector<std::int64_t> ids(static_cast<std::size_t>(k));
  std::vector<float> dists(ids.size());
  search::CostTrace trace(base);
  std::size_t next = 0;
  for (std::int64_t i = 0; i < qv.rows; ++i) {
    if (next < starts.size() && starts[next] == i) {
      stream->reset();
      ++next;
    }
    c.traced = traced(trace, [&](search::SearchStats& st) { stream->next(qv.row(i), ids.data(), dists.data(), &st); },
                      c.counted, c.index_lines, c.base_lines) ||
               c.traced;
  }
  c.queries = qv.rows;
  json all = cost_json(c), j;
  for (const char* f : {"cost_queries", "cost_nodes_mean", "cost_bounds_mean", "cost_dists_mean",
                        "cost_index_bytes_mean", "cost_base_bytes_mean"})
    j[f] = all[f];
  return j;
}

}  // namespace posebench::bench
