#include "bench/pipeline/pushes.h"
#include "bench/pipeline/number_text.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <optional>
#include <stdexcept>

#include "bench/pipeline/handoff.h"
#include "bench/pipeline/scenarios.h"
#include "bench/pipeline/transition_context.h"

namespace posebench::pipeline {

double push_direction_deg(const std::string& name) {
  if (name == "forward") return 0;
  if (name == "left") return 90;
  if (name == "backward") return 180;
  if (name == "right") return 270;
  const double v = number_of(name);
  if (!std::isfinite(v))
    throw std::runtime_error("pushes: unknown direction \"" + name + "\" (forward, left, right, backward or degrees)");
  return v;
}

Scenario idle_push_scenario(double direction_deg, double magnitude_ns) {
  const ScenarioKind idle = scenario_kinds({"stand-push"}).front();
  Scenario s;
  s.id = "idle";
  s.clip = idle.clips.front();
  s.impact_time_s = idle.times.front();
  s.hold = true;
  s.impact_body = "chest";
  s.direction_deg = direction_deg;
  s.magnitude_ns = magnitude_ns;
  s.kind = idle.name;
  return s;
}

namespace {

struct Outcome {
  bool held = false;
  int steps = 0;
  double first_step_s = NAN, step_error_max_m = NAN, external_peak_bw = 0;
  std::string fall_reason, failure;
};

Outcome simulate(const TransitionContext& ctx, const Scenario& s) {
  Outcome o;
  try {
    const Handoff h = simulate_to_handoff(ctx, s);
    o.held = !h.fell && h.failure.empty();
    o.steps = h.steps;
    o.first_step_s = h.first_step_s;
    o.step_error_max_m = h.step_error_max_m;
    const double weight = ctx.body_mass() * std::abs(ctx.config.ragdoll.gravity);
    o.external_peak_bw = weight > 0 ? h.external.peak_n / weight : NAN;
    o.fall_reason = h.fall_reason;
    o.failure = h.failure;
  } catch (const std::exception& e) {
    o.failure = e.what();
  }
  return o;
}

nlohmann::json num(double v) { return std::isfinite(v) ? nlohmann::json(std::round(v * 1e4) / 1e4) : nlohmann::json(nullptr); }

// Held count and step figures of a group of outcomes.
nlohmann::json group_json(const std::vector<const Outcome*>& g) {
  int held = 0, steps_max = 0, stepped = 0, steps_total = 0, landed_within_3cm = 0, with_error = 0;
  double first = 0, err_max = NAN, ext_max = 0;
  std::map<std::string, int> reasons;
  for (const Outcome* o : g) {
    held += o->held;
    steps_max = std::max(steps_max, o->steps);
    steps_total += o->steps;
    if (o->steps > 0 && std::isfinite(o->first_step_s)) {
      ++stepped;
      first += o->first_step_s;
    }
    if (std::isfinite(o->step_error_max_m)) {
      ++with_error;
      landed_within_3cm += o->step_error_max_m <= 0.03;
      err_max = std::isnan(err_max) ? o->step_error_max_m : std::max(err_max, o->step_error_max_m);
    }
    ext_max = std::max(ext_max, o->external_peak_bw);
    if (!o->held) ++reasons[!o->failure.empty() ? "blew up" : o->fall_reason.empty() ? "?" : o->fall_reason];
  }
  return {{"held", held},
          {"runs", g.size()},
          {"steps_max", steps_max},
          {"steps_mean", g.empty() ? nlohmann::json(nullptr) : num(static_cast<double>(steps_total) / g.size())},
          {"first_step_s_mean", stepped ? num(first / stepped) : nlohmann::json(nullptr)},
          {"runs_with_steps", with_error},
          {"runs_every_step_within_3cm", landed_within_3cm},
          {"step_error_max_m", num(err_max)},
          {"external_peak_bw_max", num(ext_max)},
          {"falls_by_reason", reasons}};
}

// The gait phase at clip time t: both feet down, or one, early or late in its single support.
std::string gait_phase(const TransitionContext& ctx, const ClipPlayer& player, double t) {
  Ragdoll r(ctx.character, ctx.config.ragdoll);
  const int la = r.link_of_joint(ctx.character.find("left_ankle")), ra = r.link_of_joint(ctx.character.find("right_ankle"));
  auto feet = [&](double u) {
    r.set_link_states(r.states_from_poses(player.world_pose(u), nullptr, nullptr, 0));
    return std::pair<bool, bool>(foot_down(r, la), foot_down(r, ra));
  };
  const auto now = feet(t);
  if (now.first && now.second) return "double support";
  if (!now.first && !now.second) return "flight";
  const double h = 1.0 / 120.0;
  double start = t, end = t;
  while (start - h >= 0 && feet(start - h) == now && t - start < 2.0) start -= h;
  while (end + h <= player.duration() && feet(end + h) == now && end - t < 2.0) end += h;
  return (t - start) <= 0.5 * (end - start) ? "early single support" : "late single support";
}

}  // namespace

nlohmann::json run_pushes(const data::PoseDatabase& db, const std::string& data_dir, const TransitionConfig& config,
                          const PushOptions& o) {
  if (o.starts < 1) throw std::runtime_error("pushes: --starts must be >= 1");
  if (o.min_held < 1 || o.min_held > o.starts)
    throw std::runtime_error("pushes: --min-held must be in [1, --starts]");
  if (!(o.seconds > 0) || !std::isfinite(o.seconds)) throw std::runtime_error("pushes: --seconds must be > 0");
  for (double m : o.magnitudes)
    if (!std::isfinite(m) || m < 0) throw std::runtime_error("pushes: magnitudes must be finite and >= 0");
  if (o.walking) {
    for (double m : o.walk_magnitudes)
      if (!std::isfinite(m) || m < 0) {
        char got[32];
        std::snprintf(got, sizeof got, "%g", m);
        throw std::runtime_error(std::string("pushes: --walk-magnitudes must be finite and >= 0, got ") + got);
      }
    if (o.walk_times < 1) throw std::runtime_error("pushes: --walk-times must be >= 1, got " + std::to_string(o.walk_times));
  }
  TransitionConfig base = config;
  base.handoff_search_hz = 0;               // no early hand-off: balance alone decides
  base.reaction_time = o.seconds + 1.0;     // ... and no hand-off of a standing body before the end
  base.max_fall_time = o.seconds;
  TransitionConfig off = base;
  base.stepping.enabled = true;
  off.stepping.enabled = false;
  const TransitionContext with_ctx(db, data_dir, base), without_ctx(db, data_dir, off);
  // The walking baseline's third context: stepping on, root assistance off (the walker on its own).
  TransitionConfig alone = base;
  alone.assist = false;
  std::optional<TransitionContext> alone_ctx;
  if (o.walking) alone_ctx.emplace(db, data_dir, alone);

  // Every run: (context, scenario), then its outcome.
  struct Job {
    bool stepping;
    Scenario s;
    std::string group;  // standing: direction; walking: clip
    std::string phase;
    std::string direction;
    bool baseline = false;  // an unpushed walk (walking_baseline); `assisted` says which context
    bool assisted = true;
  };
  std::vector<Job> jobs;
  for (const auto& dir : o.directions) {
    const double deg = push_direction_deg(dir);
    for (double m : o.magnitudes)
      for (int k = 0; k < o.starts; ++k)
        for (bool st : {true, false}) {
          Scenario s = idle_push_scenario(deg, m);
          s.perturb_um = 2.0;
          s.perturb_seed = o.seed + static_cast<std::uint64_t>(k);
          s.id = "stand_" + dir + "_m" + std::to_string(static_cast<int>(std::round(m))) + "_s" + std::to_string(k);
          jobs.push_back({st, s, dir, "", dir});
        }
  }
  std::map<std::pair<std::string, double>, std::string> phases;  // (clip, time) -> phase
  if (o.walking)
    for (const auto& clip : o.walk_clips) {
      const ClipPlayer& player = with_ctx.player(clip);
      const double cycle = player.duration();
      for (int i = 0; i < o.walk_times; ++i) {
        // Start 0.2 s in (a clip's first frames have one-sided velocities), then evenly over one cycle.
        const double t = 0.2 + cycle * i / o.walk_times;
        phases[{clip, t}] = gait_phase(with_ctx, player, t);
        const auto walk = [&](double m, const std::string& kind, const std::string& id) {
          Scenario s;
          s.clip = clip;
          s.impact_time_s = t;
          s.impact_body = "chest";
          s.magnitude_ns = m;
          s.kind = kind;
          s.id = "walk_" + clip + "_t" + std::to_string(i) + "_" + id;
          return s;
        };
        for (const auto& dir : o.walk_directions)
          for (double m : o.walk_magnitudes)
            for (bool st : {true, false}) {
              Scenario s = walk(m, "walk-push", dir + "_m" + std::to_string(static_cast<int>(m)));
              s.direction_deg = push_direction_deg(dir);
              jobs.push_back({st, s, clip, phases[{clip, t}], dir});
            }
        // The walking baseline: the same impact time without a push, with the root assistance the pushed
        // walks get and without it. What a pushed walk can hold is bounded by what the unpushed one does.
        for (bool assisted : {true, false}) {
          Job j{true, walk(0, "walk-baseline", assisted ? "assisted" : "alone"), clip, phases[{clip, t}], "none"};
          j.baseline = true;
          j.assisted = assisted;
          jobs.push_back(j);
        }
      }
    }
  for (const auto& j : jobs) with_ctx.player(j.s.clip), without_ctx.player(j.s.clip);  // fill the clip caches first
  if (alone_ctx)
    for (const auto& j : jobs)
      if (j.baseline) alone_ctx->player(j.s.clip);

  // One thread: ODE's solver shares process-wide state (its dRand, which every Ragdoll reseeds per step).
  std::vector<Outcome> out(jobs.size());
  for (std::size_t i = 0; i < jobs.size(); ++i) {
    const Job& j = jobs[i];
    out[i] = simulate(j.baseline && !j.assisted ? *alone_ctx : j.stepping ? with_ctx : without_ctx, j.s);
    if (!o.quiet && ((i + 1) % 100 == 0 || i + 1 == jobs.size()))
      std::fprintf(stderr, "[pushes] %zu / %zu runs\n", i + 1, jobs.size());
  }

  nlohmann::json doc = {{"schema_version", 1}, {"kind", "pushes"}};
  doc["settings"] = {{"starts", o.starts}, {"min_held", o.min_held}, {"seconds", o.seconds}, {"seed", o.seed},
                     {"perturb_um", 2.0}, {"body", "chest"}, {"external_budget", config.external_budget},
                     {"magnitudes", o.magnitudes}, {"walk_magnitudes", o.walk_magnitudes}, {"walk_times", o.walk_times}};
  // Standing: per direction and magnitude, the two modes side by side; the limit = the largest
  // magnitude up to which every magnitude held in >= min_held starts.
  nlohmann::json standing = nlohmann::json::array(), limits = nlohmann::json::object();
  for (const auto& dir : o.directions) {
    std::map<bool, double> limit{{true, 0.0}, {false, 0.0}};
    std::map<bool, bool> broken{{true, false}, {false, false}};
    for (double m : o.magnitudes) {
      nlohmann::json row = {{"direction", dir}, {"magnitude_ns", m}};
      for (bool st : {true, false}) {
        std::vector<const Outcome*> g;
        for (std::size_t i = 0; i < jobs.size(); ++i)
          if (jobs[i].s.hold && jobs[i].group == dir && jobs[i].s.magnitude_ns == m && jobs[i].stepping == st) g.push_back(&out[i]);
        nlohmann::json gj = group_json(g);
        if (!broken[st] && gj["held"].get<int>() >= o.min_held) limit[st] = m;
        else broken[st] = true;
        row[st ? "stepping" : "no_stepping"] = gj;
      }
      standing.push_back(row);
    }
    limits[dir] = {{"stepping", limit[true]}, {"no_stepping", limit[false]}};
  }
  doc["standing"] = standing;
  doc["standing_limits"] = limits;
  // Walking: per direction, magnitude and gait phase.
  nlohmann::json walking = nlohmann::json::array();
  if (o.walking)
    for (const auto& dir : o.walk_directions)
      for (double m : o.walk_magnitudes)
        for (const char* ph : {"double support", "early single support", "late single support", "flight"}) {
          nlohmann::json row = {{"direction", dir}, {"magnitude_ns", m}, {"phase", ph}};
          bool any = false;
          for (bool st : {true, false}) {
            std::vector<const Outcome*> g;
            for (std::size_t i = 0; i < jobs.size(); ++i)
              if (!jobs[i].s.hold && !jobs[i].baseline && jobs[i].direction == dir && jobs[i].s.magnitude_ns == m && jobs[i].phase == ph &&
                  jobs[i].stepping == st)
                g.push_back(&out[i]);
            any = any || !g.empty();
            row[st ? "stepping" : "no_stepping"] = group_json(g);
          }
          if (any) walking.push_back(row);
        }
  doc["walking"] = walking;
  // Walking baseline: per clip, the unpushed walks held with the assistance and without it.
  nlohmann::json baseline = nlohmann::json::array();
  if (o.walking)
    for (const auto& clip : o.walk_clips) {
      nlohmann::json row = {{"clip", clip}};
      for (bool assisted : {true, false}) {
        std::vector<const Outcome*> g;
        for (std::size_t i = 0; i < jobs.size(); ++i)
          if (jobs[i].baseline && jobs[i].group == clip && jobs[i].assisted == assisted) g.push_back(&out[i]);
        row[assisted ? "assisted" : "unassisted"] = group_json(g);
      }
      baseline.push_back(row);
    }
  doc["walking_baseline"] = baseline;
  return doc;
}

}  // namespace posebench::pipeline
