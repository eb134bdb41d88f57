#include "bench/pipeline/loop_latency.h"
#include "bench/pipeline/number_text.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>
#include <stdexcept>

namespace posebench::pipeline {

double measure_latency_us(const MethodUnderTest& m, search::MatrixView rows) {
  if (rows.rows <= 0 || rows.cols <= 0) throw std::runtime_error("transitions: no rows to measure latency on");
  std::mt19937_64 rng(20261224);
  std::uniform_int_distribution<std::int64_t> pick(0, rows.rows - 1);
  std::normal_distribution<float> noise(0.0f, static_cast<float>(kLatencyQueryNoise));
  std::vector<float> q(static_cast<std::size_t>(rows.cols));
  std::vector<double> us;
  us.reserve(kLatencyQueries);
  using Clock = std::chrono::steady_clock;
  for (int i = 0; i < kLatencyQueries; ++i) {
    const float* row = rows.data + pick(rng) * rows.cols;
    for (std::int64_t c = 0; c < rows.cols; ++c) q[static_cast<std::size_t>(c)] = row[c] + noise(rng);
    const search::MatrixView qv{q.data(), 1, rows.cols};
    std::int64_t id = -1;
    float dist = 0;
    double best = INFINITY;
    for (int rep = 0; rep < 3; ++rep) {  // the best of 3: a query's cost, not a preemption's
      const auto t0 = Clock::now();
      m.index->search(qv, 1, &id, &dist, m.params.get(), nullptr);
      best = std::min(best, std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
    }
    us.push_back(best);
  }
  std::nth_element(us.begin(), us.begin() + us.size() / 2, us.end());
  return us[us.size() / 2];
}

int delay_frames(double latency_us, double frame_budget_us, int characters) {
  if (!(latency_us > 0)) return 0;
  const double per_character = frame_budget_us / std::max(1, characters);
  return static_cast<int>(std::ceil(latency_us / per_character - 1e-9));
}

void parse_latency_assignment(const std::string& assignment, const std::string& what, std::map<std::string, double>& out) {
  const auto eq = assignment.rfind('=');
  if (eq == std::string::npos || eq == 0 || eq + 1 == assignment.size())
    throw std::runtime_error("transitions: " + what + ": expected SPEC=MICROSECONDS, got \"" + assignment + "\"");
  const std::string spec = assignment.substr(0, eq), text = assignment.substr(eq + 1);
  const double v = number_of(text);
  if (!std::isfinite(v) || v < 0)
    throw std::runtime_error("transitions: " + what + ": " + spec + " needs a latency in µs (finite, >= 0), got \"" + text + "\"");
  out[spec] = v;
}

}  // namespace posebench::pipeline
