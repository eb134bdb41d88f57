// Capture-point stepping (bench/pipeline/stepping.h) on the stand-push idle pose (the full data's jump
// clip, held): properties over many perturbed or differently pushed runs, never one trajectory. The
// push levels are the targets less a margin; the figures they were set from are the push
// benchmark's (`posebench pushes`, docs/transitions.md "Stepping").
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <string>

#include "bench/pipeline/handoff.h"
#include "bench/pipeline/pushes.h"
#include "bench/pipeline/scenarios.h"
#include "bench/pipeline/transition_context.h"
#include "datasets_tools/data_dir.h"
#include "tests/tiny_database_testing.h"

using namespace posebench;
using namespace posebench::pipeline;

namespace {

std::string mocap_dir() { return data::resolve_data_dir(); }

bool have_idle() {
  return std::filesystem::exists(std::filesystem::path(mocap_dir()) / scenario_kinds({"stand-push"}).front().clips.front());
}

const data::PoseDatabase& tiny_db() { return posebench::testing::tiny_pipeline_db("stepping_test_db"); }

// The standing rows of the push benchmark for one direction and magnitude over 10 perturbed starts.
nlohmann::json standing(const std::string& direction, double magnitude) {
  PushOptions o;
  o.directions = {direction};
  o.magnitudes = {magnitude};
  o.starts = 10;
  o.walking = false;
  o.quiet = true;
  const nlohmann::json doc = run_pushes(tiny_db(), mocap_dir(), TransitionConfig{}, o);
  return doc.at("standing").at(0);
}

// One idle push simulated with balance alone deciding (no hand-off before `seconds`).
Handoff idle_push(const TransitionContext& ctx, double direction_deg, double magnitude) {
  return simulate_to_handoff(ctx, idle_push_scenario(direction_deg, magnitude));
}

TransitionConfig balance_alone(double seconds) {
  TransitionConfig c;
  c.handoff_search_hz = 0;
  c.reaction_time = seconds + 1.0;
  c.max_fall_time = seconds;
  return c;
}

}  // namespace

TEST(PipelineStepping, StepsCatchPushesAnklesAndHipsCannot) {
  if (!have_idle()) GTEST_SKIP() << "no full DeepMimic data (jump clip) under " << mocap_dir();
  // Targets 40 forward, 30 sideways and backward (push benchmark, >= 9 of 10 starts), less 5 N·s.
  for (const auto& [dir, m] : std::vector<std::pair<std::string, double>>{{"forward", 35}, {"left", 25}, {"right", 25}, {"backward", 25}}) {
    const nlohmann::json row = standing(dir, m);
    const auto& st = row.at("stepping");
    EXPECT_GE(st.at("held").get<int>(), 9) << dir << " " << m << " N·s with stepping: " << st.dump();
    EXPECT_GE(st.at("steps_max").get<int>(), 1) << dir << ": held by a step";
    EXPECT_LE(st.at("steps_max").get<int>(), 3) << dir;
    // Every step of at least 9 of the 10 runs lands within 3 cm of its plan.
    EXPECT_GE(st.at("runs_every_step_within_3cm").get<int>(), 9) << dir << ": " << st.dump();
    // The same pushes without stepping fall (the balance's capture-point test): stepping is what holds them.
    EXPECT_LE(row.at("no_stepping").at("held").get<int>(), 1) << dir << " " << m << " N·s without stepping";
  }
}

TEST(PipelineStepping, LegsNeverCrossInSixteenDirections) {
  if (!have_idle()) GTEST_SKIP() << "no full DeepMimic data (jump clip) under " << mocap_dir();
  const TransitionContext ctx(tiny_db(), mocap_dir(), balance_alone(2.0));
  int stepped = 0, close = 0;
  std::string report;
  for (int d = 0; d < 16; ++d) {
    const Handoff h = idle_push(ctx, 22.5 * d, 30.0);
    ASSERT_TRUE(h.failure.empty()) << h.failure;
    stepped += h.steps > 0;
    // Every landed step on its own side of the stance foot, across the hips' axis at its lift-off (a
    // body turned by the steps makes any one fixed axis meaningless): never across, and in nearly every
    // direction at least 12 cm out (min_width 14 cm less tracking; observed: 15 of 16, the 16th 8.6 cm).
    double closest = 1e9;
    for (const StepRecord& st : h.step_records) closest = std::min(closest, st.width_m());
    if (h.step_records.empty()) continue;
    EXPECT_GT(closest, 0.0) << "push toward " << 22.5 * d << "°: a step landed across the stance foot (" << closest << " m)";
    close += closest < 0.12;
    report += " " + std::to_string(static_cast<int>(22.5 * d)) + "°:" + std::to_string(closest).substr(0, 6);
  }
  EXPECT_LE(close, 2) << "directions with a step landing within 12 cm across:" << report;
  EXPECT_GE(stepped, 8) << "30 N·s pushes in 16 directions: most need a step";
}

