// Transitions end to end on the tiny data (DeepMimic walk + getup): the no-impact round trip, seeded
// determinism, the shared hand-off, the rank ladder, deltas against brute and their bootstrap
// interval, and bad method specs.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <limits>
#include <memory>
#include <map>
#include <set>
#include <tuple>
#include <algorithm>
#include <string>
#include <unistd.h>

#include "datasets_tools/data_dir.h"
#include "bench/pipeline/rank_method.h"
#include "bench/pipeline/transition_summary.h"
#include "bench/pipeline/transitions.h"
#include "datasets_tools/database.h"
#include "search/index.h"
#include "search/brute.h"
#include "tests/tiny_database_testing.h"

using namespace posebench;
using namespace posebench::pipeline;

namespace {

std::string mocap_dir() { return posebench::data::resolve_data_dir(); }

const data::PoseDatabase& tiny_db() { return posebench::testing::tiny_pipeline_db("pipeline_test_db"); }

const std::string kWalk = "tiny/deepmimic/humanoid3d_walk.txt";

// The full DeepMimic database (every clip in the base), for tests whose hand-off needs its frames
// (the idle stance's); nullptr when the full data is not there.
const data::PoseDatabase* deepmimic_db() {
  static const std::unique_ptr<data::PoseDatabase> db = []() -> std::unique_ptr<data::PoseDatabase> {
    if (!std::filesystem::exists(std::filesystem::path(mocap_dir()) / "deepmimic/humanoid3d_jump.txt")) return nullptr;
    data::DatabaseSpec spec;
    spec.name = "deepmimic";
    spec.holdout_every = 0;
    spec.perturbed_queries = 0;
    const std::string out = (std::filesystem::temp_directory_path() /
                             ("posebench_pipeline_test_dmdb_" + std::to_string(::getpid()))).string();
    data::build_database(spec, mocap_dir(), out, search::exact_knn);
    auto d = std::make_unique<data::PoseDatabase>(data::load_database(out, false));
    std::filesystem::remove_all(out);
    return d;
  }();
  return db.get();
}

}  // namespace

TEST(PipelineTransitions, NoImpactFromAnExactMocapStateFindsThatFrame) {
  TransitionRunner runner(tiny_db(), mocap_dir());
  MethodUnderTest brute = runner.make_method("brute");
  // Walk frame 12 at the database's 30 Hz is source frame 12 (the walk is 30 Hz).
  const double t = 12 * 0.033332;
  const TransitionRunner::Handoff h = runner.handoff_from_mocap(kWalk, t);
  ASSERT_TRUE(h.failure.empty());
  EXPECT_LT(h.exact_dist, 2e-3);  // the ragdoll's pose features equal the database row's
  Scenario s{"no_impact", kWalk, t, "chest", 0, 0, "", false};
  const ScenarioResult r = runner.finish(s, h, brute);
  EXPECT_EQ(r.matched_clip, kWalk);
  EXPECT_EQ(r.matched_frame, 12);
  EXPECT_LT(r.match_dist, 2e-3);
  EXPECT_NEAR(r.match_ratio, 1.0, 1e-3);
  EXPECT_LT(r.settle_residual_cm, 0.5);  // ≈ 0: already on the frame, settling ends at once
  EXPECT_TRUE(r.settled);
  EXPECT_TRUE(r.success) << r.failure_reason;
  EXPECT_LT(r.blend_jump_cm, 1.0);     // the blend starts where the pose already is
  EXPECT_LT(r.jerk_ratio, 2.0);        // blending a pose into itself adds no jerk
  EXPECT_LT(r.foot_skate_cm, 1.0);
  EXPECT_EQ(r.handoff_reason, "mocap state");
}

TEST(PipelineTransitions, TwoRunsWithOneSeedGiveIdenticalScores) {
  auto run = [] {
    TransitionRunner runner(tiny_db(), mocap_dir());
    MethodUnderTest m = runner.make_method("brute");
    std::vector<nlohmann::json> out;
    ScenarioKind k{"walk-hit", "", {kWalk}, {0.2, 0.5}, false, 8, {10, 40}, {"chest"}};
    for (const auto& s : make_scenarios({k}, 3, 7)) {
      const auto h = runner.simulate_to_handoff(s);
      nlohmann::json j = runner.finish(s, h, m).to_json();
      j.erase("latency_us");  // the only wall-clock field
      EXPECT_GT(h.stream.size(), 0u);
      j["stream"] = h.stream;  // the trajectory features are deterministic too
      out.push_back(j);
    }
    return out;
  };
  const auto a = run(), b = run();
  ASSERT_EQ(a.size(), 3u);
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i].dump(), b[i].dump());
}

