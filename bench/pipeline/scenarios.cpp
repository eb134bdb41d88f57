#include "bench/pipeline/scenarios.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <random>
#include <stdexcept>

namespace posebench::pipeline {

namespace {

// "s017_walk_t0.50_d090_m40_chest": index, clip (without DeepMimic's prefix), time, direction, magnitude, body.
std::string fmt_id(int i, const std::string& clip, double t, double d, double m, const std::string& body) {
  std::string name = std::filesystem::path(clip).stem().string();
  const std::string pre = "humanoid3d_";
  if (name.rfind(pre, 0) == 0) name = name.substr(pre.size());
  char buf[160];
  char tb[16];
  if (t >= 1e6) std::snprintf(tb, sizeof tb, "end");  // the clip's last frame
  else std::snprintf(tb, sizeof tb, "%.2f", t);
  std::snprintf(buf, sizeof buf, "s%03d_%s_t%s_d%03d_m%.0f_%s", i, name.c_str(), tb, static_cast<int>(d), m, body.c_str());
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
    // Two repeats of the 8 × 5 × 2 grid (the same pushes) keep the kind's share as large as the others'.
    k.push_back({"stand-push", "idle standing (jump's last frame, held, feet levelled), chest or pelvis push",
                 {d + "jump.txt"}, {1e9}, true, 16, {5, 10, 15, 20, 30}, {"chest", "pelvis"}});
    k.push_back({"walk-hit", "walking clips, light / medium / heavy impacts",
                 {d + "walk.txt", d + "stealthy_walk.txt", d + "zombie_walk.txt"}, {0.2, 0.5, 0.8}, false, 8,
                 {10, 25, 50}, {"chest", "head", "pelvis"}});
    k.push_back({"action-hit", "run, jog, kick and punch clips",
                 {d + "run.txt", d + "jog.txt", d + "kick.txt", d + "punch.txt"}, {0.2, 0.5, 0.8}, false, 8,
                 {15, 40}, {"chest", "head", "pelvis"}});
    k.push_back({"fall", "impacts strong enough that a fall is expected",
                 {d + "walk.txt", d + "jog.txt", d + "getup_faceup.txt"}, {0.3, 0.6, 1e9}, false, 8, {60, 90},
                 {"chest", "pelvis"}});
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

std::vector<Scenario> make_scenarios(const std::vector<ScenarioKind>& kinds, int n, std::uint64_t seed) {
  std::vector<std::vector<Scenario>> grids;
  std::mt19937_64 rng(seed);
  for (const auto& k : kinds) {
    std::vector<Scenario> grid;
    for (const auto& c : k.clips)
      for (double t : k.times)
        for (int d = 0; d < k.directions; ++d)
          for (double m : k.magnitudes)
            for (const auto& b : k.bodies) grid.push_back({"", c, t, b, 360.0 * d / k.directions, m, k.name, k.hold});
    for (std::size_t i = grid.size(); i > 1; --i) {  // Fisher-Yates with our own draw: portable order
      const std::size_t j = static_cast<std::size_t>(rng() % i);
      std::swap(grid[i - 1], grid[j]);
    }
    grids.push_back(std::move(grid));
  }
  std::vector<Scenario> out;
  const std::size_t want = n > 0 ? static_cast<std::size_t>(n) : std::numeric_limits<std::size_t>::max();
  for (std::size_t round = 0; out.size() < want; ++round) {
    bool any = false;
    for (const auto& g : grids)
      if (round < g.size() && out.size() < want) { out.push_back(g[round]); any = true; }
    if (!any) break;
  }
  for (std::size_t i = 0; i < out.size(); ++i)
    out[i].id = fmt_id(static_cast<int>(i), out[i].clip, out[i].impact_time_s, out[i].direction_deg,
                       out[i].magnitude_ns, out[i].impact_body);
  return out;
}

}  // namespace posebench::pipeline
