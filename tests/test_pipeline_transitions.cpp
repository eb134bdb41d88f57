// Transitions end to end on the tiny data (DeepMimic walk + getup): the no-impact round trip, seeded
// determinism, and bad method specs.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <map>
#include <string>
#include <unistd.h>

#include "datasets_tools/data_dir.h"
#include "bench/pipeline/transitions.h"
#include "datasets_tools/database.h"
#include "search/index.h"
#include "search/brute.h"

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
    data::build_database(spec, mocap_dir(), out, search::exact_knn);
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
  Scenario s{"no_impact", kWalk, t, "chest", 0, 0, "", false};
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
    ScenarioKind k{"walk-hit", "", {kWalk}, {0.2, 0.5}, false, 8, {10, 40}, {"chest"}};
    for (const auto& s : make_scenarios({k}, 3, 7)) {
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

TEST(PipelineTransitions, ScenarioGridIsSeededAndSharedEquallyAcrossKinds) {
  const auto& kinds = scenario_kinds();
  const auto a = make_scenarios(kinds, 200, 1), b = make_scenarios(kinds, 200, 1);
  ASSERT_EQ(a.size(), 200u);
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i].id, b[i].id);
  std::map<std::string, int> per_kind;
  for (const auto& s : a) ++per_kind[s.kind];
  ASSERT_EQ(per_kind.size(), kinds.size());
  for (const auto& [k, n] : per_kind) EXPECT_EQ(n, 50) << k;
  std::size_t grid = 0;
  for (const auto& k : kinds) grid += k.clips.size() * k.times.size() * k.directions * k.magnitudes.size() * k.bodies.size();
  EXPECT_EQ(make_scenarios(kinds, 0, 1).size(), grid);
  EXPECT_NE(make_scenarios(kinds, 200, 2)[0].id, a[0].id);
  // stand-push holds an idle frame, 5-30 N·s at the chest or pelvis.
  for (const auto& s : make_scenarios(scenario_kinds({"stand-push"}), 0, 1)) {
    EXPECT_TRUE(s.hold);
    EXPECT_GE(s.magnitude_ns, 5);
    EXPECT_LE(s.magnitude_ns, 30);
    EXPECT_TRUE(s.impact_body == "chest" || s.impact_body == "pelvis") << s.impact_body;
  }
  try {
    scenario_kinds({"walk-hit", "moonwalk"});
    FAIL() << "expected an error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("moonwalk"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("stand-push"), std::string::npos) << e.what();
  }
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
