// Transitions end to end on the tiny data (DeepMimic walk + getup): the no-impact round trip, seeded
// determinism, and bad method specs.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <string>
#include <unistd.h>

#include "datasets_tools/data_dir.h"
#include "bench/pipeline/transitions.h"
#include "datasets_tools/database.h"
#include "search/index.h"

using namespace posebench;
using namespace posebench::pipeline;

namespace {

std::string mocap_dir() { return posebench::data::resolve_data_dir(); }

// The tiny database, every clip in the base, built once into a temp folder.
const data::PoseDatabase& tiny_db() {
  static const data::PoseDatabase db = [] {
    data::DatabaseSpec spec;
    spec.name = "tiny";
    spec.holdout_every = 0;
    const std::string out = (std::filesystem::temp_directory_path() /
                             ("posebench_pipeline_test_db_" + std::to_string(::getpid()))).string();
    data::build_database(spec, mocap_dir(), out);
    data::PoseDatabase d = data::load_database(out, false);
    std::filesystem::remove_all(out);
    return d;
  }();
  return db;
}

const std::string kWalk = "tiny/deepmimic/humanoid3d_walk.txt";

}  // namespace

TEST(PipelineTransitions, NoImpactFromAnExactMocapStateFindsThatFrame) {
  TransitionRunner runner(tiny_db(), mocap_dir());
  MethodUnderTest brute = runner.make_method("brute");
  // Walk frame 12 at the database's 30 Hz is source frame 12 (the walk is 30 Hz).
  const double t = 12 * 0.033332;
  const TransitionRunner::Handoff h = runner.handoff_from_mocap(kWalk, t);
  ASSERT_TRUE(h.failure.empty());
  EXPECT_LT(h.exact_dist, 2e-3);  // the ragdoll's pose features equal the database row's
  Scenario s{"no_impact", kWalk, t, "chest", 0, 0};
  const ScenarioResult r = runner.finish(s, h, brute);
  EXPECT_EQ(r.matched_clip, kWalk);
  EXPECT_EQ(r.matched_frame, 12);
  EXPECT_LT(r.match_dist, 2e-3);
  EXPECT_NEAR(r.match_ratio, 1.0, 1e-3);
  EXPECT_LT(r.settle_residual_cm, 0.5);  // ≈ 0: already on the frame, settling ends at once
  EXPECT_TRUE(r.settled);
  EXPECT_TRUE(r.success) << r.failure_reason;
  EXPECT_LT(r.blend_discontinuity, 2.0);  // blending a pose into itself adds no jerk
}

TEST(PipelineTransitions, TwoRunsWithOneSeedGiveIdenticalScores) {
  auto run = [] {
    TransitionRunner runner(tiny_db(), mocap_dir());
    MethodUnderTest m = runner.make_method("brute");
    std::vector<nlohmann::json> out;
    for (const auto& s : make_scenarios({kWalk}, 3, 7)) {
      const auto h = runner.simulate_to_handoff(s);
      nlohmann::json j = runner.finish(s, h, m).to_json();
      j.erase("latency_us");  // the only wall-clock field
      out.push_back(j);
    }
    return out;
  };
  const auto a = run(), b = run();
  ASSERT_EQ(a.size(), 3u);
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i].dump(), b[i].dump());
}

TEST(PipelineTransitions, ScenarioGridIsSeededAndCoversTheFactors) {
  const auto a = make_scenarios(default_scenario_clips(), 200, 1), b = make_scenarios(default_scenario_clips(), 200, 1);
  ASSERT_EQ(a.size(), 200u);
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i].id, b[i].id);
  const auto all = make_scenarios(default_scenario_clips(), 0, 1);
  EXPECT_EQ(all.size(), 7u * 3 * 8 * 3 * 3);
  EXPECT_NE(make_scenarios(default_scenario_clips(), 200, 2)[0].id, a[0].id);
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
