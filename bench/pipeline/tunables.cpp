#include "bench/pipeline/tunables.h"
#include "bench/pipeline/number_text.h"

#include <cmath>
#include <stdexcept>

namespace posebench::pipeline {

namespace {
#define POSEBENCH_FIELD(expr) [](TransitionConfig& c) -> double& { return c.expr; }
}  // namespace

const std::vector<Tunable>& tunables() {
  static const std::vector<Tunable> table = {
      {"handoff_dist", "feature units", "hand off at the first search whose match is this close (no docking)", 0, 100, POSEBENCH_FIELD(handoff_dist)},
      {"docking_handoff_dist", "feature units", "the same with --docking", 0, 100, POSEBENCH_FIELD(docking_handoff_dist)},
      {"handoff_min_time", "s", "no hand-off earlier than this after the impact", 0, 10, POSEBENCH_FIELD(handoff_min_time)},
      {"reaction_time", "s", "a still-balanced body is handed off at the latest this long after the impact", 0, 10, POSEBENCH_FIELD(reaction_time)},
      {"settle_time", "s", "the settle controller's time budget", 0, 10, POSEBENCH_FIELD(settle_time)},
      {"settle_patience", "s", "settling ends after this long without getting closer", 0, 10, POSEBENCH_FIELD(settle_patience)},
      {"settle_tolerance_cm", "cm", "settling ends once this close to the matched frame", 0, 100, POSEBENCH_FIELD(settle_tolerance_cm)},
      {"blend_time", "s", "the blend from the settled pose into mocap", 1.0 / 60.0, 5, POSEBENCH_FIELD(blend_time)},
      {"docking_kf", "1/s²", "docking spring stiffness (--docking)", 0, 1e4, POSEBENCH_FIELD(docking_gains.kf)},
      {"docking_bf", "1/s", "docking spring damping (--docking)", 0, 1e3, POSEBENCH_FIELD(docking_gains.bf)},
      {"assist_kf", "1/s²", "root assistance stiffness while tracking", 0, 1e4, POSEBENCH_FIELD(assist_gains.kf)},
      {"assist_bf", "1/s", "root assistance damping while tracking", 0, 1e3, POSEBENCH_FIELD(assist_gains.bf)},
      {"assist_release_cp_m", "m", "the assistance lets go while the capture point is this far from the clip's", 0, 10, POSEBENCH_FIELD(assist_release_cp_m)},
      {"capture_point_persist_s", "s", "how long the capture-point test must fail before it is a fall", 0, 10, POSEBENCH_FIELD(capture_point_persist_s)},
      {"tracking_scale", "", "PD gain scale while tracking the clip after the impact", 0, 100, POSEBENCH_FIELD(tracking_scale)},
      {"foot_lock_release_s", "s", "a released foot lock's offset fades over this much clip time in the air", 1.0 / 60.0, 5, POSEBENCH_FIELD(foot_lock_release_s)},
      {"step_trigger_margin_m", "m", "a step is considered once the capture point is this far outside the support", 0, 1, POSEBENCH_FIELD(stepping.trigger_margin_m)},
      {"step_trigger_deviation_m", "m", "... and this far from an idle reference's capture point", 0, 2, POSEBENCH_FIELD(stepping.trigger_deviation_m)},
      {"step_moving_deviation_m", "m", "... or from a moving clip's", 0, 5, POSEBENCH_FIELD(stepping.moving_trigger_deviation_m)},
      {"step_max_reach_m", "m", "the farthest step from the stance ankle (farther: a fall)", 0.05, 1.5, POSEBENCH_FIELD(stepping.max_reach_m)},
      {"step_min_width_m", "m", "lateral distance a step keeps from the stance ankle", 0, 0.5, POSEBENCH_FIELD(stepping.min_width_m)},
      {"step_target_offset_m", "m", "a step lands this far beyond the predicted capture point", -0.5, 0.5, POSEBENCH_FIELD(stepping.target_offset_m)},
      {"step_swing_time_s", "s", "the planned swing of one step", 0.05, 2, POSEBENCH_FIELD(stepping.swing_time_s)},
      {"step_lift_m", "m", "the swing ankle's lift at mid-swing", 0, 0.5, POSEBENCH_FIELD(stepping.lift_m)},
      {"step_double_support_s", "s", "time on both feet before the capture point is judged again", 0, 2, POSEBENCH_FIELD(stepping.double_support_s)},
      {"step_swing_gain_scale", "", "PD gain scale on the swinging leg", 0.1, 10, POSEBENCH_FIELD(stepping.swing_gain_scale)},
      {"step_fall_reach_m", "m", "a step target farther than this from the stance ankle at the trigger is a fall", 0.05, 3, POSEBENCH_FIELD(stepping.fall_reach_m)},
      {"step_foot_kp", "1/s²", "the swing ankle's virtual spring stiffness (per kg of leg)", 0, 1e4, POSEBENCH_FIELD(stepping.foot_kp)},
      {"step_foot_kd", "1/s", "the swing ankle's virtual spring damping (per kg of leg)", 0, 1e3, POSEBENCH_FIELD(stepping.foot_kd)},
      {"step_foot_force_cap", "× leg weight", "the swing ankle's virtual spring's largest force", 0, 100, POSEBENCH_FIELD(stepping.foot_force_cap)},
      {"step_touchdown_after", "", "fraction of the swing from which a foot down is a touchdown", 0, 1.5, POSEBENCH_FIELD(stepping.touchdown_after)},
      {"step_replan_until", "", "fraction of the swing after which the landing target is held", 0, 1, POSEBENCH_FIELD(stepping.replan_until)},
  };
  return table;
}

#undef POSEBENCH_FIELD

void set_tunable(TransitionConfig& cfg, const std::string& name, double value) {
  for (const Tunable& t : tunables()) {
    if (name != t.name) continue;
    if (!std::isfinite(value) || value < t.min || value > t.max)
      throw std::runtime_error("transitions: tunable " + name + " must be a finite number in [" + std::to_string(t.min) +
                               ", " + std::to_string(t.max) + "] (got " + std::to_string(value) + ")");
    t.ref(cfg) = value;
    return;
  }
  std::string known;
  for (const Tunable& t : tunables()) known += (known.empty() ? "" : ", ") + std::string(t.name);
  throw std::runtime_error("transitions: unknown tunable \"" + name + "\" (known: " + known + ")");
}

void set_tunable(TransitionConfig& cfg, const std::string& assignment, const std::string& what) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0)
    throw std::runtime_error("transitions: " + what + ": expected NAME=VALUE, got \"" + assignment + "\"");
  const std::string name = assignment.substr(0, eq), text = assignment.substr(eq + 1);
  const double value = number_of(text);
  if (std::isnan(value))
    throw std::runtime_error("transitions: " + what + ": " + name + " needs a number, got \"" + text + "\"");
  set_tunable(cfg, name, value);
}

nlohmann::json tunables_json(const TransitionConfig& cfg) {
  TransitionConfig c = cfg;
  nlohmann::json out = nlohmann::json::object();
  for (const Tunable& t : tunables()) out[t.name] = t.ref(c);
  return out;
}

}  // namespace posebench::pipeline