TEST(PipelineTransitions, ScenariosAreDrawnFreshPerSeedAndSharedEquallyAcrossKinds) {
  const auto& kinds = scenario_kinds();
  const auto a = make_scenarios(kinds, 200, 1), b = make_scenarios(kinds, 200, 1);
  ASSERT_EQ(a.size(), 200u);
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i].id, b[i].id);
  std::map<std::string, int> per_kind;
  for (const auto& s : a) ++per_kind[s.kind];
  ASSERT_EQ(per_kind.size(), kinds.size());
  for (const auto& [k, n] : per_kind) EXPECT_EQ(n, 50) << k;
  // No two seeds share a scenario (equal parameter tuples), and ids carry seed and index.
  std::set<std::tuple<std::string, double, double, double, std::string>> seen;
  std::size_t drawn = 0;
  for (std::uint64_t seed = 1; seed <= 20; ++seed)
    for (const auto& s : make_scenarios(kinds, 200, seed)) {
      seen.insert({s.clip, s.impact_time_s, s.direction_deg, s.magnitude_ns, s.impact_body});
      ++drawn;
      EXPECT_EQ(s.id.rfind("s" + std::to_string(seed) + "-", 0), 0u) << s.id;
    }
  EXPECT_EQ(seen.size(), drawn);
  // Every parameter within its kind's range; at least five bodies and directions all round.
  std::set<std::string> bodies;
  double dmin = 360, dmax = 0;
  for (const auto& s : make_scenarios(kinds, 400, 3)) {
    bodies.insert(s.impact_body);
    dmin = std::min(dmin, s.direction_deg);
    dmax = std::max(dmax, s.direction_deg);
    const ScenarioKind k = scenario_kinds({s.kind}).front();
    EXPECT_GE(s.magnitude_ns, *std::min_element(k.magnitudes.begin(), k.magnitudes.end())) << s.id;
    EXPECT_LE(s.magnitude_ns, *std::max_element(k.magnitudes.begin(), k.magnitudes.end())) << s.id;
    EXPECT_EQ(s.hold, s.kind == "stand-push");
    if (s.impact_time_s < 1e6) {
      EXPECT_GE(s.impact_time_s, 0.2 - 1e-12) << s.id;
      EXPECT_LE(s.impact_time_s, 0.8 + 1e-12) << s.id;
    }
  }
  EXPECT_GE(bodies.size(), 5u);
  EXPECT_LT(dmin, 20);
  EXPECT_GT(dmax, 340);
  EXPECT_THROW(make_scenarios(kinds, 0, 1), std::runtime_error);
  // The grid of hand-made sweeps: every combination, in order.
  ScenarioKind k{"walk-hit", "", {kWalk}, {0.2, 0.5}, false, 8, {60}, {"chest"}};
  EXPECT_EQ(grid_scenarios({k}).size(), 16u);
  try {
    scenario_kinds({"walk-hit", "moonwalk"});
    FAIL() << "expected an error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("moonwalk"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("stand-push"), std::string::npos) << e.what();
  }
}

// The stand-push idle pose (the held end of the full data's jump clip) over 16 push directions: a
// property of the controller over many runs, not of one trajectory.
struct IdleRuns {
  int n = 0, fell = 0;
  double com_drift_m = 0;  // mean horizontal distance of the final COM from the starting one
  std::vector<ScenarioResult> results;  // brute's transitions when asked for
  std::string report;
};
IdleRuns idle_runs(double magnitude_ns, TransitionConfig config, bool finish = false,
                   const data::PoseDatabase* db = nullptr) {
  const ScenarioKind idle = scenario_kinds({"stand-push"}).front();
  IdleRuns out;
  if (!std::filesystem::exists(std::filesystem::path(mocap_dir()) / idle.clips.front())) return out;
  TransitionRunner runner(db ? *db : tiny_db(), mocap_dir(), config);
  MethodUnderTest brute = runner.make_method("brute");
  for (int d = 0; d < 16; ++d) {
    Scenario s{"idle_" + std::to_string(d), idle.clips.front(), idle.times.front(), "chest", 22.5 * d, magnitude_ns,
               idle.name, true};
    const TransitionRunner::Handoff h = runner.simulate_to_handoff(s);
    ++out.n;
    out.fell += h.fell;
    if (h.trace.frames.size() > 1) {
      // The centroid of the 16 canonical joints stands in for the COM: the held pose (the trace's
      // first frame, before the impact) against the last simulated frame.
      Eigen::Vector3d d = Eigen::Vector3d::Zero();
      for (int j = 0; j < data::kCanonicalJoints; ++j) d += h.trace.frames.back()[j] - h.trace.frames.front()[j];
      d /= data::kCanonicalJoints;
      out.com_drift_m += std::hypot(d.x(), d.z()) / 16.0;
    }
    out.report += " " + std::to_string(d) + (h.fell ? ":fell" : ":up");
    if (finish) out.results.push_back(runner.finish(s, h, brute));
  }
  return out;
}

TEST(PipelineTransitions, IdleStanceStandsThroughLightPushes) {
  // Held as the mocap has it (tilted feet sinking into the ground), the old idle frame fell from
  // every start within 2 s with no push at all; levelled and grounded, the stance holds.
  TransitionConfig c;
  c.reaction_time = 2.0;       // track the held pose for 2 s ...
  c.handoff_search_hz = 0;     // ... with no early hand-off
  const IdleRuns none = idle_runs(0.0, c);
  if (none.n == 0) GTEST_SKIP() << "no full DeepMimic data (jump clip) under " << mocap_dir();
  EXPECT_EQ(none.fell, 0) << none.report;
  const IdleRuns light = idle_runs(5.0, c);
  EXPECT_LE(light.fell, 1) << "5 N·s chest pushes:" << light.report;  // observed: 0 of 16
}