TEST(PipelineStepping, APushNoStepCanCatchStillFallsAndComesToRest) {
  if (!have_idle()) GTEST_SKIP() << "no full DeepMimic data (jump clip) under " << mocap_dir();
  const TransitionContext ctx(tiny_db(), mocap_dir(), balance_alone(3.0));
  int fell = 0, rested = 0;
  for (int d = 0; d < 4; ++d) {
    const Handoff h = idle_push(ctx, 90.0 * d, 90.0);
    ASSERT_TRUE(h.failure.empty()) << h.failure;
    fell += h.fell;
    rested += h.rest_detected;
    EXPECT_LE(h.steps, 3);
  }
  EXPECT_EQ(fell, 4) << "90 N·s pushes";
  EXPECT_GE(rested, 3) << "a fall comes to rest within 3 s";
}

TEST(PipelineStepping, NoSteppingOptionAndTheTunablesReachTheController) {
  if (!have_idle()) GTEST_SKIP() << "no full DeepMimic data (jump clip) under " << mocap_dir();
  TransitionConfig off = balance_alone(2.0);
  off.stepping.enabled = false;
  const TransitionContext on_ctx(tiny_db(), mocap_dir(), balance_alone(2.0)), off_ctx(tiny_db(), mocap_dir(), off);
  const Handoff with = idle_push(on_ctx, 0, 30), without = idle_push(off_ctx, 0, 30);
  EXPECT_GE(with.steps, 1);
  EXPECT_FALSE(std::isnan(with.first_step_s));
  EXPECT_LT(with.first_step_s, 0.1) << "a step is decided and taken at once";
  EXPECT_EQ(without.steps, 0);
  EXPECT_TRUE(std::isnan(without.first_step_s));
  // The balance layer's trace fields: a capture point on every simulated frame, step targets while swinging.
  int targets = 0, cps = 0;
  for (std::size_t k = static_cast<std::size_t>(with.trace.phase_start("simulation")); k < with.trace.frames.size(); ++k) {
    cps += with.trace.capture_point[k].allFinite();
    targets += with.trace.step_target[k].allFinite();
  }
  EXPECT_EQ(cps, static_cast<int>(with.trace.frames.size()) - with.trace.phase_start("simulation"));
  EXPECT_GT(targets, 5);
}

TEST(PipelineStepping, PushBenchmarkRefusesBadOptionsNamingThem) {
  EXPECT_EQ(push_direction_deg("left"), 90.0);
  EXPECT_EQ(push_direction_deg("45"), 45.0);
  for (const char* bad : {"sideways", "", "45x", "nan", "inf"}) {
    try {
      push_direction_deg(bad);
      ADD_FAILURE() << "accepted direction \"" << bad << "\"";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("direction"), std::string::npos) << e.what();
    }
  }
  // Standing options are checked with walking off (an accepted bad option then runs only the standing grid).
  auto refused = [](PushOptions o, const std::string& names, bool walking = false) {
    o.walking = walking;
    o.quiet = true;
    try {
      run_pushes(tiny_db(), mocap_dir(), TransitionConfig{}, o);
      ADD_FAILURE() << "accepted bad " << names;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(names), std::string::npos) << e.what();
    }
  };
  PushOptions o;
  o.starts = 0;
  refused(o, "--starts");
  o = PushOptions{};
  o.min_held = 11;
  refused(o, "--min-held");
  o = PushOptions{};
  o.seconds = 0;
  refused(o, "--seconds");
  o = PushOptions{};
  o.magnitudes = {10, -5};
  refused(o, "magnitudes");
  o = PushOptions{};
  o.walk_magnitudes = {20, std::nan("")};
  refused(o, "--walk-magnitudes", true);
  o = PushOptions{};
  o.walk_magnitudes = {-20};
  refused(o, "--walk-magnitudes", true);
  o = PushOptions{};
  o.walk_times = 0;
  refused(o, "--walk-times", true);
}

// The walking baseline: the walk clip unpushed at impact times over its gait cycle, with the root
// assistance and without it. The walker tracks the clip's joint angles with PD alone; what keeps it up
// is the capped assistance, so without it most unpushed walks fall, and no external force acts at all.
TEST(PipelineStepping, UnpushedWalksHoldWithTheAssistanceAndMostlyFallWithoutIt) {
  const std::string walk = "deepmimic/humanoid3d_walk.txt";
  if (!std::filesystem::exists(std::filesystem::path(mocap_dir()) / walk))
    GTEST_SKIP() << "no full DeepMimic data (walk clip) under " << mocap_dir();
  PushOptions o;
  o.directions = {};
  o.magnitudes = {};
  o.walk_clips = {walk};
  o.walk_directions = {"forward"};
  o.walk_magnitudes = {};
  o.walk_times = 8;
  o.seconds = 2.0;
  o.quiet = true;
  const nlohmann::json doc = run_pushes(tiny_db(), mocap_dir(), TransitionConfig{}, o);
  EXPECT_TRUE(doc.at("walking").empty());
  ASSERT_EQ(doc.at("walking_baseline").size(), 1u);
  const nlohmann::json& row = doc.at("walking_baseline").at(0);
  EXPECT_EQ(row.at("clip"), walk);
  const int assisted = row.at("assisted").at("held").get<int>(), alone = row.at("unassisted").at("held").get<int>();
  EXPECT_EQ(row.at("assisted").at("runs").get<int>(), 8);
  EXPECT_EQ(row.at("unassisted").at("runs").get<int>(), 8);
  EXPECT_GE(assisted, 6) << row.dump();
  EXPECT_LE(alone, 3) << row.dump();
  EXPECT_EQ(row.at("unassisted").at("external_peak_bw_max").get<double>(), 0.0) << row.dump();
}
