// The method under test in the loop (handoff.h: HandoffSearch; loop_latency.h): a searcher's answer
// arrives on the frame its latency says and the hand-off acts on the pose it was asked about, from the
// state the simulation has reached by then; one search is out at a time; latency to frames; and the
// --latency-us assignments.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <unistd.h>

#include "bench/pipeline/loop_latency.h"
#include "bench/pipeline/transitions.h"
#include "datasets_tools/data_dir.h"
#include "search/brute.h"
#include "tests/tiny_database_testing.h"

using namespace posebench;
using namespace posebench::pipeline;

namespace {

std::string mocap_dir() { return data::resolve_data_dir(); }

const data::PoseDatabase& tiny_db() { return posebench::testing::tiny_pipeline_db("pipeline_inloop_db"); }

// Light walk hits: the body keeps its feet for a while after each.
std::vector<Scenario> walk_hits(int n) {
  ScenarioKind k{"walk-hit", "", {"tiny/deepmimic/humanoid3d_walk.txt"}, {0.2, 0.5}, false, 4, {10, 20}, {"chest", "pelvis"}};
  return make_scenarios({k}, n, 7);
}

// A searcher with a fixed answer distance that records the poses it is asked about.
struct Recording {
  std::vector<std::vector<float>> asked;
  double answer = 0;
  HandoffSearch search(int delay) {
    HandoffSearch s;
    s.delay_frames = delay;
    s.distance = [this](const std::vector<float>& q) {
      asked.push_back(q);
      return answer;
    };
    return s;
  }
};

}  // namespace

TEST(PipelineInLoop, LatencyBecomesFramesOfTheSharedBudget) {
  EXPECT_EQ(delay_frames(0, 1000, 1), 0);
  EXPECT_EQ(delay_frames(50, 1000, 1), 1);     // any latency answers a frame later at the earliest
  EXPECT_EQ(delay_frames(1000, 1000, 1), 1);
  EXPECT_EQ(delay_frames(1000.5, 1000, 1), 2);
  EXPECT_EQ(delay_frames(10, 1000, 64), 1);    // 15.625 µs per character
  EXPECT_EQ(delay_frames(100, 1000, 64), 7);   // 6.4 → 7
  EXPECT_EQ(delay_frames(100, 1000, 256), 26); // 3.90625 µs per character: 25.6 → 26
}

TEST(PipelineInLoop, LatencyAssignmentsKeepTheSpecsOwnEquals) {
  std::map<std::string, double> m;
  parse_latency_assignment("bbd(eps=0.2)=40", "--latency-us", m);
  parse_latency_assignment("kdtree=12.5", "--latency-us", m);
  EXPECT_EQ(m.at("bbd(eps=0.2)"), 40.0);
  EXPECT_EQ(m.at("kdtree"), 12.5);
  for (const char* bad : {"kdtree", "kdtree=", "=3", "kdtree=-1", "kdtree=nan", "kdtree=inf", "kdtree=3us"}) {
    try {
      parse_latency_assignment(bad, "--latency-us", m);
      ADD_FAILURE() << bad << " was accepted";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("--latency-us"), std::string::npos) << e.what();
    }
  }
}

TEST(PipelineInLoop, AnAnswerArrivesOnItsFrameAndActsOnThePoseAskedAbout) {
  TransitionRunner runner(tiny_db(), mocap_dir());
  const double fps = runner.config().fps;
  int checked = 0;
  for (const Scenario& s : walk_hits(6)) {
    Recording on_time;
    const Handoff h0 = runner.simulate_to_handoff(s, on_time.search(0));
    if (!h0.failure.empty()) continue;
    // Every answer is close, so the first search from handoff_min_time on decides.
    ASSERT_EQ(h0.reason, "close match") << s.id;
    ASSERT_FALSE(on_time.asked.empty());
    EXPECT_EQ(h0.query, on_time.asked.back());
    EXPECT_EQ(h0.delay_frames, 0);
    for (int d : {1, 4, 9}) {
      Recording late;
      const Handoff h = runner.simulate_to_handoff(s, late.search(d));
      ASSERT_TRUE(h.failure.empty()) << s.id << " delay " << d;
      EXPECT_EQ(h.reason, "close match");
      EXPECT_EQ(h.delay_frames, d);
      // The same search was asked (the simulation is the same up to it); the hand-off acts on that
      // pose, d frames later, from the state reached then.
      ASSERT_EQ(late.asked.size(), on_time.asked.size()) << d;
      EXPECT_EQ(h.query, on_time.asked.back());
      EXPECT_EQ(h.exact_dist, h0.exact_dist);
      EXPECT_NEAR(h.time_since_impact, h0.time_since_impact + d / fps, 1e-9) << d;
      ASSERT_EQ(h.state.size(), h0.state.size());
      EXPECT_GT((h.state[0].position - h0.state[0].position).norm(), 0.0) << d;
    }
    ++checked;
  }
  EXPECT_GE(checked, 4);
}

TEST(PipelineInLoop, OneSearchIsOutAtATimeAndTheRequestWaitsForItsAnswer) {
  TransitionRunner runner(tiny_db(), mocap_dir());
  const double fps = runner.config().fps;
  int checked = 0;
  for (const Scenario& s : walk_hits(6)) {
    Recording prompt, slow;
    prompt.answer = slow.answer = std::numeric_limits<double>::infinity();  // never close: the request decides
    const Handoff h0 = runner.simulate_to_handoff(s, prompt.search(0));
    const Handoff h = runner.simulate_to_handoff(s, slow.search(5));
    if (!h0.failure.empty() || !h.failure.empty()) continue;
    EXPECT_NE(h0.reason, "close match");
    EXPECT_EQ(h.reason, h0.reason) << s.id;  // the same request (the simulations agree up to it) ...
    // ... acted on 5 frames later, about the pose at the request (the recorded stream goes on to the state).
    EXPECT_NEAR(h.time_since_impact, h0.time_since_impact + 5 / fps, 1e-9) << s.id;
    EXPECT_EQ(h.query, h0.query);
    // At 30 Hz a search every 2 frames on time; 5 frames late, one every 6: a third as many.
    EXPECT_LE(slow.asked.size() * 2, prompt.asked.size()) << s.id;
    EXPECT_GT(slow.asked.size(), 0u);
    ++checked;
  }
  EXPECT_GE(checked, 4);
}
