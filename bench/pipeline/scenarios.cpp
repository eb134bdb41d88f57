#include "bench/pipeline/scenarios.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <random>
#include <stdexcept>

namespace posebench::pipeline {

namespace {

// "s1-017_walk_t0.53_d091_m40_chest": seed and index (which identify a drawn scenario), then for the
// reader the clip (without DeepMimic's prefix), time, direction, magnitude and body, rounded.
std::string fmt_id(std::uint64_t seed, int i, const std::string& clip, double t, double d, double m,
                   const std::string& body) {
  std::string name = std::filesystem::path(clip).stem().string();
  const std::string pre = "humanoid3d_";
  if (name.rfind(pre, 0) == 0) name = name.substr(pre.size());
  char buf[200];
  char tb[16];
  if (t >= 1e6) std::snprintf(tb, sizeof tb, "end");  // the clip's last frame
  else std::snprintf(tb, sizeof tb, "%.2f", t);
  std::snprintf(buf, sizeof buf, "s%llu-%03d_%s_t%s_d%03d_m%.0f_%s", static_cast<unsigned long long>(seed), i,
                name.c_str(), tb, static_cast<int>(d), m, body.c_str());
  return buf;
}

}  // namespace

const std::vector<ScenarioKind>& scenario_kinds() {
  static const std::vector<ScenarioKind> kinds = [] {
    const std::string d = "deepmimic/humanoid3d_";
    std::vector<ScenarioKind> k;
    // DeepMimic has no idle clip. jump ends in a quiet stance with the feet side by side and level
    // within a few degrees, so its last frame, held (feet levelled: held_pose), is the idle pose. The
    // ends of getup_faceup / getup_facedown are not settled stances (one foot raised, the feet
    // tilted): held, they fall with no push at all.
    // Drawn (make_scenarios): a clip, a time in [min, max] of `times` (or the clip's end, as often as
    // `times` lists it), a direction in [0, 360), a magnitude in [min, max] of `magnitudes`, a body.
    const std::vector<std::string> bodies = {"chest", "head", "pelvis", "left_upper_arm", "right_upper_arm"};
    k.push_back({"stand-push", "idle standing (jump's last frame, held, feet levelled), 5-30 N·s",
                 {d + "jump.txt"}, {1e9}, true, 16, {5, 30}, bodies});
    k.push_back({"walk-hit", "walking clips, 10-50 N·s", {d + "walk.txt", d + "stealthy_walk.txt", d + "zombie_walk.txt"},
                 {0.2, 0.8}, false, 8, {10, 50}, bodies});
    k.push_back({"action-hit", "run, jog, kick and punch clips, 15-40 N·s",
                 {d + "run.txt", d + "jog.txt", d + "kick.txt", d + "punch.txt"}, {0.2, 0.8}, false, 8, {15, 40}, bodies});
    k.push_back({"fall", "impacts strong enough that a fall is expected, 60-90 N·s",
                 {d + "walk.txt", d + "jog.txt", d + "getup_faceup.txt"}, {0.3, 0.6, 1e9}, false, 8, {60, 90}, bodies});
    return k;
  }();
  return kinds;
}

std::vector<ScenarioKind> scenario_kinds(const std::vector<std::string>& names) {
  std::vector<ScenarioKind> out;
  for (const auto& n : names) {
    bool found = false;
    for (const auto& k : scenario_kinds())
      if (k.name == n) { out.push_back(k); found = true; }
    if (!found) {
      std::string valid;
      for (const auto& k : scenario_kinds()) valid += (valid.empty() ? "" : ", ") + k.name;
      throw std::runtime_error("transitions: unknown scenario kind '" + n + "' (valid: " + valid + ")");
    }
  }
  return out;
}

namespace {

// Uniform in [0, 1) from one 64-bit draw (53 bits: every double exactly representable, portable).
double unit(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

Scenario draw(const ScenarioKind& k, std::mt19937_64& rng) {
  Scenario s;
  s.kind = k.name;
  s.hold = k.hold;
  s.clip = k.clips[static_cast<std::size_t>(rng() % k.clips.size())];
  std::vector<double> finite;
  for (double t : k.times)
    if (t < 1e6) finite.push_back(t);
  const double end_share = 1.0 - static_cast<double>(finite.size()) / static_cast<double>(k.times.size());
  const double u_end = unit(rng), u_time = unit(rng);
  if (k.hold || finite.empty() || u_end < end_share) {
    s.impact_time_s = k.times.front() >= 1e6 || finite.empty() ? 1e9 : k.times.front();
  } else {
    const auto [lo, hi] = std::minmax_element(finite.begin(), finite.end());
    s.impact_time_s = *lo + u_time * (*hi - *lo);
  }
  s.direction_deg = 360.0 * unit(rng);
  const auto [mlo, mhi] = std::minmax_element(k.magnitudes.begin(), k.magnitudes.end());
  s.magnitude_ns = *mlo + unit(rng) * (*mhi - *mlo);
  s.impact_body = k.bodies[static_cast<std::size_t>(rng() % k.bodies.size())];
  return s;
}

}  // namespace

std::vector<Scenario> make_scenarios(const std::vector<ScenarioKind>& kinds, int n, std::uint64_t seed) {
  if (n < 1) throw std::runtime_error("transitions: the scenario count must be >= 1 (got " + std::to_string(n) + ")");
  for (const auto& k : kinds)
    if (k.clips.empty() || k.times.empty() || k.magnitudes.empty() || k.bodies.empty())
      throw std::runtime_error("transitions: scenario kind '" + k.name + "' has no clips, times, magnitudes or bodies");
  if (kinds.empty()) throw std::runtime_error("transitions: no scenario kinds");
  // One stream of draws per kind (seeded from the run's seed and the kind's position), taken round-robin:
  // each kind gets an equal share, and a kind's scenarios do not depend on which other kinds run.
  std::vector<std::mt19937_64> rngs;
  for (std::size_t i = 0; i < kinds.size(); ++i) rngs.emplace_back(seed * 0x9E3779B97F4A7C15ull + i);
  std::vector<Scenario> out;
  for (int i = 0; i < n; ++i) {
    const std::size_t k = static_cast<std::size_t>(i) % kinds.size();
    out.push_back(draw(kinds[k], rngs[k]));
    Scenario& s = out.back();
    s.id = fmt_id(seed, i, s.clip, s.impact_time_s, s.direction_deg, s.magnitude_ns, s.impact_body);
  }
  return out;
}

std::vector<Scenario> grid_scenarios(const std::vector<ScenarioKind>& kinds) {
  std::vector<Scenario> out;
  for (const auto& k : kinds)
    for (const auto& c : k.clips)
      for (double t : k.times)
        for (int d = 0; d < k.directions; ++d)
          for (double m : k.magnitudes)
            for (const auto& b : k.bodies) {
              out.push_back({"", c, t, b, 360.0 * d / k.directions, m, k.name, k.hold});
              Scenario& s = out.back();
              s.id = fmt_id(0, static_cast<int>(out.size() - 1), c, t, s.direction_deg, m, b);
            }
  return out;
}

}  // namespace posebench::pipeline
