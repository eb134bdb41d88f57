#include "bench/pipeline/scores.h"

#include <cmath>
#include <cstdio>

namespace posebench::pipeline {

namespace {

nlohmann::json num_or_null(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }

std::string two_decimals(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.2f", v);
  return b;
}

// A score's field, as a row's value reader.
template <double ScenarioResult::*Field>
double field(const ScenarioResult& r) {
  return r.*Field;
}

}  // namespace

const ScoreTable& transition_scores() {
  static const ScoreTable table = {
      {"settle_residual_cm", "cm", "settle residual", Better::lower, 0.1,
       [](const TransitionConfig& c) { return c.success_residual_cm; }, "", field<&ScenarioResult::settle_residual_cm>},
      {"blend_jump_cm", "cm", "jump into mocap", Better::lower, 0.1, nullptr, "", field<&ScenarioResult::blend_jump_cm>},
      {"foot_skate_cm", "cm", "foot skate", Better::lower, 0.1, [](const TransitionConfig& c) { return c.max_skate_cm; },
       "", field<&ScenarioResult::foot_skate_cm>},
      {"jerk_ratio", "", "jerk ratio", Better::lower, 0.01, [](const TransitionConfig& c) { return c.max_jerk_ratio; },
       "", field<&ScenarioResult::jerk_ratio>},
      {"time_to_mocap_s", "s", "time to mocap", Better::lower, 0.01, nullptr, "", field<&ScenarioResult::time_to_mocap_s>},
      {"settle_path_m", "m", "settle path", Better::lower, 0.001, nullptr, "", field<&ScenarioResult::settle_path_m>},
      {"penetration_cm", "cm", "penetration", Better::lower, 0.1,
       [](const TransitionConfig& c) { return c.max_penetration_cm; }, "simulated ground penetration",
       field<&ScenarioResult::penetration_cm>},
      {"root_velocity_jump_mps", "m/s", "root velocity jump", Better::lower, 0.01,
       [](const TransitionConfig& c) { return c.max_root_velocity_jump_mps; }, "",
       field<&ScenarioResult::root_velocity_jump_mps>},
      {"float_s", "s", "floating", Better::lower, 1.0 / 60.0, [](const TransitionConfig& c) { return c.max_float_s; },
       "", field<&ScenarioResult::float_s>},
      {"hold_s", "s", "standing still", Better::lower, 1.0 / 60.0, nullptr, "", field<&ScenarioResult::hold_s>},
      {"external_work_j", "J", "external work", Better::lower, 0.1, nullptr, "",
       [](const ScenarioResult& r) { return r.external_work_j(); }, true},
      {"external_peak_bw", "× body weight", "external force, peak", Better::lower, 0.01, nullptr, "",
       [](const ScenarioResult& r) { return r.external_peak_bw(); }, true},
      {"external_impulse_ns", "N·s", "external impulse, horizontal", Better::lower, 0.1, nullptr, "",
       [](const ScenarioResult& r) { return r.external_impulse_ns(); }, true},
      {"external_up_impulse_ns", "N·s", "external impulse, upward", Better::lower, 0.1, nullptr, "",
       [](const ScenarioResult& r) { return r.external_up_impulse_ns(); }, true},
      {"external_oppose_ratio", "", "external impulse against the hit ÷ hit", Better::lower, 0.01, nullptr, "",
       [](const ScenarioResult& r) { return r.external_oppose_ratio(); }, true},
      {"assist_peak_n", "N", "root assistance, peak", Better::lower, 1.0, nullptr, "",
       [](const ScenarioResult& r) { return r.assist_peak_n(); }, true},
  };
  return table;
}

void judge(const TransitionConfig& config, ScenarioResult& res, const ScoreTable& table) {
  auto fail = [&](const std::string& why) { res.failures.push_back(why); };
  for (const auto& s : table) {
    if (!s.threshold) continue;
    const double v = s.value(res), limit = s.threshold(config);
    const bool ok = s.better == Better::lower ? v <= limit : v >= limit;  // NaN fails either way
    if (ok) continue;
    const std::string unit = s.unit.empty() ? "" : " " + s.unit;
    fail((s.failure_name.empty() ? s.label : s.failure_name) + " " + two_decimals(v) + unit +
         (s.better == Better::lower ? " over " : " under ") + two_decimals(limit) + unit);
  }
  if (res.fell && res.scenario.kind != "fall") fail("fell where no fall was expected (" + res.fall_reason + ")");
  if (!std::isfinite(res.time_to_mocap_s)) fail("not back on mocap");
  if (res.failure_reason.empty() && !res.failures.empty()) res.failure_reason = res.failures.front();
  res.success = res.failures.empty() && res.failure_reason.empty();
}

nlohmann::json record_json(const ScenarioResult& r, const ScoreTable& table) {
  nlohmann::json j = {{"method", r.method},
                      {"scenario_id", r.scenario.id},
                      {"clip", r.scenario.clip},
                      {"impact_time_s", r.scenario.impact_time_s},
                      {"impact_body", r.scenario.impact_body},
                      {"direction_deg", r.scenario.direction_deg},
                      {"magnitude_ns", r.scenario.magnitude_ns},
                      {"latency_us", num_or_null(r.latency_us)},
                      {"match_dist", num_or_null(r.match_dist)},
                      {"match_ratio", num_or_null(r.match_ratio)},
                      {"matched_clip", r.matched_clip},
                      {"matched_frame", r.matched_frame},
                      {"root_velocity_mismatch_mps", num_or_null(r.root_velocity_mismatch_mps)},
                      {"reranked", r.reranked},
                      {"penetration_all_cm", num_or_null(r.penetration_all_cm)},
                      {"handoff_reason", r.handoff_reason},
                      {"handoff_exact_dist", num_or_null(r.handoff_exact_dist)},
                      {"handoff_delay_frames", r.handoff_delay_frames},
                      {"settled", r.settled},
                      {"kind", r.scenario.kind},
                      {"hold", r.scenario.hold},
                      {"fell", r.fell},
                      {"fall_time_s", num_or_null(r.fall_time_s)},
                      {"fall_reason", r.fall_reason},
                      {"rest_detected", r.rest_detected},
                      {"steps", r.steps},
                      {"first_step_s", num_or_null(r.first_step_s)},
                      {"step_error_max_m", num_or_null(r.step_error_max_m)},
                      {"time_to_search_s", num_or_null(r.time_to_search_s)},
                      {"success", r.success},
                      {"failure_reason", r.failure_reason},
                      {"failures", r.failures},
                      {"sim_seconds", r.sim_seconds}};
  for (const auto& s : table) j[s.name] = num_or_null(s.value(r));
  return j;
}

nlohmann::json ScenarioResult::to_json() const { return record_json(*this, transition_scores()); }

double ScenarioResult::external_oppose_ratio() const {
  const Eigen::Vector3d hit(hit_impulse.x(), 0.0, hit_impulse.z());
  if (!(hit.norm() > 0)) return NAN;
  return -external.impulse.dot(hit.normalized()) / hit_impulse.norm();
}

nlohmann::json scores_json(const TransitionConfig& config, const ScoreTable& table) {
  nlohmann::json out = nlohmann::json::array();
  for (const auto& s : table)
    out.push_back({{"name", s.name}, {"unit", s.unit}, {"label", s.label},
                   {"better", s.better == Better::lower ? "lower" : "higher"}, {"tie", s.tie},
                   {"threshold", s.threshold ? num_or_null(s.threshold(config)) : nlohmann::json(nullptr)}});
  return out;
}

namespace {

double round4(double v) { return std::round(v * 1e4) / 1e4; }
nlohmann::json r4_or_null(double v) { return std::isfinite(v) ? nlohmann::json(round4(v)) : nlohmann::json(nullptr); }

// Per frame of a root track: its velocity (forward difference to the next frame; null for the last and
// where unknown) and height, and the lowest points given.
nlohmann::json track_json(const std::vector<Eigen::Vector3d>& root, const std::vector<double>& lowest, double fps) {
  nlohmann::json v = nlohmann::json::array(), h = nlohmann::json::array(), low = nlohmann::json::array();
  for (std::size_t i = 0; i < root.size(); ++i) {
    const Eigen::Vector3d d = i + 1 < root.size() ? Eigen::Vector3d((root[i + 1] - root[i]) * fps)
                                                  : Eigen::Vector3d::Constant(NAN);
    v.push_back(d.allFinite() ? nlohmann::json({round4(d.x()), round4(d.y()), round4(d.z())}) : nlohmann::json(nullptr));
    h.push_back(r4_or_null(root[i].y()));
    low.push_back(r4_or_null(i < lowest.size() ? lowest[i] : NAN));
  }
  return {{"root_velocity", v}, {"root_height", h}, {"lowest", low}};
}

}  // namespace

nlohmann::json trace_json(const ScenarioResult& r, double fps) {
  nlohmann::json joints = nlohmann::json::array();
  for (auto n : data::canonical_joint_names()) joints.push_back(std::string(n));
  nlohmann::json phases = nlohmann::json::array();
  for (const auto& [name, start] : r.trace.phases) phases.push_back({{"name", name}, {"start_frame", start}});
  nlohmann::json frames = nlohmann::json::array();
  for (const auto& f : r.trace.frames) {
    nlohmann::json row = nlohmann::json::array();
    for (const auto& p : f) row.push_back({std::round(p.x() * 1e4) / 1e4, std::round(p.y() * 1e4) / 1e4, std::round(p.z() * 1e4) / 1e4});
    frames.push_back(std::move(row));
  }
  std::vector<Eigen::Vector3d> root;
  for (const auto& f : r.trace.frames) root.push_back(f[data::kRoot]);
  // The balance layer per frame (null outside the simulation up to the hand-off): capture point (x, z),
  // feet down (left, right), a swinging step's planned ankle landing point (x, y, z).
  nlohmann::json cp = nlohmann::json::array(), feet = nlohmann::json::array(), step = nlohmann::json::array();
  const Trace& t = r.trace;
  for (std::size_t i = 0; i < t.frames.size(); ++i) {
    const bool known = i < t.capture_point.size() && t.capture_point[i].allFinite();
    cp.push_back(known ? nlohmann::json({round4(t.capture_point[i].x()), round4(t.capture_point[i].y())}) : nlohmann::json(nullptr));
    feet.push_back(known && i < t.feet_down.size() ? nlohmann::json({t.feet_down[i][0], t.feet_down[i][1]}) : nlohmann::json(nullptr));
    const bool target = i < t.step_target.size() && t.step_target[i].allFinite();
    step.push_back(target ? nlohmann::json({round4(t.step_target[i].x()), round4(t.step_target[i].y()), round4(t.step_target[i].z())})
                          : nlohmann::json(nullptr));
  }
  return {{"schema_version", 2}, {"kind", "transition-trace"}, {"method", r.method}, {"scenario_id", r.scenario.id},
          {"fps", fps},          {"joints", joints},             {"phases", phases},  {"frames", frames},
          {"body", track_json(root, r.trace.lowest, fps)},
          {"clip", track_json(r.trace.clip_root, r.trace.clip_lowest, fps)},
          {"balance", {{"capture_point", cp}, {"feet_down", feet}, {"step_target", step}, {"steps", r.steps}}}};
}

}  // namespace posebench::pipeline
