#include "bench/pipeline/settle_blend.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>

#include "bench/pipeline/targets.h"

namespace posebench::pipeline {

namespace dm = data::deepmimic;
using Eigen::Quaterniond;
using Eigen::Vector3d;

namespace {

double mean_aligned_distance_cm(const CanonPose& a, const CanonPose& b) {
  const data::AlignFrame fa = data::align_frame(a.data()), fb = data::align_frame(b.data());
  double s = 0;
  for (int j = 0; j < data::kCanonicalJoints; ++j) s += (fa.to_local(a[j]) - fb.to_local(b[j])).norm();
  return 100.0 * s / data::kCanonicalJoints;
}

// Settling ends when the pose is within tolerance, when the time budget is spent, or when it has
// stopped getting closer (no new best for settle_patience s): holding a frame that is not statically
// balanced (a walking frame, say) only drifts further away, so blending from the closest pose wins.
// The settle is simulated ahead and hands back at the closest pose it reached: the shown motion
// ends there (the frames after it are dropped), as a game would decide by stepping a copy of the
// ragdoll. Without this the blend starts settle_patience after the best, from a pose that has
// drifted away again (a moving body held at a static frame), and an early hand-off is judged by
// that drift rather than by its match.
class Settle {
 public:
  Settle(const TransitionContext& ctx, Ragdoll& r, Match& mt, ScenarioResult& res, Penetration& pen)
      : ctx_(ctx), cfg_(ctx.config), r_(r), mt_(mt), res_(res), pen_(pen), pd_(r, ctx.config.pd),
        external_(ctx.config.external_budget, r.total_mass() * std::abs(ctx.config.ragdoll.gravity),
                  ctx.config.ragdoll.time_step) {}
  bool run();

 private:
  struct Best {
    std::vector<LinkState> state;
    double time = 0, path = 0, lowest_sim = 0, match_time = 0;
    std::size_t frames = 0;
    ExternalTally external;
  };
  Best snapshot(double path_now) const {
    return Best{r_.link_states(), r_.time(), path_now, pen_.lowest_sim, mt_.time, res_.trace.frames.size(), res_.external};
  }
  // dock_playing: the target is the matched clip playing on from the matched frame, not that frame.
  void advance(double t);
  void dock(const Placement& pl, const data::WorldPose& tw);
  void record_frame(long long step);
  void conclude();