TEST(PipelineTransitions, StanceLegsCarryTheWeightSoTheIdleHoldsItsPlace) {
  // Balance carries the body's weight through the stance legs as feed-forward joint torque
  // (BalanceGains::gravity_comp); without it the knees and ankles hold the weight only through PD
  // error, and after light pushes the body settles centimetres away from where it stood.
  TransitionConfig c;
  c.reaction_time = 2.0;
  c.handoff_search_hz = 0;
  const IdleRuns with = idle_runs(5.0, c);
  if (with.n == 0) GTEST_SKIP() << "no full DeepMimic data (jump clip) under " << mocap_dir();
  c.balance.gravity_comp = 0.0;
  const IdleRuns without = idle_runs(5.0, c);
  EXPECT_EQ(with.fell, 0) << with.report;
  EXPECT_LT(with.com_drift_m, 0.01) << "mean drift over 16 pushes";  // observed 0.26 cm
  EXPECT_LT(with.com_drift_m, 0.5 * without.com_drift_m) << with.com_drift_m << " vs " << without.com_drift_m;  // observed 0.26 vs 3.07 cm
}

TEST(PipelineTransitions, WalkingClipsAreTrackedUnpushed) {
  // With no push at all the ragdoll tracks walk and stealthy walk for 1.5 s from six start times each
  // without losing balance. It needs both the clip's joint rates as the PD's desired velocities
  // (TransitionConfig::target_velocity; without them the swing knee lags and lands bent) and the
  // weight carried through the stance legs (BalanceGains::gravity_comp; without it the loaded knee
  // gives way): with either off, every one of these walks fell within 1.5 s.
  TransitionConfig c;
  c.push_scale = 0.0;
  c.reaction_time = 1.5;
  c.handoff_search_hz = 0;
  const std::vector<std::string> clips = {"deepmimic/humanoid3d_walk.txt", "deepmimic/humanoid3d_stealthy_walk.txt"};
  for (const auto& clip : clips)
    if (!std::filesystem::exists(std::filesystem::path(mocap_dir()) / clip))
      GTEST_SKIP() << "no full DeepMimic data (" << clip << ") under " << mocap_dir();
  auto falls = [&](const TransitionConfig& config, std::string& report) {
    TransitionRunner runner(tiny_db(), mocap_dir(), config);  // (12 of 12 fell with either off)
    int fell = 0;
    for (const auto& clip : clips)
      for (int i = 0; i < 6; ++i) {
        const double t0 = 0.1 + 0.17 * i;
        const Scenario s{"walk_" + std::to_string(i), clip, t0, "chest", 0.0, 10.0, "walk-hit", false};
        const TransitionRunner::Handoff h = runner.simulate_to_handoff(s);
        fell += h.fell;
        if (h.fell) report += " " + clip + "@" + std::to_string(t0) + " (" + h.fall_reason + ")";
      }
    return fell;
  };
  std::string report;
  EXPECT_LE(falls(c, report), 1) << "of 12 unpushed walks fell:" << report;  // observed: 0 of 12
}

TEST(PipelineTransitions, RunningClipsAreTrackedUnpushedAcrossTheirSeams) {
  // run's and jog's cycles do not close (run's last frame has the pelvis 0.1 rad less pitched than its
  // first). Played as stored, a ragdoll started at the seam got a pelvis pitch rate twice the clip's
  // from the finite differences across it and went over forwards within 0.4 s with no push at all;
  // ClipPlayer now plays each repeat from the recorded last frame into its own frames.
  // Tracked until the pipeline's own hand-off (the first close match, at 0.2 s or later): PD tracking
  // alone does not hold a run for a whole second, so this asks what the benchmark needs.
  TransitionConfig c;
  c.push_scale = 0.0;
  // The seam handling under the assistance it was checked with (0.5 × body weight). At the default
  // external budget of 0.1 a few unpushed runs fall near the seam: tracking a run with that little
  // help is the budget issue's re-tuning, not the seam's.
  c.external_budget = 0.5;
  const std::vector<std::string> clips = {"deepmimic/humanoid3d_run.txt", "deepmimic/humanoid3d_jog.txt"};
  for (const auto& clip : clips)
    if (!std::filesystem::exists(std::filesystem::path(mocap_dir()) / clip))
      GTEST_SKIP() << "no full DeepMimic data (" << clip << ") under " << mocap_dir();
  const data::PoseDatabase* db = deepmimic_db();  // the hand-off searches the clips' own frames
  ASSERT_NE(db, nullptr);
  TransitionRunner runner(*db, mocap_dir(), c);
  int fell = 0, n = 0;
  std::string report;
  // Started within 0.1 s of each clip's seam (its duration: 0.80 and 0.83 s), so the hand-off comes
  // after the ragdoll has started from or tracked across it.
  for (const auto& clip : clips)
    for (double t0 = 0.70; t0 < 0.93; t0 += 0.025) {
      const Scenario s{"run_" + std::to_string(n), clip, t0, "chest", 0.0, 15.0, "action-hit", false};
      const TransitionRunner::Handoff h = runner.simulate_to_handoff(s);
      ++n;
      fell += h.fell;
      if (h.fell) report += " " + clip + "@" + std::to_string(t0) + " (" + h.fall_reason + ")";
    }
  // observed: 0 of 20; 9 of 20 (every run start from 0.725 s on) with the seam played as stored
  EXPECT_LE(fell, 2) << "of " << n << " unpushed runs fell:" << report;
}

