// The data a transition goes through, in the order it is made: the run's settings (TransitionConfig),
// a scenario (Scenario, drawn from a ScenarioKind), the methods under test, the state simulated up to
// the hand-off (Handoff, shared by every method), and one method's result (ScenarioResult, whose scores
// the score table in scores.h names). Plain data: no behaviour beyond a trace's phase marker and the
// record's JSON (scores.cpp). Units: SI (m, s, kg, N·s) unless a field's name says cm.
// Threads: plain values; share const.
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "bench/pipeline/controllers.h"
#include "bench/pipeline/external.h"
#include "bench/pipeline/ragdoll.h"
#include "bench/pipeline/stepping.h"
#include "datasets_tools/features.h"
#include "search/index.h"

namespace posebench::pipeline {

/// The 16 canonical joint positions of one pose (world, m).
using CanonPose = std::array<Eigen::Vector3d, data::kCanonicalJoints>;

/// An ankle below this height (m) is on the ground: the skate score and the blend's placement.
inline constexpr double kFootDownM = 0.12;

struct TransitionConfig {
  RagdollOptions ragdoll;
  PdGains pd;
  BalanceGains balance;
  SteppingOptions stepping;  ///< capture-point stepping (stepping.h); enabled = false: --no-stepping
  FallOptions fall;
  bool docking = false;  ///< Zordan et al. 2004 docking forces during settling
  DockingGains docking_gains{400.0, 40.0};  ///< critically damped at 20 rad/s: docks within ~0.25 s
  double push_scale = 1.0;       ///< multiplies every scenario's impulse (0: no push at all)
  double tracking_scale = 1.0;   ///< PD gain scale while tracking the clip after the impact
  /// Root assistance while tracking (the seed's docking forces toward the clip, Zordan et al. 2004);
  /// off: pure tracking + balance.
  bool assist = true;
  /// × body weight: the cap on Σ|F| over links of every external force in a step (root assistance,
  /// settle docking; external.h). The ragdoll issue's cap on assistance was 0.1 × body weight.
  double external_budget = 0.1;
  /// m: the assistance lets go while the capture point is farther than this from the clip's (and while
  /// the capture-point test is failing), so it helps tracking without holding up a pushed body.
  double assist_release_cp_m = 0.4;
  DockingGains assist_gains{60.0, 15.0};
  /// s the capture-point test must hold before it counts as a loss of balance (0: at once).
  double capture_point_persist_s = 0.3;
  double moving_cp_deviation = 0.8;  ///< m: capture-point deviation from a moving clip's that is a fall
  double reaction_time = 0.8;    ///< s after impact: a still-balanced body is handed off at the latest here
  /// Return as soon as possible: exact search of the simulated pose at this rate (Hz) while simulating;
  /// the hand-off happens at the first search, >= handoff_min_time after impact, whose exact match
  /// distance (feature units) is <= handoff_dist (docking_handoff_dist when `docking`).
  /// handoff_search_hz <= 0: no early hand-off.
  double handoff_search_hz = 30.0;
  double handoff_min_time = 0.2;
  double handoff_dist = 0.3;
  /// The hand-off distance with docking. Uncapped springs once closed a far larger gap, and a farther
  /// match paid there; within the external budget they cannot, and docking hands off as close as PD
  /// alone does (docs/transitions.md, "Seeds").
  double docking_handoff_dist = 0.3;
  /// The distance this run hands off at.
  double handoff_dist_used() const { return docking ? docking_handoff_dist : handoff_dist; }
  /// Dock toward the playing matched clip (its frame advances with the settle time) instead of the
  /// static matched frame; the blend then starts at the advanced frame.
  bool dock_playing = false;
  /// Windowed search (Kovar et al. 2002, Zordan et al. 2004): the last `window` simulated poses, taken at
  /// the database rate (handoff_search_hz must equal it), matched against windows of as many consecutive
  /// frames of one clip; the answer is the window's last frame. 1: one pose (the default).
  int window = 1;
  /// Relevance among near poses (the seed's "motion most relevant to in-game situation"): > 0 takes the
  /// method's 16 nearest frames and keeps the one of least pose distance + rerank_velocity × |root-velocity
  /// mismatch| (s: feature metres per m/s), the ragdoll's root velocity against the frame's clip's, both in
  /// their own heading frames. 0: the nearest frame (the default). The ladders (rank, ratio) are not re-ranked.
  double rerank_velocity = 0.0;
  double max_fall_time = 3.0;    ///< s after impact: transition even if not at rest
  double landed_com_height = 0.45;  ///< m: a falling body this low has landed (stops reaching) ...
  double max_reach_time = 1.0;      ///< ... as has one falling for this long (s)
  double rest_energy_j = 1.0;    ///< kinetic energy below this ...
  double rest_hold = 0.2;        ///< ... for this long (s) = the fall has come to rest
  double settle_time = 1.0;      ///< s budget for the settle controller
  double settle_tolerance_cm = 4.0;
  double settle_patience = 0.4;  ///< s without getting closer that end settling early
  /// Hand back at the closest pose the settle reached (looked ahead), not where it stopped.
  bool settle_at_best = true;
  double blend_time = 0.3;       ///< s
  /// Blend by decaying the sim-to-clip offset over the playing clip (true) or by slerping the frozen
  /// last simulated pose into the playing clip (false, the original blend).
  bool offset_blend = true;
  /// The offset blend carries the ragdoll's velocity at the hand-back into the decay (OffsetDecay,
  /// inertialization) instead of starting from the clip's.
  bool blend_velocity = true;
  double playback_after = 0.5;   ///< s of mocap after the blend (scored for skate, shown in traces)
  /// Foot locks during the blend (two-bone IK keeps a foot the clip has planted where it is shown);
  /// a lock lasts until the clip lifts the foot, then its offset fades out over foot_lock_release_s of the clip having that foot in the air.
  bool foot_lock = true;
  /// Track a playing clip with its own joint rates as the PD's desired velocities (clip_target).
  bool target_velocity = true;
  double foot_lock_release_s = 0.4;
  /// m/s: a low clip foot moving slower than this is locked. Any speed by default: a lock moves the
  /// shown foot with the clip's own foot, so a low swing foot keeps the clip's path instead of being
  /// dragged along the ground by the blend's decaying offset.
  double foot_lock_speed = std::numeric_limits<double>::infinity();
  /// s: a lock that takes hold after the blend's first frame reaches its full offset over this time
  /// (taking hold at once kinks the foot's path: a jerk).
  double foot_lock_ease_s = 4.0 / 60.0;
  /// Fraction of the leg's length by which a lock may straighten a leg past its free pose before the
  /// rest is taken up by raising the ankle (reachable_foot_target: a lock that asks a nearly straight
  /// leg for more snaps the knee; 0: all of it is taken up by the ankle).
  double foot_lock_soft_reach = 0.03;
  double lead_in = 0.3;          ///< s of mocap before the impact in traces
  double fps = 60.0;             ///< trace / scoring frame rate
  int latency_repeats = 5;
  double jerk_floor = 20.0;       ///< m/s³: the clip-jerk floor of jerk_ratio (held clips have ~0 jerk)
  // Success thresholds, fixed by issue 12 (not calibrated on results).
  double success_residual_cm = 5.0;
  double max_skate_cm = 5.0;
  double max_jerk_ratio = 3.0;
  double max_penetration_cm = 2.0;
  // ... and by the truth issue (what a viewer sees; fixed there, not calibrated on results).
  double max_root_velocity_jump_mps = 0.5;
  double max_float_s = 0.1;
  double viewer_playback_s = 0.2;  ///< s of playback after the blend the viewer scores cover
};

struct Scenario {
  std::string id;            ///< e.g. "s1-017_walk_t0.53_d091_m40_chest" (seed-index, then rounded parameters)
  std::string clip;          ///< motion file path relative to the data directory
  double impact_time_s = 0;  ///< clip time of the impact (clamped to the clip's end)
  std::string impact_body;   ///< "chest", "head", "pelvis", "left_upper_arm" or "right_upper_arm"
  double direction_deg = 0;  ///< impulse direction in the ground plane: 0 = the way the character faces, 90 = its left
  double magnitude_ns = 0;   ///< N·s, before TransitionConfig::push_scale
  std::string kind;          ///< the ScenarioKind it was drawn from ("" for hand-made scenarios)
  bool hold = false;         ///< the clip is frozen at impact_time_s (idle standing), not played on
  /// > 0: every link's start position moved by a draw of up to this many µm per coordinate (seeded by
  /// perturb_seed), for many runs of one push (the push benchmark); 0: as placed.
  double perturb_um = 0;
  std::uint64_t perturb_seed = 0;
};

/// A family of scenarios: clips, impact times, magnitudes and bodies to draw from (scenarios.h); the
/// grid (grid_scenarios) adds `directions` evenly spaced directions.
struct ScenarioKind {
  std::string name;
  std::string description;
  std::vector<std::string> clips;  ///< relative to the data directory
  std::vector<double> times;       ///< s (clamped to the clip's end: a large value = its last frame)
  bool hold = false;
  int directions = 8;              ///< evenly spaced, 0 = facing direction
  std::vector<double> magnitudes;  ///< N·s
  std::vector<std::string> bodies;
};
/// One search method under test: an index built over the runner's rows, and its query parameters.
struct MethodUnderTest {
  std::string spec;
  std::unique_ptr<search::Index> index;
  std::unique_ptr<search::QueryParams> params;
  double build_s = 0;
  bool exact = false;  ///< registry traits (rank(r=1) counts as exact, other ranks do not)
};

/// Per-frame canonical joint positions with the phases they belong to (for traces and scoring), and
/// per frame the body's lowest collision point and, from the settle on, the clip the transition joins:
/// its root (the matched clip placed as the blend places it, played through those frames) and the lowest
/// point of the frame the body settles or blends toward (its collision shapes placed by FK). NaN where
/// not known (before the settle, or a frame that ended no scenario).
struct Trace {
  std::vector<CanonPose> frames;
  std::vector<std::pair<std::string, int>> phases;  ///< (name, start frame)
  std::vector<double> lowest;                        ///< m, per frame
  std::vector<double> clip_lowest;                   ///< m, per frame
  std::vector<Eigen::Vector3d> clip_root;            ///< world, m, per frame
  /// The balance layer's view, per frame of the simulation up to the hand-off (NaN / false elsewhere): the
  /// capture point (ground plane x, z), which feet are down (left, right), and the planned landing point of
  /// a step's swing ankle (world; NaN while no step swings).
  std::vector<Eigen::Vector2d> capture_point;
  std::vector<std::array<bool, 2>> feet_down;
  std::vector<Eigen::Vector3d> step_target;
  void phase(const std::string& name) { phases.emplace_back(name, static_cast<int>(frames.size())); }
  void add(const CanonPose& f, double body_lowest, double target_lowest = NAN) {
    frames.push_back(f);
    lowest.push_back(body_lowest);
    clip_lowest.push_back(target_lowest);
    clip_root.push_back(Eigen::Vector3d::Constant(NAN));
    capture_point.push_back(Eigen::Vector2d::Constant(NAN));
    feet_down.push_back({false, false});
    step_target.push_back(Eigen::Vector3d::Constant(NAN));
  }
  /// The last frame's balance fields.
  void balance(const Eigen::Vector2d& cp, bool left_down, bool right_down, const Eigen::Vector3d& target) {
    capture_point.back() = cp;
    feet_down.back() = {left_down, right_down};
    step_target.back() = target;
  }
  void truncate(std::size_t n) {
    frames.resize(n);
    lowest.resize(n);
    clip_lowest.resize(n);
    clip_root.resize(n);
    capture_point.resize(n);
    feet_down.resize(n);
    step_target.resize(n);
  }
  /// The first frame of phase `name`, or -1.
  int phase_start(const std::string& name) const {
    for (const auto& [p, start] : phases)
      if (p == name) return start;
    return -1;
  }
};

/// The state handed to every method: simulated from impact to the transition request (handoff.h).
struct Handoff {
  std::string failure;  ///< non-empty: the scenario failed before the search (every method records it)
  std::vector<LinkState> state;
  double time_since_impact = 0;
  std::vector<float> query;  ///< feature row
  double exact_dist = NAN;
  std::string reason;        ///< why the hand-off happened then ("close match", "reaction time", ...)
  /// Trace frames between the search that decided the hand-off and its answer (HandoffSearch); the
  /// state is the one the answer arrived at, `query` the pose it was asked about.
  int delay_frames = 0;
  /// Feature rows of the simulated trajectory at handoff_search_hz from the impact to the hand-off
  /// (row-major, d = database dim; the last row is `query`): the stream the search benchmark replays.
  std::vector<float> stream;
  double penetration = 0;    ///< m, deepest so far (<= 0), kinematic lead-in included
  double sim_penetration = 0;  ///< m, simulated phase only
  bool fell = false;
  bool rest_detected = false;
  double fall_time = NAN;
  std::string fall_reason;
  int steps = 0;                  ///< steps the stepping controller took (stepping.h)
  double first_step_s = NAN;      ///< impact -> the first step's lift-off
  double step_error_max_m = NAN;  ///< largest ground-plane distance of a landed step from its plan
  std::vector<StepRecord> step_records;  ///< every landed step (not recorded; for tests and traces)
  ExternalTally external;    ///< external forces from the impact to the hand-off
  Eigen::Vector3d hit_impulse = Eigen::Vector3d::Zero();  ///< the scenario's impulse (world, N·s; 0: none)
  Trace trace;               ///< lead-in mocap + simulation
  double sim_seconds = 0;
  double cpu_s = 0;          ///< process CPU seconds spent simulating (std::clock)
};

/// One method's transition of one scenario. The scores' fields are named in the score table
/// (scores.h), which the record, the summary and the report read.
struct ScenarioResult {
  std::string method;
  Scenario scenario;
  double latency_us = NAN, match_dist = NAN, match_ratio = NAN;
  std::string matched_clip;
  int matched_frame = -1;  ///< frame of the matched clip as played (ClipCache::frame_of)
  /// |root velocity of the ragdoll at the hand-off − the matched frame's| (m/s, heading frames; NaN: not
  /// computed, which is when rerank_velocity is 0), and whether the re-rank chose another frame than the nearest.
  double root_velocity_mismatch_mps = NAN;
  bool reranked = false;
  double settle_residual_cm = NAN, blend_jump_cm = NAN, jerk_ratio = NAN, foot_skate_cm = NAN;
  double settle_path_m = NAN;
  double penetration_cm = NAN;      ///< deepest penetration in the simulated phases (the scored one)
  double penetration_all_cm = NAN;  ///< ... including the kinematic phases (the data's own sinking)
  double time_to_mocap_s = NAN;
  /// What a viewer sees, over the frames shown from the settle to viewer_playback_s into the playback
  /// (60 fps; the settle's look-ahead excluded), each against the placed clip's own over those frames:
  double root_velocity_jump_mps = NAN;  ///< largest root velocity change between frames − the clip's
  double float_s = NAN;  ///< body ≥ 5 cm off the ground while its target frame is within 2 cm of it
  double hold_s = NAN;   ///< root slower than 0.1 m/s (horizontal) while the clip is faster than 0.5
  std::string handoff_reason;       ///< "close match", "reaction time", "rest", "time cap"
  double handoff_exact_dist = NAN;  ///< brute's match distance at the hand-off's query
  int handoff_delay_frames = 0;     ///< trace frames the deciding search took to answer (Handoff::delay_frames)
  std::vector<std::string> failures;  ///< every success test that failed (failure_reason = the first)
  bool settled = false, success = false;
  bool fell = false;              ///< balance was lost before the transition request
  bool rest_detected = false;     ///< a fall ended at rest (not at the time cap)
  double fall_time_s = NAN;       ///< impact -> loss of balance
  std::string fall_reason;        ///< which balance test fired
  int steps = 0;                  ///< Handoff::steps
  double first_step_s = NAN;      ///< Handoff::first_step_s
  double step_error_max_m = NAN;  ///< Handoff::step_error_max_m
  /// External forces (external.h) from the impact to the end of settle (the look-ahead excluded).
  ExternalTally external;
  Eigen::Vector3d hit_impulse = Eigen::Vector3d::Zero();  ///< the scenario's impulse (world, N·s)
  double body_weight_n = 0;       ///< the ragdoll's weight, for external_peak_bw
  double assist_peak_n() const { return external.assist_peak_n; }  ///< largest Σ|F| of root assistance (N)
  double external_peak_bw() const { return body_weight_n > 0 ? external.peak_n / body_weight_n : NAN; }
  double external_impulse_ns() const { return std::hypot(external.impulse.x(), external.impulse.z()); }
  double external_up_impulse_ns() const { return external.impulse.y(); }
  double external_work_j() const { return external.work_j; }
  /// The external impulse against the hit's horizontal direction ÷ the hit's impulse (> 0: braking the
  /// hit; NaN without a hit).
  double external_oppose_ratio() const;
  double time_to_search_s = NAN;  ///< impact -> transition request (shared by every method)
  std::string failure_reason;
  double search_s = 0;       ///< wall time of the timed queries
  double sim_seconds = 0;    ///< settle seconds shown (this method's part; the look-ahead past the closest pose is not)
  double cpu_s = 0;          ///< process CPU time of this method's part (settle, blend), search excluded
  Trace trace;

  /// The record (one object of a record file's "records"): the scenario, the search, every score of
  /// transition_scores() by its name, and the outcome. Defined in scores.cpp.
  nlohmann::json to_json() const;
};

}  // namespace posebench::pipeline