  const TransitionContext& ctx_;
  const TransitionConfig& cfg_;
  Ragdoll& r_;
  Match& mt_;
  ScenarioResult& res_;
  Penetration& pen_;
  PdController pd_;
  ExternalForces external_;
  Ragdoll probe_{ctx_.character, ctx_.config.ragdoll};  // the target frame's lowest point (kinematic)
  double start_time_ = 0, time0_ = 0;
  CanonPose last_{};
  double path_ = 0, residual_ = 0, best_ = 0;
  long long best_step_ = 0;
  Best best_state_;
};

void Settle::advance(double t) {
  if (!cfg_.dock_playing) return;
  mt_.time = start_time_ + t;
  mt_.target = clip_target(ctx_, *mt_.player, mt_.time);
  mt_.canon = canonical(mt_.player->world_pose(mt_.time), ctx_.map);
}

// Zordan et al.'s springs toward the target frame placed at the ragdoll (`tw`), within the external budget.
void Settle::dock(const Placement& pl, const data::WorldPose& tw) {
  if (cfg_.dock_playing) {
    const double h = mt_.player->clip().frame_time;
    const data::WorldPose before = mt_.player->world_pose(std::max(0.0, mt_.time - h), pl),
                          after = mt_.player->world_pose(mt_.time + h, pl);
    external_.dock(r_, r_.states_from_poses(tw, &before, &after, h), cfg_.docking_gains, res_.external);
  } else {
    external_.dock(r_, r_.states_from_poses(tw, nullptr, nullptr, 0), cfg_.docking_gains, res_.external);
  }
}

// A trace frame: its path, residual, and whether it is the closest pose so far.
void Settle::record_frame(long long step) {
  const CanonPose c = canonical_of(ctx_, r_);
  for (int j = 0; j < data::kCanonicalJoints; ++j) path_ += (c[j] - last_[j]).norm();
  last_ = c;
  probe_.set_link_states(probe_.states_from_poses(mt_.player->world_pose(mt_.time), nullptr, nullptr, 0));
  res_.trace.add(c, r_.lowest_point(), probe_.lowest_point());
  residual_ = mean_aligned_distance_cm(c, mt_.canon);
  if (residual_ < best_ - 0.05) {
    best_ = residual_;
    best_step_ = step;
    best_state_ = snapshot(path_);
  }
}

bool Settle::run() {
  const double fps = cfg_.fps, dt = cfg_.ragdoll.time_step;
  res_.trace.phase("settle");
  const int per_frame = std::max(1, static_cast<int>(std::round(1.0 / (fps * dt))));
  const bool upright_target = mt_.target.state.root_position.y() > 0.6;
  const long long max_steps = static_cast<long long>(std::round(cfg_.settle_time / dt));
  start_time_ = mt_.time;
  last_ = canonical_of(ctx_, r_);
  residual_ = mean_aligned_distance_cm(last_, mt_.canon);
  time0_ = r_.time();
  best_state_ = snapshot(0);
  best_ = residual_;
  const long long patience = static_cast<long long>(std::round(cfg_.settle_patience / dt));
  for (long long step = 0; step < max_steps && residual_ > cfg_.settle_tolerance_cm && step - best_step_ <= patience;
       ++step) {
    // The target frame placed at the ragdoll's root position and heading: what docking pulls toward and
    // where balance takes its COM target from.
    const Placement pl = Placement::matching(data::align_frame(mt_.canon.data()), data::align_frame(canonical_of(ctx_, r_).data()));
    const data::WorldPose tw = mt_.player->world_pose(mt_.time, pl);
    external_.next_step();
    if (cfg_.docking) dock(pl, tw);
    PoseTarget goal = mt_.target;
    if (upright_target) apply_balance(r_, pd_, balance_reference(r_, tw, nullptr, nullptr, 0), goal, cfg_.balance);
    pd_.apply(r_, goal);
    r_.step();
    advance(r_.time());
    pen_.lowest_sim = std::min(pen_.lowest_sim, r_.lowest_point());
    if (step % per_frame == 0) record_frame(step);
    if (step % 10 == 9) {
      const std::string bad = r_.check_state();
      if (!bad.empty()) {
        res_.failure_reason = bad + " while settling";
        res_.sim_seconds = r_.time() - time0_;
        return false;
      }
    }
  }
  conclude();
  return true;
}

// Back to the closest pose reached (settle_at_best), and the settle's scores.
void Settle::conclude() {
  CanonPose end = canonical_of(ctx_, r_);
  for (int j = 0; j < data::kCanonicalJoints; ++j) path_ += (end[j] - last_[j]).norm();
  double settle_s = r_.time() - time0_;
  if (cfg_.settle_at_best && mean_aligned_distance_cm(end, mt_.canon) > best_) {
    r_.set_link_states(best_state_.state);
    res_.trace.truncate(best_state_.frames);
    path_ = best_state_.path;
    res_.external = best_state_.external;
    pen_.lowest_sim = best_state_.lowest_sim;
    settle_s = best_state_.time - time0_;
    if (cfg_.dock_playing) advance(best_state_.match_time - start_time_);
    end = canonical_of(ctx_, r_);
  }
  res_.sim_seconds = settle_s;
  res_.settle_path_m = path_;
  res_.settle_residual_cm = mean_aligned_distance_cm(end, mt_.canon);
  res_.settled = res_.settle_residual_cm <= cfg_.settle_tolerance_cm;
}

// Largest joint jerk (m/s³, third differences f[k+2] - 3f[k+1] + 3f[k] - f[k-1]) over the frames that
// touch the blend: f[0] is the last simulated (or, for the reference, the first placed) frame, the blend
// is f[1..blend_frames].
double max_jerk(const std::vector<CanonPose>& f, int blend_frames, double fps) {
  double best = 0;
  for (int k = 1; k + 2 <= blend_frames && k + 2 < static_cast<int>(f.size()); ++k)
    for (int j = 0; j < data::kCanonicalJoints; ++j)
      best = std::max(best, ((f[k + 2][j] - 3 * f[k + 1][j] + 3 * f[k][j] - f[k - 1][j]) * fps * fps * fps).norm());
  return best;
}

// Where the matched clip goes for the blend: planted_feet_placement from the roots' match.
Placement foot_placement(const TransitionContext& ctx, const CanonPose& end, const Match& mt) {
  const Placement roots = Placement::matching(data::align_frame(mt.canon.data()), data::align_frame(end.data()));
  return planted_feet_placement(end, canonical(mt.player->world_pose(mt.time, roots), ctx.map), roots);
}

// Foot locks (TransitionConfig::foot_lock): a foot planted in the clip stays where the shown foot
// already is and moves only with the clip's own foot (two-bone IK on that leg); a lock holds past the
// blend until the clip lifts that foot, and its offset then decays while the foot is in the air. The
// shown motion is back on the clip once no lock holds an offset.
class FootLocks {
 public:
  FootLocks(const TransitionContext& ctx, const data::Skeleton& sk);
  /// Frame k of the blend (1-based; blend_frames of blending, then playback): moves the locked legs of
  /// `shown` (the blended pose) given the clip's canonical pose now (`rn`) and one frame ago (`rp`)
  /// and the pose shown one frame ago (`prev`). True while a lock holds or its offset fades out.
  bool apply(int k, int blend_frames, const CanonPose& rn, const CanonPose& rp, const CanonPose& prev,
             LocalPose& shown) const;