TEST(PipelineTransitions, DockingRunsHandOffAtTheirOwnDistance) {
  // A docking run's hand-off distance is docking_handoff_dist, a run without docking's handoff_dist:
  // with one at "everything is close" and the other at "nothing is", the hand-off reason follows docking.
  for (bool docking : {false, true}) {
    TransitionConfig c;
    c.docking = docking;
    c.handoff_dist = 0.0;
    c.docking_handoff_dist = 1e9;
    EXPECT_EQ(c.handoff_dist_used(), docking ? 1e9 : 0.0);
    TransitionRunner runner(tiny_db(), mocap_dir(), c);
    const Scenario s{"dock_handoff", kWalk, 0.3, "chest", 0.0, 10.0, "walk-hit", false};
    const TransitionRunner::Handoff h = runner.simulate_to_handoff(s);
    if (docking) {
      EXPECT_EQ(h.reason, "close match");
      EXPECT_NEAR(h.time_since_impact, c.handoff_min_time, 1.5 / c.handoff_search_hz);
    } else {
      EXPECT_NE(h.reason, "close match");
    }
  }
}

TEST(PipelineTransitions, PushedStanceReturnsToMocapBeforeTheFallIsCalled) {
  // Right after a 20 N·s push the capture point is outside the feet in every direction. A test that
  // calls that a fall at once (capture_point_persist_s = 0) rules out any early hand-off, although
  // the body still holds a standing pose for a few tenths of a second: returning to mocap before the
  // ground (Zordan et al.) needs the loss of balance to be called only once it has persisted. Tracked
  // on with no hand-off and without stepping, most of these bodies do fall (so this is about the
  // hand-off, not balance); with stepping (stepping.h) most of them stay up.
  const data::PoseDatabase* db = deepmimic_db();
  if (!db) GTEST_SKIP() << "no full DeepMimic data (jump clip) under " << mocap_dir();
  TransitionConfig c;
  c.stepping.enabled = false;  // a step catching the capture point is no loss of balance at all
  const IdleRuns persist = idle_runs(20.0, c, false, db);
  c.capture_point_persist_s = 0.0;
  const IdleRuns at_once = idle_runs(20.0, c, false, db);
  EXPECT_LE(persist.fell, 2) << "of 16 fell:" << persist.report;               // observed 0
  EXPECT_GE(at_once.fell, persist.fell + 5) << "of 16 fell:" << at_once.report;  // observed 9 vs 0
  TransitionConfig no_handoff;
  no_handoff.reaction_time = 2.0;
  no_handoff.handoff_search_hz = 0;
  no_handoff.stepping.enabled = false;
  const IdleRuns tracked = idle_runs(20.0, no_handoff, false, db);
  EXPECT_GE(tracked.fell, 8) << "of 16 fell:" << tracked.report;  // observed 14
  no_handoff.stepping.enabled = true;
  const IdleRuns stepped = idle_runs(20.0, no_handoff, false, db);
  EXPECT_LE(stepped.fell, 4) << "with stepping, of 16 fell:" << stepped.report;  // observed 2
}

TEST(PipelineTransitions, FootLocksKeepPlantedFeetFromSliding) {
  // Light pushes on the idle, handed back to the tiny database's walking and getup frames: as the
  // matched clip plays on, the blend's decaying offset slid the planted feet (about 10 cm per
  // transition); locked, they move only as the clip's own feet do, and the release adds no jerk.
  TransitionConfig unlocked;
  unlocked.foot_lock = false;
  const IdleRuns on = idle_runs(5.0, TransitionConfig{}, true), off = idle_runs(5.0, unlocked, true);
  if (on.n == 0) GTEST_SKIP() << "no full DeepMimic data (jump clip) under " << mocap_dir();
  int low = 0, better = 0, smooth = 0;
  std::string report;
  for (std::size_t i = 0; i < on.results.size(); ++i) {
    const ScenarioResult& a = on.results[i];
    const ScenarioResult& b = off.results[i];
    low += a.foot_skate_cm < 1.0;
    better += a.foot_skate_cm < b.foot_skate_cm;
    smooth += a.jerk_ratio <= 3.0;
    report += " " + std::to_string(a.foot_skate_cm).substr(0, 4) + "/" + std::to_string(b.foot_skate_cm).substr(0, 4) +
              "(j " + std::to_string(a.jerk_ratio).substr(0, 4) + ")";
  }
  EXPECT_GE(low, 14) << "skate locked/unlocked cm:" << report;
  EXPECT_GE(better, 14) << report;
  EXPECT_GE(smooth, 14) << report;
}

