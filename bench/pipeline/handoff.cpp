#include "bench/pipeline/handoff.h"

#include <algorithm>
#include <cmath>
#include <ctime>
#include <limits>
#include <optional>
#include <random>
#include <stdexcept>

#include "bench/pipeline/targets.h"

namespace posebench::pipeline {

using Eigen::Quaterniond;
using Eigen::Vector3d;

namespace {

Quaterniond body_heading(const CanonPose& c) {
  const data::AlignFrame a = data::align_frame(c.data());
  return Quaterniond(Eigen::AngleAxisd(a.yaw, Vector3d::UnitY()));
}

// The scenario's impact: the link hit and the impulse (world, N·s): horizontal, relative to the
// character's facing, scaled by push_scale.
std::pair<int, Vector3d> impulse_of(const TransitionContext& ctx, const Scenario& s, const Ragdoll& r,
                                    const CanonPose& start) {
  const Vector3d facing = body_heading(start) * Vector3d::UnitZ();
  const Vector3d dir = Quaterniond(Eigen::AngleAxisd(s.direction_deg * M_PI / 180.0, Vector3d::UnitY())) * facing;
  int body_joint = 0;
  if (s.impact_body == "chest") body_joint = ctx.character.find("chest");
  else if (s.impact_body == "head") body_joint = ctx.character.find("neck");
  else if (s.impact_body == "pelvis") body_joint = 0;
  else if (s.impact_body == "left_upper_arm") body_joint = ctx.character.find("left_shoulder");
  else if (s.impact_body == "right_upper_arm") body_joint = ctx.character.find("right_shoulder");
  else
    throw std::runtime_error("transitions: unknown impact body '" + s.impact_body +
                             "' (chest, head, pelvis, left_upper_arm, right_upper_arm)");
  return {r.link_of_joint(body_joint), dir * (s.magnitude_ns * ctx.config.push_scale)};
}

// The simulation from the impact to the hand-off request. run() steps it; each step tracks (or falls),
// and once per trace frame decide() takes the decisions: loss of balance, rest, and the request.
class HandoffSim {
 public:
  HandoffSim(const TransitionContext& ctx, const Scenario& s, const HandoffSearch& search, Handoff& out)
      : ctx_(ctx), cfg_(ctx.config), s_(s), player_(ctx.player(s.clip)), search_(search), out_(out),
        r_(ctx.character, cfg_.ragdoll) {
    t0_ = std::clamp(s.impact_time_s, 0.0, player_.duration());
    if (s.hold) held_ = held_pose(ctx, player_, t0_);
    h_ = player_.clip().frame_time;
  }
  void run();

 private:
  void lead_in();
  void place_at_impact();
  bool decide(long long step, double t, const BalanceState& bal, const PoseTarget& target);
  bool close_match(long long step, double t);
  std::vector<float> query_now() const;
  double search_distance(const std::vector<float>& q) const {
    return search_.distance ? search_.distance(q) : exact_best(ctx_, q);
  }
  void fall_control(const PdController& pd, double t);
  void track(const PdController& pd, const PoseTarget& target, const BalanceState& bal, const std::vector<double>& gain_scale,
             const data::WorldPose& ref_pose, const data::WorldPose& ref_before, const data::WorldPose& ref_after);
  bool stepping() const { return stepper_ && stepper_->state().active; }
  void conclude();