 private:
  struct Lock {
    bool on = false;
    Vector3d offset = Vector3d::Zero();    // target − free ankle, horizontal
    Vector3d released = Vector3d::Zero();  // the offset when the clip lifted the foot
    int air_frames = 0;                    // frames since, with the clip's foot in the air
    int held = 0;                          // frames the lock has held
  };
  void update(Lock& lock, int k, int blend_frames, bool planted, bool clip_foot_up, const Vector3d& want) const;

  const TransitionContext& ctx_;
  const data::Skeleton& sk_;
  int release_frames_ = 1, ease_frames_ = 1;
  mutable std::array<Lock, 2> locks_;
  std::array<std::array<int, 3>, 2> legs_{};
  std::array<double, 2> leg_reach_{};
  std::array<std::optional<Vector3d>, 2> knee_flex_;
};

constexpr std::array<int, 2> kFeet{data::kLAnkle, data::kRAnkle};

FootLocks::FootLocks(const TransitionContext& ctx, const data::Skeleton& sk) : ctx_(ctx), sk_(sk) {
  const auto& character = ctx.character;
  const double fps = ctx.config.fps;
  release_frames_ = std::max(1, static_cast<int>(std::round(ctx.config.foot_lock_release_s * fps)));
  ease_frames_ = std::max(1, static_cast<int>(std::round(ctx.config.foot_lock_ease_s * fps)));
  legs_ = {{{character.find("left_hip"), character.find("left_knee"), character.find("left_ankle")},
            {character.find("right_hip"), character.find("right_knee"), character.find("right_ankle")}}};
  // Each leg's length straight, and its knee's flexing axis: DeepMimic knees are revolute about z (no
  // attach rotation) with limits [−π, 0], so flexion is a negative rotation (the sign is read from the
  // limits).
  for (std::size_t i = 0; i < 2; ++i) {
    const auto& leg = legs_[i];
    if (leg[1] <= 0 || leg[2] <= 0) continue;
    leg_reach_[i] = sk.joints[static_cast<std::size_t>(leg[1])].offset.norm() + sk.joints[static_cast<std::size_t>(leg[2])].offset.norm();
    const auto& knee = character.joints[static_cast<std::size_t>(leg[1])];
    if (knee.type == dm::JointType::Revolute && knee.attach_rotation.angularDistance(Quaterniond::Identity()) < 1e-9)
      knee_flex_[i] = Vector3d(0, 0, knee.lim_high[0] <= 0 ? -1.0 : 1.0);
  }
}

// One lock's offset this frame: taken (or eased in) while planted, faded out once released.
void FootLocks::update(Lock& lock, int k, int blend_frames, bool planted, bool clip_foot_up, const Vector3d& want) const {
  if (planted && (k <= blend_frames || lock.on)) {
    if (!lock.on) lock.held = 0;
    lock.on = true;
    // Full at the blend's first frame (the shown foot is still the simulated one); later, eased in
    // from the offset it had (none, or a fading earlier lock's) over ease_frames.
    const double w = k == 1 ? 1.0 : std::min(1.0, (lock.held + 1.0) / ease_frames_);
    ++lock.held;
    lock.offset = w * want + (1.0 - w) * lock.offset;
    lock.offset.y() = 0.0;
  } else if (!lock.offset.isZero()) {
    // Released: the offset fades out along a smootherstep (zero velocity and acceleration at
    // both ends), so letting go adds no kink to the foot's path.
    if (lock.on) {
      lock.on = false;
      lock.released = lock.offset;
      lock.air_frames = 0;
    }
    // The fade's clock runs only while the clip has the foot in the air: a foot released low
    // and fast (a run's toe-off) would otherwise slide along the ground as its offset fades.
    lock.air_frames += clip_foot_up;
    const double u = std::min(1.0, static_cast<double>(lock.air_frames) / release_frames_);
    lock.offset = (1.0 - u * u * u * (u * (6 * u - 15) + 10)) * lock.released;
    if (u >= 1.0) lock.offset.setZero();
  }
}

bool FootLocks::apply(int k, int blend_frames, const CanonPose& rn, const CanonPose& rp, const CanonPose& prev,
                      LocalPose& shown) const {
  const double fps = ctx_.config.fps;
  // The pose before the locks' IK: each lock moves only its own leg, so the hips stay where this has them.
  const data::WorldPose free_world = forward_kinematics(sk_, shown);
  const CanonPose free = canonical(free_world, ctx_.map);
  bool holding = false;
  for (int i = 0; i < 2; ++i) {
    const int f = kFeet[static_cast<std::size_t>(i)];
    Lock& lock = locks_[static_cast<std::size_t>(i)];
    // Planted: low, and still in the clip (a shuffling foot near the ground is not planted).
    const Vector3d step = rn[f] - rp[f];
    const bool planted = rn[f].y() < kFootDownM && rp[f].y() < kFootDownM && prev[f].y() < kFootDownM &&
                         Eigen::Vector2d(step.x(), step.z()).norm() * fps < ctx_.config.foot_lock_speed;
    update(lock, k, blend_frames, planted, rn[f].y() >= kFootDownM, prev[f] + (rn[f] - rp[f]) - free[f]);
    const auto& leg = legs_[static_cast<std::size_t>(i)];
    if (!lock.offset.isZero() && leg[0] > 0 && leg[1] > 0 && leg[2] > 0) {
      const Vector3d& hip = free_world.position[static_cast<std::size_t>(leg[0])];
      const Vector3d goal = reachable_foot_target(hip, free[f] + lock.offset, free[f], leg_reach_[static_cast<std::size_t>(i)],
                                                  ctx_.config.foot_lock_soft_reach);
      two_bone_ik(sk_, shown, leg[0], leg[1], leg[2], goal, knee_flex_[static_cast<std::size_t>(i)]);
    }
    holding = holding || lock.on || !lock.offset.isZero();
  }
  return holding;
}

// The pose shown at blend weight `a` (smoothstep of the blend's progress) by the blends that carry no
// velocity: the playing clip `mp` with the sim-to-clip offset at the hand-back (`sim` against the placed
// matched frame `mp0`) decaying, or, for the original blend, the frozen simulated pose slerped into the clip.
LocalPose blended_pose(bool offset_blend, double a, const LocalPose& mp, const LocalPose& mp0, const LocalPose& sim) {
  LocalPose shown = mp;
  if (offset_blend) {
    // The clip plays on from the matched frame and the sim-to-clip offset at the hand-back decays
    // to none: the clip's own motion (a planted foot, say) shows through from the first frame.
    shown.root_position = mp.root_position + (1 - a) * (sim.root_position - mp0.root_position);
    for (std::size_t j = 0; j < shown.rotation.size(); ++j) {
      const Quaterniond off = (sim.rotation[j] * mp0.rotation[j].conjugate()).normalized();
      shown.rotation[j] = (off.slerp(a, Quaterniond::Identity()) * mp.rotation[j]).normalized();
    }
  } else {
    shown.root_position = (1 - a) * sim.root_position + a * mp.root_position;
    for (std::size_t j = 0; j < shown.rotation.size(); ++j)
      shown.rotation[j] = sim.rotation[j].slerp(a, mp.rotation[j]).normalized();
  }
  return shown;
}

// Rotation vector (axis × angle, rad) of a unit quaternion, and back.
Vector3d rotation_log(const Quaterniond& q) {
  const double s = q.vec().norm();
  return s < 1e-12 ? Vector3d(2.0 * q.vec()) : Vector3d(2.0 * std::atan2(s, q.w()) / s * q.vec());
}
Quaterniond rotation_exp(const Vector3d& r) {
  const double a = r.norm();
  return a < 1e-12 ? Quaterniond::Identity() : Quaterniond(Eigen::AngleAxisd(a, r / a));
}

}  // namespace

LocalPose OffsetDecay::shown(const LocalPose& mp, int k) const {
  const double u = std::clamp(static_cast<double>(k) / frames_, 0.0, 1.0), u3 = u * u * u;
  const double h0 = 1.0 - u3 * (u * (6 * u - 15) + 10);          // 1 − smootherstep
  const double h1 = (u - 6 * u3 + 8 * u3 * u - 3 * u3 * u * u) * seconds_;  // starts at slope 1 s/s
  LocalPose out = mp;
  out.root_position = mp.root_position + h0 * root_ + h1 * root_rate_;
  for (std::size_t j = 0; j < out.rotation.size() && j < rot_.size(); ++j)
    out.rotation[j] = (rotation_exp(h0 * rot_[j] + h1 * rot_rate_[j]) * mp.rotation[j]).normalized();
  return out;
}

OffsetDecay::OffsetDecay(const LocalPose& sim, const LocalPose& sim_before, const LocalPose& clip0, const LocalPose& clip1,
                         double frame_s, int frames)
    : frames_(std::max(1, frames)), seconds_(std::max(1, frames) * frame_s) {
  root_ = sim.root_position - clip0.root_position;
  root_rate_ = ((sim.root_position - sim_before.root_position) - (clip1.root_position - clip0.root_position)) / frame_s;
  rot_.resize(sim.rotation.size());
  rot_rate_.resize(sim.rotation.size());
  for (std::size_t j = 0; j < sim.rotation.size(); ++j) {
    Quaterniond off0 = (sim.rotation[j] * clip0.rotation[j].conjugate()).normalized();
    if (off0.w() < 0) off0.coeffs() = -off0.coeffs();
    // The offset a frame on if the ragdoll kept turning as it did over its last frame and the clip turns
    // as it does over its first: sim·sim_before⁻¹ · sim · clip1⁻¹.
    Quaterniond off1 = (sim.rotation[j] * sim_before.rotation[j].conjugate() * sim.rotation[j] * clip1.rotation[j].conjugate()).normalized();
    if (off1.coeffs().dot(off0.coeffs()) < 0) off1.coeffs() = -off1.coeffs();
    rot_[j] = rotation_log(off0);
    rot_rate_[j] = (rotation_log(off1) - rot_[j]) / frame_s;
  }
}

std::vector<LinkState> states_one_frame_before(std::vector<LinkState> states, double frame_s) {
  for (LinkState& l : states) {
    l.position -= frame_s * l.linear_velocity;
    l.orientation = (rotation_exp(-frame_s * l.angular_velocity) * l.orientation).normalized();
  }
  return states;
}

namespace {

// Skate = how far the shown ankle slides relative to where the clip puts it, while that foot is
// on the ground (below kFootDownM, shown and clip): the horizontal part of (shown step - clip step),
// over every frame shown (zero once the clip is shown as it is). The clip's own foot motion (a
// rolling stance foot, a low swing foot) is the data's, and a transition that shows the clip
// exactly has no skate. Added to `skate` foot by foot (m).
void add_skate(const CanonPose& c, const CanonPose& prev, const CanonPose& rn, const CanonPose& rp, double& skate) {
  for (int foot : kFeet)
    if (c[foot].y() < kFootDownM && prev[foot].y() < kFootDownM && rn[foot].y() < kFootDownM && rp[foot].y() < kFootDownM) {
      const Vector3d slip = (c[foot] - prev[foot]) - (rn[foot] - rp[foot]);
      skate += Eigen::Vector2d(slip.x(), slip.z()).norm();
    }
}

// Largest |v(i+1) − v(i)| of a root track over frames [from, to), v(i) = (p(i+1) − p(i))·fps; 0 when
// the track is too short or not known.
double largest_velocity_jump(const std::vector<Vector3d>& p, int from, int to, double fps) {
  double best = 0;
  for (int i = from; i + 2 < to; ++i) {
    const Vector3d a = (p[i + 1] - p[i]) * fps, b = (p[i + 2] - p[i + 1]) * fps;
    if (a.allFinite() && b.allFinite()) best = std::max(best, (b - a).norm());
  }
  return best;
}

double horizontal_speed(const Vector3d& a, const Vector3d& b, double fps) {
  return std::hypot(b.x() - a.x(), b.z() - a.z()) * fps;
}

}  // namespace

void viewer_scores(const Trace& trace, int from, int to, double fps, ScenarioResult& res) {
  to = std::min(to, static_cast<int>(trace.frames.size()));
  from = std::max(0, from);
  std::vector<Vector3d> root(trace.frames.size());
  for (std::size_t i = 0; i < root.size(); ++i) root[i] = trace.frames[i][data::kRoot];
  res.root_velocity_jump_mps =
      largest_velocity_jump(root, from, to, fps) - largest_velocity_jump(trace.clip_root, from, to, fps);
  int floating = 0, held = 0;
  for (int i = from; i < to; ++i) {
    floating += trace.lowest[i] >= 0.05 && trace.clip_lowest[i] <= 0.02;
    if (i + 1 < to)
      held += horizontal_speed(root[i], root[i + 1], fps) < 0.1 &&
              horizontal_speed(trace.clip_root[i], trace.clip_root[i + 1], fps) > 0.5;
  }
  res.float_s = floating / fps;
  res.hold_s = held / fps;
}

namespace {

// The matched clip's local pose at time t, placed by `pl`.
LocalPose placed_local(const Match& mt, const Placement& pl, double t) {
  LocalPose mp = mt.player->local_pose(t);
  mp.root_position = pl.apply(mp.root_position);
  mp.rotation[0] = pl.apply(mp.rotation[0]).normalized();
  return mp;
}

// The clip the transition joins, from the settle on: the placed clip played into the hand-back frame
// (blend_start - 1, the clip at mt.time) and on (`reference`); then the viewer scores over the frames shown.
void score_clip_track(const TransitionContext& ctx, const Match& mt, const Placement& pl,
                      const std::vector<CanonPose>& reference, int blend_start, int blend_frames, ScenarioResult& res) {
  const double fps = ctx.config.fps;
  const int settle_start = std::max(0, res.trace.phase_start("settle"));
  for (int i = settle_start; i < static_cast<int>(res.trace.frames.size()); ++i) {
    const int k = i - (blend_start - 1);
    res.trace.clip_root[i] = k >= 0 && k < static_cast<int>(reference.size())
                                 ? reference[k][data::kRoot]
                                 : canonical(mt.player->world_pose(std::max(0.0, mt.time + k / fps), pl), ctx.map)[data::kRoot];
  }
  const int shown_to = blend_start + blend_frames + static_cast<int>(std::round(ctx.config.viewer_playback_s * fps));
  viewer_scores(res.trace, settle_start, shown_to, fps, res);
}

// Jerk over the `differs` frames that are not yet the clip as it is (the blend, and any lock still held),
// from the simulated frame before the hand-back, so the velocity change at the hand-back is in the window,
// ÷ the placed clip's own over the same frames (floored).
double jerk_ratio(const TransitionContext& ctx, const Match& mt, const Placement& pl, std::vector<CanonPose> reference,
                  int blend_start, int differs, const ScenarioResult& res) {
  const double fps = ctx.config.fps;
  const int back = blend_start >= 2 ? 1 : 0;
  const std::vector<CanonPose> blended(res.trace.frames.begin() + blend_start - 1 - back, res.trace.frames.end());
  if (back) reference.insert(reference.begin(), canonical(mt.player->world_pose(std::max(0.0, mt.time - 1 / fps), pl), ctx.map));
  const double j_blend = max_jerk(blended, differs + back, fps);
  const double j_ref = max_jerk(reference, differs + back, fps);
  return j_blend / std::max(j_ref, ctx.config.jerk_floor);
}

}  // namespace

Placement planted_feet_placement(const CanonPose& ragdoll, const CanonPose& clip, Placement roots) {
  Vector3d shift = Vector3d::Zero();
  int planted = 0;
  for (int foot : {data::kLAnkle, data::kRAnkle})
    if (ragdoll[foot].y() < kFootDownM && clip[foot].y() < kFootDownM) {
      shift += ragdoll[foot] - clip[foot];
      ++planted;
    }
  if (planted > 0) roots.translation += Vector3d(shift.x(), 0.0, shift.z()) / planted;
  return roots;
}

Match load_match(const TransitionContext& ctx, const ScenarioResult& res) {
  Match mt;
  mt.player = &ctx.player(res.matched_clip);
  mt.frame = std::clamp(res.matched_frame, 0, mt.player->clip().frames - 1);
  mt.time = mt.frame * mt.player->clip().frame_time;
  mt.target.state = dm::joint_state(mt.player->clip(), mt.frame, ctx.character);
  mt.canon = canonical(data::forward_kinematics(mt.player->clip(), mt.frame), ctx.map);
  return mt;
}

bool settle(const TransitionContext& ctx, Ragdoll& r, Match& match, ScenarioResult& res, Penetration& pen) {
  return Settle(ctx, r, match, res, pen).run();
}

double blend_into_mocap(const TransitionContext& ctx, const Ragdoll& r, const Match& mt, ScenarioResult& res,
                        Penetration& pen) {
  const TransitionConfig& cfg = ctx.config;
  const double fps = cfg.fps;
  const CanonPose end_canon = canonical_of(ctx, r);
  const Placement pl = foot_placement(ctx, end_canon, mt);
  const data::Skeleton& sk = mt.player->clip().skeleton;
  const LocalPose sim_pose = local_pose_of(sk, r.joint_pose());
  Ragdoll probe(ctx.character, cfg.ragdoll);  // kinematic penetration probe
  const int blend_frames = std::max(1, static_cast<int>(std::round(cfg.blend_time * fps)));
  const int after_frames = static_cast<int>(std::round(cfg.playback_after * fps));
  const int blend_start = static_cast<int>(res.trace.frames.size());
  res.trace.phase("blend");
  std::vector<CanonPose> reference;  // the placed clip alone over the same frames (jerk_ratio's denominator)
  reference.push_back(canonical(mt.player->world_pose(mt.time, pl), ctx.map));
  double jump = 0;
  for (int j = 0; j < data::kCanonicalJoints; ++j) jump = std::max(jump, (reference[0][j] - end_canon[j]).norm());
  res.blend_jump_cm = 100.0 * jump;
  double skate = 0;
  CanonPose prev = end_canon;
  const LocalPose mp0 = placed_local(mt, pl, mt.time);  // the matched frame, placed
  const FootLocks locks(ctx, sk);
  // Inertialization: the offset leaves the hand-back at the ragdoll's velocity (its pose a frame before,
  // from its link velocities, against the clip's first frame of motion).
  std::optional<OffsetDecay> decay;
  if (cfg.offset_blend && cfg.blend_velocity) {
    probe.set_link_states(states_one_frame_before(r.link_states(), 1.0 / fps));
    decay.emplace(sim_pose, local_pose_of(sk, probe.joint_pose()), mp0, placed_local(mt, pl, mt.time + 1.0 / fps), 1.0 / fps,
                  blend_frames);
  }
  int mocap_from = blend_frames;  // the first frame shown exactly as the clip from there on
  for (int k = 1; k <= blend_frames + after_frames; ++k) {
    if (k == blend_frames + 1) res.trace.phase("mocap");
    const LocalPose mp = placed_local(mt, pl, mt.time + k / fps);
    LocalPose shown = mp;
    if (k <= blend_frames) {
      const double u = static_cast<double>(k) / blend_frames, a = u * u * (3 - 2 * u);  // smoothstep
      shown = decay ? decay->shown(mp, k) : blended_pose(cfg.offset_blend, a, mp, mp0, sim_pose);
    }
    reference.push_back(canonical(forward_kinematics(sk, mp), ctx.map));
    const CanonPose& rn = reference.back();
    const CanonPose& rp = reference[reference.size() - 2];
    if (cfg.foot_lock && locks.apply(k, blend_frames, rn, rp, prev, shown)) mocap_from = std::max(mocap_from, k + 1);
    const data::WorldPose w = forward_kinematics(sk, shown);
    const CanonPose c = canonical(w, ctx.map);
    probe.set_link_states(probe.states_from_poses(w, nullptr, nullptr, 0));
    const double low = probe.lowest_point();
    pen.lowest = std::min(pen.lowest, low);
    probe.set_link_states(probe.states_from_poses(forward_kinematics(sk, mp), nullptr, nullptr, 0));
    res.trace.add(c, low, probe.lowest_point());
    add_skate(c, prev, rn, rp, skate);
    prev = c;
  }
  score_clip_track(ctx, mt, pl, reference, blend_start, blend_frames, res);
  res.jerk_ratio = jerk_ratio(ctx, mt, pl, reference, blend_start, std::min(mocap_from, blend_frames + after_frames), res);
  res.foot_skate_cm = 100.0 * skate;
  return mocap_from / fps;
}

}  // namespace posebench::pipeline