TEST(PipelineTransitions, LocksOnLowSwingFeetCutSkateWithoutAddingJerk) {
  // Hits on walking and jogging clips, handed back into the matched clip: a low swing foot (below
  // 0.12 m but faster than 1 m/s) used to be left to the blend's decaying offset, which dragged it
  // along the ground by 5 to 8 cm; locked at any speed (the lock moves it with the clip's own foot) and
  // eased in, it keeps the clip's path. Compared over a grid of 24 hits, not one trajectory.
  const std::vector<std::string> clips = {"deepmimic/humanoid3d_walk.txt", "deepmimic/humanoid3d_jog.txt"};
  for (const auto& clip : clips)
    if (!std::filesystem::exists(std::filesystem::path(mocap_dir()) / clip))
      GTEST_SKIP() << "no full DeepMimic data (" << clip << ") under " << mocap_dir();
  const data::PoseDatabase* db = deepmimic_db();
  ASSERT_NE(db, nullptr);
  TransitionConfig old_locks;
  old_locks.foot_lock_speed = 1.0;  // the earlier default: only slow low feet were locked
  old_locks.foot_lock_ease_s = 0.0;
  struct Totals {
    double skate = 0;
    int skating = 0, jerky = 0;
  };
  auto run = [&](const TransitionConfig& c) {
    TransitionRunner runner(*db, mocap_dir(), c);
    MethodUnderTest brute = runner.make_method("brute");
    Totals t;
    int n = 0;
    for (const auto& clip : clips)
      for (double t0 : {0.2, 0.5, 0.8})
        for (double dir : {45.0, 135.0, 225.0, 315.0}) {
          const Scenario s{"hit_" + std::to_string(n++), clip, t0, "pelvis", dir, 45.0, "walk-hit", false};
          const ScenarioResult r = runner.finish(s, runner.simulate_to_handoff(s), brute);
          if (!std::isfinite(r.foot_skate_cm)) continue;
          t.skate += r.foot_skate_cm;
          t.skating += r.foot_skate_cm > c.max_skate_cm;
          t.jerky += r.jerk_ratio > c.max_jerk_ratio;
        }
    return t;
  };
  const Totals now = run(TransitionConfig{}), before = run(old_locks);
  const std::string report = "skate total " + std::to_string(now.skate) + " cm (before " + std::to_string(before.skate) +
                             "), over 5 cm " + std::to_string(now.skating) + " (before " + std::to_string(before.skating) +
                             "), jerk over 3 " + std::to_string(now.jerky) + " (before " + std::to_string(before.jerky) + ")";
  EXPECT_LT(now.skate, 0.7 * before.skate) << report;  // observed 13 cm against 68
  EXPECT_LE(now.skating + 2, before.skating) << report;  // observed 0 against 5
  EXPECT_LE(now.jerky, before.jerky + 1) << report;      // observed 0 against 0
}

TEST(PipelineTransitions, BlendPlacesTheClipsPlantedFeetOnTheRagdolls) {
  // Hand-made poses: every joint at 1 m height except the ankles. The roots' placement is a yaw of
  // 0.3 rad and a ground shift of (1, 0, 2); the ragdoll's ankles sit 10 / 30 cm away from the clip's.
  using Canon = std::array<Eigen::Vector3d, data::kCanonicalJoints>;
  Canon ragdoll, clip;
  ragdoll.fill(Eigen::Vector3d(0, 1, 0));
  clip.fill(Eigen::Vector3d(0, 1, 0));
  clip[data::kLAnkle] = {0.0, 0.05, 0.1};
  clip[data::kRAnkle] = {0.0, 0.05, -0.1};
  ragdoll[data::kLAnkle] = {0.1, 0.06, 0.1};
  ragdoll[data::kRAnkle] = {0.3, 0.04, -0.1};
  Placement roots;
  roots.yaw = 0.3;
  roots.translation = {1.0, 0.0, 2.0};
  // Both feet planted: the clip moves by the mean ankle offset, (0.2, 0, 0); the heading stays.
  Placement p = planted_feet_placement(ragdoll, clip, roots);
  EXPECT_DOUBLE_EQ(p.yaw, 0.3);
  EXPECT_NEAR(p.translation.x(), 1.2, 1e-12);
  EXPECT_NEAR(p.translation.y(), 0.0, 1e-12);
  EXPECT_NEAR(p.translation.z(), 2.0, 1e-12);
  // Only the right foot planted in both poses (the ragdoll's left is lifted): its own offset, heights ignored.
  ragdoll[data::kLAnkle].y() = 0.3;
  p = planted_feet_placement(ragdoll, clip, roots);
  EXPECT_NEAR(p.translation.x(), 1.3, 1e-12);
  EXPECT_NEAR(p.translation.z(), 2.0, 1e-12);
  // A foot lifted in the clip counts as not planted either; no foot planted: the roots' placement.
  clip[data::kRAnkle].y() = kFootDownM + 0.01;
  p = planted_feet_placement(ragdoll, clip, roots);
  EXPECT_DOUBLE_EQ(p.translation.x(), 1.0);
  EXPECT_DOUBLE_EQ(p.translation.z(), 2.0);
}

TEST(PipelineTransitions, UnknownMethodSpecIsAClearError) {
  TransitionRunner runner(tiny_db(), mocap_dir());
  try {
    runner.make_method("no_such_method(x=1)");
    FAIL() << "expected an error";
  } catch (const search::SearchError& e) {
    EXPECT_NE(std::string(e.what()).find("no_such_method"), std::string::npos) << e.what();
  }
}

namespace {

// Perturbed walk hits: several clip times, directions, magnitudes and bodies (not one trajectory).
std::vector<Scenario> perturbed_walk_hits(int n, std::uint64_t seed) {
  ScenarioKind k{"walk-hit", "", {kWalk}, {0.2, 0.35, 0.5, 0.65}, false, 8, {10, 25, 50}, {"chest", "pelvis", "head"}};
  return make_scenarios({k}, n, seed);
}

}  // namespace