  const TransitionContext& ctx_;
  const TransitionConfig& cfg_;
  const Scenario& s_;
  const ClipPlayer& player_;
  const HandoffSearch& search_;
  Handoff& out_;
  Ragdoll r_;
  HeldPose held_;
  double t0_ = 0, h_ = 0;
  double lowest_ = std::numeric_limits<double>::infinity(), lowest_sim_ = std::numeric_limits<double>::infinity();
  double placed_ = 0, dt_ = 0, weight_ = 0;
  std::optional<ExternalForces> external_;  // from run(), once the body's weight and the step are known
  std::optional<StepController> stepper_;   // capture-point stepping (TransitionConfig::stepping)
  int body_link_ = 0;
  Vector3d impulse_ = Vector3d::Zero();
  std::clock_t cpu0_ = 0;
  int per_frame_ = 1, search_every_ = 0;
  bool searched_last_ = false, fell_ = false, landed_ = false;
  double fall_at_ = 0, rest_for_ = 0, cp_out_for_ = 0;
  PoseTarget frozen_;  // the targets at fall onset
  // A search whose answer has not arrived yet: the step it arrives at, the pose asked about, and
  // whether the answer is close enough to hand off.
  struct InFlight {
    long long arrives = 0;
    std::vector<float> query;
    bool close = false;
  };
  std::optional<InFlight> in_flight_, request_;  // a 30 Hz search; the hand-off request's
  std::optional<std::vector<float>> decided_query_;  // the pose the deciding answer was asked about
};

// The pose searched now (a window of the stream's last poses when window > 1).
std::vector<float> HandoffSim::query_now() const {
  return cfg_.window > 1 ? window_query(ctx_, out_.stream) : features_of(ctx_, r_);
}

// Lead-in mocap for the trace (and the lowest point the data itself reaches there).
void HandoffSim::lead_in() {
  const double fps = cfg_.fps;
  out_.trace.phase("mocap");
  const int lead = static_cast<int>(std::round(cfg_.lead_in * fps));
  for (int k = lead; k > 0; --k) {
    const data::WorldPose w = s_.hold ? held_.world : player_.world_pose(std::max(0.0, t0_ - k / fps));
    r_.set_link_states(r_.states_from_poses(w, nullptr, nullptr, 0));
    const double low = r_.lowest_point();
    out_.trace.add(canonical(w, ctx_.map), low);
    lowest_ = std::min(lowest_, low);
  }
}

// The ragdoll on the impact frame with its velocities (none when held), and the impact.
void HandoffSim::place_at_impact() {
  const double h = h_, t0 = t0_;
  const data::WorldPose pose = s_.hold ? held_.world : player_.world_pose(t0), before = player_.world_pose(std::max(0.0, t0 - h)),
                        after = player_.world_pose(t0 + h);
  if (s_.hold) {
    r_.set_link_states(r_.states_from_poses(pose, nullptr, nullptr, 0));
  } else
    r_.set_link_states(r_.states_from_poses(pose, t0 >= h ? &before : nullptr, &after, h));
  if (cfg_.stepping.enabled) {
    stepper_.emplace(r_, ctx_.character.skeleton(), cfg_.stepping);
    if (s_.hold) stepper_->set_stance(r_);
  }
  if (s_.perturb_um > 0) {
    // Own draw from mt19937_64's raw output (the same on every standard library).
    std::vector<LinkState> st = r_.link_states();
    std::mt19937_64 rng(s_.perturb_seed);
    for (auto& l : st)
      for (int k = 0; k < 3; ++k)
        l.position[k] += s_.perturb_um * 1e-6 * (2.0 * static_cast<double>(rng() >> 11) / 9007199254740992.0 - 1.0);
    r_.set_link_states(st);
  }
  std::tie(body_link_, impulse_) = impulse_of(ctx_, s_, r_, canonical(pose, ctx_.map));
}

void HandoffSim::run() {
  lead_in();
  place_at_impact();
  cpu0_ = std::clock();
  // The mocap frame the ragdoll starts from may already sink into the ground (DeepMimic's feet do, by a
  // few cm); the solver pushes that out within a few steps. Penetration the simulation adds is what
  // counts against it, so depths up to the placement's own are not charged to the simulation.
  placed_ = std::min(0.0, r_.lowest_point());
  const double dt = dt_ = cfg_.ragdoll.time_step;
  weight_ = r_.total_mass() * std::abs(cfg_.ragdoll.gravity);
  external_.emplace(cfg_.external_budget, weight_, dt);
  out_.hit_impulse = impulse_;
  PdController pd(r_, cfg_.pd);
  out_.trace.phase("simulation");
  per_frame_ = std::max(1, static_cast<int>(std::round(1.0 / (cfg_.fps * dt))));
  // Exact searches at handoff_search_hz, on trace-frame steps (a multiple of per_frame).
  search_every_ =
      cfg_.handoff_search_hz > 0
          ? per_frame_ * std::max(1, static_cast<int>(std::round(1.0 / (cfg_.handoff_search_hz * dt * per_frame_))))
          : 0;
  const double h = h_;
  for (long long step = 0;; ++step) {
    const double t = step * dt;
    const double tr = s_.hold ? t0_ : t0_ + t;  // the reference: the clip played on from the impact, or held there
    const data::WorldPose ref_pose = s_.hold ? held_.world : player_.world_pose(tr);
    const data::WorldPose ref_before = player_.world_pose(std::max(0.0, tr - h)), ref_after = player_.world_pose(tr + h);
    const bool moving = !s_.hold;
    external_->next_step();
    PoseTarget target = s_.hold ? held_.target : clip_target(ctx_, player_, tr);
    BalanceState bal;
    std::vector<double> gain_scale;
    if (!fell_) {
      const BalanceReference ref = balance_reference(r_, ref_pose, moving ? &ref_before : nullptr,
                                                     moving ? &ref_after : nullptr, h);
      BalanceGains bg = cfg_.balance;
      // In gait the capture point leaves the support polygon every step and the lagging ragdoll's
      // differs from the clip's by tens of cm, so for moving clips only a gross deviation counts.
      if (moving) bg.cp_deviation = cfg_.moving_cp_deviation;
      const StepState st = stepper_ ? stepper_->update(r_, ref, moving, t, target, gain_scale) : StepState{};
      bal = apply_balance(r_, pd, ref, target, bg, st.swinging ? st.swing_ankle : -1);
      // A capture point a step is catching is no loss of balance (the tilt and sink tests still are).
      if (st.active && bal.lost && bal.why == "capture point") {
        bal.lost = false;
        bal.why.clear();
      }
    }
    if (step % per_frame_ == 0 && decide(step, t, bal, target)) break;
    if (fell_) fall_control(pd, t);
    else track(pd, target, bal, gain_scale, ref_pose, ref_before, ref_after);
    if (step == 0 && impulse_.norm() > 0) r_.add_link_force_at_com(body_link_, impulse_ / dt);
    r_.step();
    lowest_sim_ = std::min(lowest_sim_, r_.lowest_point());
    if (step % 10 == 9) {
      const std::string bad = r_.check_state();
      if (!bad.empty()) {
        out_.failure = bad + " at " + std::to_string(t) + " s after impact";
        break;
      }
    }
  }
  conclude();
}

// Decisions once per trace frame: loss of balance (BalanceController's tests), rest, and the
// transition request. True: hand off now.
bool HandoffSim::decide(long long step, double t, const BalanceState& bal, const PoseTarget& target) {
  const int per_frame = per_frame_;
  const double dt = dt_;
  out_.trace.add(canonical_of(ctx_, r_), r_.lowest_point());
  {
    const SupportState sup = support_state(r_, stepper_ ? stepper_->state().swing_ankle : -1);
    out_.trace.balance(sup.capture_point, sup.left_down, sup.right_down,
                       stepper_ && stepper_->state().swinging ? stepper_->state().target : Vector3d::Constant(NAN));
  }
  // A capture point outside the support polygon is a fall only once it has stayed out for
  // capture_point_persist_s: right after a push it always is, and the hip strategy and the
  // virtual force bring a recoverable one back within a few frames.
  cp_out_for_ = bal.lost && bal.why == "capture point" ? cp_out_for_ + per_frame * dt : 0.0;
  if (!fell_ && bal.lost && (bal.why != "capture point" || cp_out_for_ >= cfg_.capture_point_persist_s - 1e-9)) {
    fell_ = true;
    fall_at_ = t;
    out_.fall_reason = bal.why;
    frozen_ = target;
    frozen_.torque.clear();
    frozen_.velocity.clear();  // frozen targets hold still
  }
  rest_for_ = r_.kinetic_energy() < cfg_.rest_energy_j ? rest_for_ + per_frame * dt : 0.0;
  bool close = close_match(step, t);
  if (close && stepper_ && stepper_->state().swinging) {
    // Not in the middle of a step: the matched frame's legs are not the swing's, and the settle (which
    // does not step) would drop the foot where it is. The next search after touchdown decides.
    close = false;
    decided_query_.reset();
  }
  if (request_) return step >= request_->arrives;  // the request is out: hand off when it answers
  // Not while the capture-point test is failing: a body still deciding whether it falls is
  // handed off once it has caught itself, or falls.
  // Nor while a step is under way: the body is handed off standing on its feet.
  const bool asap = !fell_ && t >= cfg_.reaction_time && cp_out_for_ == 0.0 && !stepping();
  const bool rested = fell_ && rest_for_ >= cfg_.rest_hold;
  out_.rest_detected = rested;
  if (close || asap || rested || t >= cfg_.max_fall_time) {
    out_.reason = close ? "close match" : asap ? "reaction time" : rested ? "rest" : "time cap";
    out_.delay_frames = search_.delay_frames;
    if (close || search_.delay_frames <= 0) return true;
    // The request's own search (it replaces one still out): the simulation runs on until it answers.
    in_flight_.reset();
    request_ = InFlight{step + static_cast<long long>(search_.delay_frames) * per_frame_, query_now(), false};
    decided_query_ = request_->query;
  }
  return false;
}

// The searches at handoff_search_hz: the pose joins the stream, and from handoff_min_time on the
// searcher is asked (when no search of its is out); an answer within handoff_dist_used() is a
// hand-off once it arrives. True: an answer that hands off arrived now.
bool HandoffSim::close_match(long long step, double t) {
  searched_last_ = false;
  bool arrived_close = false;
  if (in_flight_ && step >= in_flight_->arrives) {
    arrived_close = in_flight_->close;
    if (arrived_close) decided_query_ = in_flight_->query;
    in_flight_.reset();
  }
  if (search_every_ <= 0 || step % search_every_ != 0) return arrived_close;
  const std::vector<float> q = features_of(ctx_, r_);
  out_.stream.insert(out_.stream.end(), q.begin(), q.end());
  searched_last_ = true;
  if (arrived_close || in_flight_ || request_ || t < cfg_.handoff_min_time - 1e-9) return arrived_close;
  bool finite = true;
  for (float v : q) finite = finite && std::isfinite(v);
  if (!finite) return false;
  InFlight asked{step + static_cast<long long>(search_.delay_frames) * per_frame_, query_now(), false};
  asked.close = search_distance(asked.query) <= cfg_.handoff_dist_used();
  if (search_.delay_frames > 0) {
    in_flight_ = std::move(asked);
    return false;
  }
  if (asked.close) decided_query_ = std::move(asked.query);
  return decided_query_.has_value();
}

// Targets frozen at the onset, blending into a protective crouch; the arms reach for the ground.
void HandoffSim::fall_control(const PdController& pd, double t) {
  if (!landed_ && (r_.com().y() < cfg_.landed_com_height || t - fall_at_ > cfg_.max_reach_time)) {
    // Down (or long enough): stop reaching and hold whatever pose the body landed in, so the PD
    // acts as a damper and the body comes to rest instead of jittering under the reaching arms.
    landed_ = true;
    frozen_ = current_target(ctx_, r_, player_);
  }
  PoseTarget ft = frozen_;
  if (landed_) {
    pd.apply(r_, ft, std::vector<double>(ctx_.character.size(), cfg_.fall.body_scale));
  } else {
    protective_pose(ctx_.character, ft, (t - fall_at_) / std::max(cfg_.fall.protective_blend_s, 1e-6));
    const FallReaction fr = fall_reaction(r_, ft, cfg_.fall);
    pd.apply(r_, ft, fr.scale);
  }
}

// Tracking the clip, with the capped root assistance.
void HandoffSim::track(const PdController& pd, const PoseTarget& target, const BalanceState& bal,
                       const std::vector<double>& gain_scale, const data::WorldPose& ref_pose,
                       const data::WorldPose& ref_before, const data::WorldPose& ref_after) {
  std::vector<double> scale(ctx_.character.size(), cfg_.tracking_scale);
  for (std::size_t j = 0; j < gain_scale.size() && j < scale.size(); ++j) scale[j] *= gain_scale[j];
  pd.apply(r_, target, scale);
  // Assistance helps tracking, not resisting a push: it lets go while the capture point is out,
  // so a body knocked off balance falls as it would (the fall kind keeps its falls).
  // ... and while a push has carried the capture point far from the clip's (its momentum is the
  // push's, not a tracking error).
  // ... and while the character steps: the step is its own doing, not assistance's.
  if (cfg_.assist && !s_.hold && cp_out_for_ == 0.0 && !stepping() && bal.cp_error.norm() <= cfg_.assist_release_cp_m) {
    external_->dock(r_, r_.states_from_poses(ref_pose, &ref_before, &ref_after, h_), cfg_.assist_gains,
                    out_.external, true);
  }
}

// The hand-off's state, query, exact distance and the simulation's totals.
void HandoffSim::conclude() {
  out_.fell = fell_;
  if (stepper_) {
    out_.steps = stepper_->steps();
    out_.first_step_s = stepper_->first_step_s();
    out_.step_records = stepper_->landed();
    for (const auto& st : stepper_->landed())
      out_.step_error_max_m = std::isnan(out_.step_error_max_m) ? st.error_m() : std::max(out_.step_error_max_m, st.error_m());
  }
  out_.fall_time = fell_ ? fall_at_ : NAN;
  out_.time_since_impact = r_.time();
  out_.sim_seconds = r_.time();
  out_.penetration = std::min({0.0, lowest_, lowest_sim_});
  out_.sim_penetration = lowest_sim_ < placed_ - 0.005 ? std::min(0.0, lowest_sim_) : 0.0;
  out_.cpu_s = static_cast<double>(std::clock() - cpu0_) / CLOCKS_PER_SEC;
  if (!out_.failure.empty()) return;
  out_.state = r_.link_states();
  const std::vector<float> now = features_of(ctx_, r_);
  if (!searched_last_) out_.stream.insert(out_.stream.end(), now.begin(), now.end());
  out_.query = decided_query_ ? *decided_query_ : cfg_.window > 1 ? window_query(ctx_, out_.stream) : now;
  for (float v : out_.query)
    if (!std::isfinite(v)) {
      out_.failure = "non-finite query features";
      return;
    }
  out_.exact_dist = exact_best(ctx_, out_.query);
}

}  // namespace

Handoff simulate_to_handoff(const TransitionContext& ctx, const Scenario& s, const HandoffSearch& search) {
  Handoff out;
  HandoffSim sim(ctx, s, search, out);
  sim.run();
  return out;
}

Handoff handoff_from_mocap(const TransitionContext& ctx, const std::string& clip, double time) {
  const ClipPlayer& player = ctx.player(clip);
  Ragdoll r(ctx.character, ctx.config.ragdoll);
  const double h = player.clip().frame_time;
  const data::WorldPose pose = player.world_pose(time), before = player.world_pose(std::max(0.0, time - h)),
                        after = player.world_pose(time + h);
  r.set_link_states(r.states_from_poses(pose, time >= h ? &before : nullptr, &after, h));
  Handoff out;
  out.state = r.link_states();
  if (ctx.config.window > 1) {
    Ragdoll w(ctx.character, ctx.config.ragdoll);
    for (int k = ctx.config.window - 1; k >= 1; --k) {
      const double tk = std::max(0.0, time - k / ctx.db_rate);
      const data::WorldPose p = player.world_pose(tk), b = player.world_pose(std::max(0.0, tk - h)),
                            a = player.world_pose(tk + h);
      w.set_link_states(w.states_from_poses(p, tk >= h ? &b : nullptr, &a, h));
      const std::vector<float> f = features_of(ctx, w);
      out.stream.insert(out.stream.end(), f.begin(), f.end());
    }
  }
  const std::vector<float> now = features_of(ctx, r);
  out.stream.insert(out.stream.end(), now.begin(), now.end());
  out.query = ctx.config.window > 1 ? window_query(ctx, out.stream) : now;
  out.exact_dist = exact_best(ctx, out.query);
  out.reason = "mocap state";
  out.penetration = std::min(0.0, r.lowest_point());
  out.trace.phase("mocap");
  out.trace.add(canonical(pose, ctx.map), r.lowest_point());
  return out;
}

}  // namespace posebench::pipeline
