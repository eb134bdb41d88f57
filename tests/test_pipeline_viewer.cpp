// The viewer scores (settle_blend.h: viewer_scores) on hand-made traces at 60 fps: a clean hand-back
// scores 0, a velocity pop, a float and a hold each score what they are; and the success test fails
// every result past the truth issue's thresholds (0.5 m/s, 0.1 s).
#include <gtest/gtest.h>

#include <cmath>

#include "bench/pipeline/scores.h"
#include "bench/pipeline/settle_blend.h"

using namespace posebench;
using namespace posebench::pipeline;
using Eigen::Vector3d;

namespace {

constexpr double kFps = 60.0;
constexpr int kFrames = 40;

// A body and the clip it joins both walking along x at 1 m/s, feet on the ground.
Trace walking() {
  Trace t;
  for (int i = 0; i < kFrames; ++i) {
    CanonPose p;
    for (auto& j : p) j = Vector3d(i / kFps, 1.0, 0.0);
    t.add(p, 0.0, 0.0);
    t.clip_root.back() = Vector3d(i / kFps, 1.0, 0.0);
  }
  return t;
}

void set_root(Trace& t, int i, const Vector3d& p) {
  for (auto& j : t.frames[static_cast<std::size_t>(i)]) j = p;
}

ScenarioResult scored(const Trace& t) {
  ScenarioResult r;
  viewer_scores(t, 0, kFrames, kFps, r);
  return r;
}

}  // namespace

TEST(PipelineViewer, ACleanHandBackScoresZero) {
  const ScenarioResult r = scored(walking());
  EXPECT_NEAR(r.root_velocity_jump_mps, 0.0, 1e-9);
  EXPECT_EQ(r.float_s, 0.0);
  EXPECT_EQ(r.hold_s, 0.0);
}

TEST(PipelineViewer, AVelocityPopIsItsSizeLessTheClipsOwn) {
  Trace t = walking();
  // From frame 20 on the body moves at 2.2 m/s: one velocity change of 1.2 m/s.
  for (int i = 20; i < kFrames; ++i) set_root(t, i, Vector3d(20 / kFps + (i - 20) * 2.2 / kFps, 1.0, 0.0));
  EXPECT_NEAR(scored(t).root_velocity_jump_mps, 1.2, 1e-9);
  // The clip making the same change itself: nothing is left that the transition added.
  for (int i = 20; i < kFrames; ++i) t.clip_root[static_cast<std::size_t>(i)] = t.frames[static_cast<std::size_t>(i)][0];
  EXPECT_NEAR(scored(t).root_velocity_jump_mps, 0.0, 1e-9);
}

TEST(PipelineViewer, FloatingCountsFramesOffTheGroundWhileTheTargetIsOnIt) {
  Trace t = walking();
  for (int i = 10; i < 22; ++i) t.lowest[static_cast<std::size_t>(i)] = 0.08;  // 12 frames 8 cm up
  EXPECT_NEAR(scored(t).float_s, 12 / kFps, 1e-12);
  // A target frame in the air (a jump) makes the same height no float.
  for (int i = 10; i < 22; ++i) t.clip_lowest[static_cast<std::size_t>(i)] = 0.3;
  EXPECT_EQ(scored(t).float_s, 0.0);
  // Sinking below the ground is not floating.
  Trace low = walking();
  for (int i = 0; i < kFrames; ++i) low.lowest[static_cast<std::size_t>(i)] = -0.03;
  EXPECT_EQ(scored(low).float_s, 0.0);
}

TEST(PipelineViewer, AStatueIsHeldWhileTheClipMoves) {
  Trace t = walking();
  for (int i = 5; i < 35; ++i) set_root(t, i, Vector3d(5 / kFps, 1.0, 0.0));  // stands still, frames 5..34
  // Frame pairs (i, i+1) inside the stop: 5..33, 29 of them.
  EXPECT_NEAR(scored(t).hold_s, 29 / kFps, 1e-12);
  // A clip that stands still too: no statue.
  for (int i = 0; i < kFrames; ++i) t.clip_root[static_cast<std::size_t>(i)] = Vector3d(0, 1, 0);
  EXPECT_EQ(scored(t).hold_s, 0.0);
}

TEST(PipelineViewer, NoSuccessPastTheViewerThresholds) {
  const TransitionConfig c;
  auto judged = [&](double jump, double floating) {
    ScenarioResult r;
    r.settle_residual_cm = 1;
    r.foot_skate_cm = 0;
    r.jerk_ratio = 1;
    r.penetration_cm = 0;
    r.time_to_mocap_s = 1;
    r.root_velocity_jump_mps = jump;
    r.float_s = floating;
    judge(c, r);
    return r;
  };
  EXPECT_TRUE(judged(0.5, 0.1).success);
  const ScenarioResult pop = judged(0.6, 0.0);
  EXPECT_FALSE(pop.success);
  EXPECT_EQ(pop.failure_reason, "root velocity jump 0.60 m/s over 0.50 m/s");
  const ScenarioResult fl = judged(0.0, 0.15);
  EXPECT_FALSE(fl.success);
  EXPECT_EQ(fl.failure_reason, "floating 0.15 s over 0.10 s");
  EXPECT_FALSE(judged(NAN, 0.0).success);  // not measured is not a pass
}