TEST(PipelineTransitions, EveryMethodSearchesFromTheSameHandoffAndBruteHasZeroDeltaAgainstItself) {
  TransitionRunner runner(tiny_db(), mocap_dir());
  std::vector<MethodUnderTest> ms;
  for (const char* spec : {"brute", "kdtree", "rank(r=1)", "rank(r=3)"}) ms.push_back(runner.make_method(spec));
  nlohmann::json records = nlohmann::json::array();
  int differs = 0, n = 0;
  for (const auto& s : perturbed_walk_hits(12, 3)) {
    const auto h = runner.simulate_to_handoff(s);
    // The hand-off is a property of the scenario: simulating it again gives the same state.
    const auto h2 = runner.simulate_to_handoff(s);
    ASSERT_EQ(h.query, h2.query) << s.id;
    EXPECT_EQ(h.time_since_impact, h2.time_since_impact);
    if (!h.failure.empty()) continue;
    ++n;
    std::vector<ScenarioResult> rs;
    for (const auto& m : ms) rs.push_back(runner.finish(s, h, m));
    for (const auto& r : rs) {
      EXPECT_EQ(r.time_to_search_s, h.time_since_impact) << r.method;
      EXPECT_EQ(r.handoff_reason, h.reason);
      EXPECT_EQ(r.handoff_exact_dist, h.exact_dist);
      records.push_back(r.to_json());
    }
    // Exact methods agree with brute (the oracle) bit for bit; rank(r=1) is brute's answer.
    EXPECT_EQ(rs[1].matched_frame, rs[0].matched_frame);
    EXPECT_EQ(rs[1].matched_clip, rs[0].matched_clip);
    EXPECT_EQ(rs[2].matched_frame, rs[0].matched_frame);
    EXPECT_FLOAT_EQ(static_cast<float>(rs[0].match_dist), static_cast<float>(h.exact_dist));
    EXPECT_EQ(rs[1].settle_residual_cm, rs[0].settle_residual_cm);
    // rank(r=3) answers a frame at least as far as brute's, and a different one.
    EXPECT_GE(rs[3].match_dist, rs[0].match_dist);
    differs += rs[3].matched_frame != rs[0].matched_frame || rs[3].matched_clip != rs[0].matched_clip;
  }
  ASSERT_GE(n, 8);
  EXPECT_EQ(differs, n);
  const auto sum = summarise_methods(records, {"brute", "kdtree", "rank(r=1)", "rank(r=3)"},
                                     {true, true, true, false}, {"walk-hit"}, "brute", 2000, 12);
  for (const char* m : {"brute", "kdtree", "rank(r=1)"})
    for (const auto& sc : transition_scores()) {
      const auto& d = sum[m]["kinds"]["all"]["delta_vs_brute"][sc.name];
      EXPECT_EQ(d["mean"].get<double>(), 0.0) << m << " " << sc.name;
      EXPECT_EQ(d["ci95_lo"].get<double>(), 0.0);
      EXPECT_EQ(d["ci95_hi"].get<double>(), 0.0);
      EXPECT_EQ(d["ties"].get<int>(), d["n"].get<int>());
      EXPECT_EQ(d["wins"].get<int>() + d["losses"].get<int>(), 0);
    }
  // A worse match makes a bigger jump into mocap: rank(r=3) loses on blend_jump_cm more often than it wins.
  const auto& j3 = sum["rank(r=3)"]["kinds"]["all"]["delta_vs_brute"]["blend_jump_cm"];
  EXPECT_GT(j3["losses"].get<int>(), j3["wins"].get<int>());
  EXPECT_GT(j3["mean"].get<double>(), 0.0);
}

TEST(PipelineTransitions, BootstrapIntervalOnHandComputedSamples) {
  // Constant deltas: every resample mean is that constant.
  const auto c = bootstrap_mean_ci({0.5, 0.5, 0.5, 0.5}, 10000, 1);
  EXPECT_EQ(c.mean, 0.5);
  EXPECT_EQ(c.lo, 0.5);
  EXPECT_EQ(c.hi, 0.5);
  // {0, 1}: resample means are 0, 0.5, 1 with probabilities 1/4, 1/2, 1/4, so the 2.5% and 97.5%
  // quantiles of 10,000 resamples are 0 and 1 (P(fewer than 250 zeros) is negligible).
  const auto b = bootstrap_mean_ci({0.0, 1.0}, 10000, 7);
  EXPECT_EQ(b.mean, 0.5);
  EXPECT_EQ(b.lo, 0.0);
  EXPECT_EQ(b.hi, 1.0);
  EXPECT_EQ(b.n, 2);
  // 20 values 1..20 (mean 10.5, sd of the mean = sqrt(33.25/20) = 1.289): the interval is about
  // 10.5 ± 1.96 · 1.289 = [7.97, 13.03]; the percentile bootstrap lands within 0.4 of that.
  std::vector<double> v;
  for (int i = 1; i <= 20; ++i) v.push_back(i);
  const auto s = bootstrap_mean_ci(v, 10000, 12);
  EXPECT_DOUBLE_EQ(s.mean, 10.5);
  EXPECT_NEAR(s.lo, 7.97, 0.4);
  EXPECT_NEAR(s.hi, 13.03, 0.4);
  // Fixed seed: the same interval every time.
  const auto s2 = bootstrap_mean_ci(v, 10000, 12);
  EXPECT_EQ(s.lo, s2.lo);
  EXPECT_EQ(s.hi, s2.hi);
  const auto e = bootstrap_mean_ci({}, 10000, 12);
  EXPECT_EQ(e.n, 0);
  EXPECT_TRUE(std::isnan(e.mean));
}

TEST(PipelineTransitions, WinsLossesAndTiesUseTheIssueThresholds) {
  // Hand-made records: residual deltas -0.05 (tie), -1 (win), +2 (loss); time deltas 0.005 (tie) ...
  nlohmann::json recs = nlohmann::json::array();
  const double br[] = {3.0, 4.0, 5.0}, mr[] = {2.95, 3.0, 7.0};
  const double bt[] = {1.0, 1.0, 1.0}, mt[] = {1.005, 1.2, 0.5};
  for (int i = 0; i < 3; ++i) {
    const std::string id = "s" + std::to_string(i);
    recs.push_back({{"method", "brute"}, {"scenario_id", id}, {"kind", "k"}, {"settle_residual_cm", br[i]},
                    {"time_to_mocap_s", bt[i]}, {"success", true}});
    recs.push_back({{"method", "m"}, {"scenario_id", id}, {"kind", "k"}, {"settle_residual_cm", mr[i]},
                    {"time_to_mocap_s", mt[i]}, {"success", i == 0}, {"fell", i == 2}, {"rest_detected", false}});
  }
  const auto sum = summarise_methods(recs, {"brute", "m"}, {true, false}, {"k"}, "brute", 1000, 12);
  const auto& m = sum["m"]["kinds"]["k"];
  EXPECT_NEAR(m["success_rate"].get<double>(), 1.0 / 3, 1e-12);
  EXPECT_NEAR(m["fell_rate"].get<double>(), 1.0 / 3, 1e-12);
  EXPECT_EQ(m["rest_detected_rate"].get<double>(), 0.0);
  const auto& dr = m["delta_vs_brute"]["settle_residual_cm"];
  EXPECT_EQ(dr["ties"].get<int>(), 1);
  EXPECT_EQ(dr["wins"].get<int>(), 1);
  EXPECT_EQ(dr["losses"].get<int>(), 1);
  EXPECT_NEAR(dr["mean"].get<double>(), (-0.05 - 1.0 + 2.0) / 3, 1e-12);
  const auto& dt = m["delta_vs_brute"]["time_to_mocap_s"];
  EXPECT_EQ(dt["ties"].get<int>(), 1);
  EXPECT_EQ(dt["losses"].get<int>(), 1);
  EXPECT_EQ(dt["wins"].get<int>(), 1);
  // Brute succeeded in all three, m only in s0: failure Δ 0, +1, +1.
  const auto& df = m["delta_vs_brute"]["failed"];
  EXPECT_EQ(df["ties"].get<int>(), 1);
  EXPECT_EQ(df["losses"].get<int>(), 2);
  EXPECT_EQ(df["wins"].get<int>(), 0);
  EXPECT_NEAR(df["mean"].get<double>(), 2.0 / 3, 1e-12);
  EXPECT_LE(df["ci95_lo"].get<double>(), df["mean"].get<double>());
  EXPECT_TRUE(m["delta_vs_brute"]["blend_jump_cm"]["mean"].is_null());  // no values: null, not 0
  EXPECT_EQ(sum["m"]["kinds"]["all"]["n"].get<int>(), 3);
}

TEST(PipelineTransitions, RankLadderAnswersDistinctFramesInDistanceOrder) {
  // 1-d points 0, 0.1, ..., 1.9 on one clip at 10 Hz (0.1 s apart) and a second clip at 1 s apart.
  std::vector<float> base;
  std::vector<int> clip;
  std::vector<double> time;
  for (int i = 0; i < 20; ++i) { base.push_back(0.1f * i); clip.push_back(0); time.push_back(0.1 * i); }
  for (int i = 0; i < 3; ++i) { base.push_back(0.05f + 0.5f * i); clip.push_back(1); time.push_back(1.0 * i); }
  const search::MatrixView bv{base.data(), static_cast<std::int64_t>(clip.size()), 1};
  const float q = 0.0f;
  auto answer = [&](int r) {
    RankIndex idx(r, clip, time);
    idx.build(bv);
    std::int64_t id = -2;
    float d = 0;
    idx.search({&q, 1, 1}, 1, &id, &d);
    return id;
  };
  EXPECT_EQ(answer(1), 0);   // 0.0 (clip 0, t = 0)
  EXPECT_EQ(answer(2), 20);  // 0.05 (clip 1, t = 0); clip 0's rows at t < 0.5 s count with row 0
  EXPECT_EQ(answer(3), 5);   // 0.5 (clip 0, t = 0.5: the first frame 0.5 s from row 0)
  EXPECT_EQ(answer(4), 21);  // 0.55 (clip 1, t = 1)
  EXPECT_EQ(answer(5), 10);  // 1.0 (clip 0, t = 1.0)
  EXPECT_EQ(answer(50), search::kNoId);  // fewer distinct frames than that
  EXPECT_EQ(parse_rank_spec("rank(r=10)"), 10);
  for (const char* bad : {"rank", "rank(r=0)", "rank(r=x)", "rank(k=2)"}) {
    EXPECT_TRUE(is_rank_spec(bad));
    EXPECT_THROW(parse_rank_spec(bad), search::SearchError) << bad;
  }
}

TEST(PipelineTransitions, WindowedSearchFromAnExactMocapStateFindsThatFrame) {
  TransitionConfig cfg;
  cfg.window = 3;  // frames 10, 11, 12 of the walk against windows of three consecutive database frames
  TransitionRunner runner(tiny_db(), mocap_dir(), cfg);
  EXPECT_EQ(runner.dim(), 3 * runner.feature_dim());
  EXPECT_LT(runner.row_count(), TransitionRunner(tiny_db(), mocap_dir()).row_count());  // clip starts drop out
  MethodUnderTest brute = runner.make_method("brute");
  const double t = 12 * 0.033332;
  const TransitionRunner::Handoff h = runner.handoff_from_mocap(kWalk, t);
  ASSERT_TRUE(h.failure.empty());
  EXPECT_EQ(static_cast<int>(h.query.size()), runner.dim());
  EXPECT_EQ(static_cast<int>(h.stream.size()), runner.dim());  // three poses, one feature row each
  EXPECT_LT(h.exact_dist, 4e-3);
  Scenario s{"no_impact", kWalk, t, "chest", 0, 0, "", false};
  const ScenarioResult r = runner.finish(s, h, brute);
  EXPECT_EQ(r.matched_clip, kWalk);
  EXPECT_EQ(r.matched_frame, 12);  // the window's last frame
  EXPECT_TRUE(r.success) << r.failure_reason;
  TransitionConfig bad;
  bad.window = 3;
  bad.handoff_search_hz = 60;  // not the database rate
  EXPECT_THROW(TransitionRunner(tiny_db(), mocap_dir(), bad), std::runtime_error);
}

TEST(PipelineTransitions, SettleHandsBackAtTheClosestPoseItReached) {
  // The settle is looked ahead and the blend starts from its closest pose to the matched frame: on
  // the same hand-offs that never scores worse than blending from wherever the settle stopped, and
  // scores better wherever the settle drifted away after its best (a moving body held at a frame).
  TransitionConfig at_best, at_stop;
  at_stop.settle_at_best = false;
  TransitionRunner a(tiny_db(), mocap_dir(), at_best), b(tiny_db(), mocap_dir(), at_stop);
  const MethodUnderTest ma = a.make_method("brute"), mb = b.make_method("brute");
  int n = 0, better = 0;
  for (const auto& s : perturbed_walk_hits(16, 5)) {
    const auto h = a.simulate_to_handoff(s);
    if (!h.failure.empty()) continue;
    const ScenarioResult ra = a.finish(s, h, ma), rb = b.finish(s, h, mb);
    ASSERT_EQ(ra.matched_frame, rb.matched_frame) << s.id;
    ++n;
    EXPECT_LE(ra.settle_residual_cm, rb.settle_residual_cm + 1e-9) << s.id;
    EXPECT_LE(ra.sim_seconds, rb.sim_seconds + 1e-9) << s.id;
    EXPECT_LE(ra.trace.frames.size(), rb.trace.frames.size()) << s.id;
    better += ra.settle_residual_cm < rb.settle_residual_cm - 0.1;
  }
  ASSERT_GE(n, 12);
  EXPECT_GE(better, 1) << "of " << n;  // observed 3 of 16
}

TEST(PipelineTransitions, AssistanceLetsGoOfAPushedBodySoHeavyHitsStillFall) {
  // Root assistance helps the ragdoll track its clip; it must not hold up a body a heavy hit has
  // knocked off balance. It lets go while the capture point is far from the clip's, so 60 N·s hits
  // on the walk fall about as often as with no assistance at all, and more often than with an
  // assistance that never lets go.
  auto falls = [&](TransitionConfig c) {
    c.handoff_search_hz = 0;  // no early hand-off: every body is simulated to its outcome
    c.reaction_time = 1.2;
    TransitionRunner runner(tiny_db(), mocap_dir(), c);
    ScenarioKind k{"fall", "", {kWalk}, {0.2, 0.5}, false, 8, {60}, {"chest"}};
    int fell = 0;
    for (const auto& s : grid_scenarios({k})) fell += runner.simulate_to_handoff(s).fell;
    return fell;
  };
  TransitionConfig released, holding, none;
  // The letting go matters only for an assistance strong enough to hold a body up: at the default
  // external budget (0.1 × body weight) even one that never lets go holds up none of these hits, so
  // this runs at the 0.5 × body weight the release was designed under.
  for (TransitionConfig* c : {&released, &holding, &none}) c->external_budget = 0.5;
  holding.assist_release_cp_m = std::numeric_limits<double>::infinity();
  none.assist = false;
  const int f_released = falls(released), f_holding = falls(holding), f_none = falls(none);
  EXPECT_GE(f_released, f_holding + 3) << f_released << " vs " << f_holding << " of 16";  // observed 16 vs 7
  EXPECT_GE(f_released, f_none - 2) << f_released << " vs " << f_none << " of 16";        // observed 16 vs 16
}
