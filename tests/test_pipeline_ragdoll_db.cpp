// Transitions over a ragdoll database (issue 33): the BVH clips a ragdoll database retargeted onto the
// character are searched and played like DeepMimic motions (every row's frame holds the pose the row
// holds, a mocap state on a retargeted clip finds itself), plain databases still play DeepMimic rows only,
// and --rerank-velocity re-ranks the method's 16 nearest frames by root-velocity mismatch.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <memory>
#include <string>

#include "bench/pipeline/transitions.h"
#include "datasets_tools/data_dir.h"
#include "datasets_tools/database.h"
#include "search/brute.h"
#include "tests/tiny_database_testing.h"

using namespace posebench;
using namespace posebench::pipeline;
namespace fs = std::filesystem;

namespace {

bool have_tiny() {
  try {
    return fs::exists(fs::path(data::resolve_data_dir()) / "tiny/deepmimic/humanoid3d_walk.txt");
  } catch (const std::exception&) {
    return false;
  }
}

// ragdoll-tiny with every clip in the base, built once per process.
const data::PoseDatabase& ragdoll_tiny() {
  static const data::PoseDatabase db = [] {
    data::DatabaseSpec spec;
    spec.name = "ragdoll-tiny";
    spec.holdout_every = 0;
    const std::string out = (fs::temp_directory_path() / ("posebench_ragdoll_db_" + std::to_string(::getpid()))).string();
    data::build_database(spec, data::resolve_data_dir(), out, search::exact_knn);
    data::PoseDatabase d = data::load_database(out, false);
    fs::remove_all(out);
    return d;
  }();
  return db;
}

const std::string kWalk = "tiny/deepmimic/humanoid3d_walk.txt";

// The reversed motion: every link's velocity negated (the same pose, moving backwards).
Handoff reversed(Handoff h) {
  for (auto& s : h.state) s.linear_velocity = -s.linear_velocity, s.angular_velocity = -s.angular_velocity;
  return h;
}

}  // namespace

TEST(PipelineRagdollDatabase, EveryRetargetedRowIsPlayedAtThePoseItHolds) {
  if (!have_tiny()) GTEST_SKIP() << "no mocap data";
  const data::PoseDatabase& db = ragdoll_tiny();
  TransitionRunner runner(db, data::resolve_data_dir());
  const TransitionContext& ctx = runner.context();
  ASSERT_EQ(runner.row_count(), db.size());  // every row is playable: DeepMimic or retargeted
  int retargeted_rows = 0;
  for (std::int64_t row = 0; row < runner.row_count(); ++row) {
    const auto [clip, frame] = runner.row_source(row);
    if (!data::is_retargeted_source(db.manifest, runner.clip_path(clip))) continue;
    ++retargeted_rows;
    const ClipPlayer& player = ctx.player(runner.clip_path(clip));
    ASSERT_GE(frame, 0);
    ASSERT_LT(frame, player.clip().frames);
    EXPECT_FALSE(player.loops());
    const auto canon = canonical(data::forward_kinematics(player.clip(), frame), ctx.map);
    const std::vector<float> f = data::pose_features(canon, ctx.features);
    float worst = 0;
    for (int j = 0; j < ctx.dim; ++j) worst = std::max(worst, std::abs(f[j] - ctx.rows[row * ctx.dim + j]));
    ASSERT_LT(worst, 1e-4f) << runner.clip_path(clip) << " frame " << frame;
  }
  EXPECT_GT(retargeted_rows, db.size() / 2);  // tiny's BVH clips outnumber its two DeepMimic motions
}

TEST(PipelineRagdollDatabase, AMocapStateOnARetargetedClipFindsItsOwnFrame) {
  if (!have_tiny()) GTEST_SKIP() << "no mocap data";
  const data::PoseDatabase& db = ragdoll_tiny();
  TransitionRunner runner(db, data::resolve_data_dir());
  const MethodUnderTest brute = runner.make_method("brute"), kdtree = runner.make_method("kdtree");
  int checked = 0;
  for (const auto& src : db.manifest["sources"]) {
    if (!src.contains("retargeted")) continue;
    const std::string path = src.at("path").get<std::string>();
    const ClipPlayer& player = runner.context().player(path);
    for (double u : {0.2, 0.5, 0.8}) {
      const int frame = static_cast<int>(u * (player.clip().frames - 1));
      const Handoff h = runner.handoff_from_mocap(path, frame * player.clip().frame_time);
      EXPECT_LT(h.exact_dist, 1e-3) << path << " frame " << frame;
      Scenario s;
      s.id = "mocap-state";
      s.clip = path;
      const ScenarioResult b = runner.finish(s, h, brute), k = runner.finish(s, h, kdtree);
      EXPECT_EQ(b.matched_clip, path);
      EXPECT_LE(std::abs(b.matched_frame - frame), 1) << path;  // a neighbour may tie within float error
      EXPECT_EQ(k.matched_clip, b.matched_clip);
      EXPECT_EQ(k.matched_frame, b.matched_frame);
      EXPECT_LT(b.settle_residual_cm, 5.0) << path << " frame " << frame;  // settling on its own pose
      ++checked;
    }
  }
  EXPECT_GE(checked, 9);
}

TEST(PipelineRagdollDatabase, PlainDatabasesPlayTheirDeepMimicRowsOnly) {
  if (!have_tiny()) GTEST_SKIP() << "no mocap data";
  const data::PoseDatabase& db = posebench::testing::tiny_pipeline_db("ragdoll_db_plain");
  TransitionRunner runner(db, data::resolve_data_dir());
  EXPECT_LT(runner.row_count(), db.size());
  for (std::int64_t row = 0; row < runner.row_count(); ++row) {
    const auto [clip, frame] = runner.row_source(row);
    ASSERT_EQ(db.manifest["sources"][clip].value("family", ""), "deepmimic");
    EXPECT_GE(frame, 0);
  }
  // A source that was not retargeted has no retargeted clip to give.
  for (const auto& src : db.manifest["sources"])
    if (src.value("family", "") != "deepmimic")
      EXPECT_THROW(data::source_clip_retargeted(db.manifest, src.at("path").get<std::string>()), data::DataError);
}

TEST(PipelineRagdollDatabase, RootVelocitiesAgreeBetweenTheClipAndTheRagdollPlacedOnIt) {
  if (!have_tiny()) GTEST_SKIP() << "no mocap data";
  TransitionRunner runner(posebench::testing::tiny_pipeline_db("ragdoll_db_plain"), data::resolve_data_dir());
  const TransitionContext& ctx = runner.context();
  const ClipPlayer& player = ctx.player(kWalk);
  for (int frame = 5; frame < player.clip().frames - 5; frame += 7) {
    const Handoff h = runner.handoff_from_mocap(kWalk, frame * player.clip().frame_time);
    Ragdoll r(ctx.character, ctx.config.ragdoll);
    r.set_link_states(h.state);
    const Eigen::Vector3d clip_v = clip_root_velocity(ctx, player, frame), rag_v = ragdoll_root_velocity(ctx, r);
    EXPECT_LT((clip_v - rag_v).norm(), 0.15) << "frame " << frame;
    EXPECT_GT(clip_v.z(), 0.5) << "frame " << frame;  // walking forward, in the heading frame
    EXPECT_LT(std::abs(clip_v.x()), 0.5 * clip_v.z()) << "frame " << frame;
    r.set_link_states(reversed(h).state);
    EXPECT_LT((ragdoll_root_velocity(ctx, r) + rag_v).norm(), 1e-9);
  }
}

TEST(PipelineRagdollDatabase, RerankKeepsTheCandidateOfLeastPoseDistancePlusWeightedVelocityMismatch) {
  if (!have_tiny()) GTEST_SKIP() << "no mocap data";
  const data::PoseDatabase& db = posebench::testing::tiny_pipeline_db("ragdoll_db_plain");
  TransitionConfig plain_cfg, rerank_cfg;
  rerank_cfg.rerank_velocity = 2.0;
  TransitionRunner plain(db, data::resolve_data_dir(), plain_cfg), rerank(db, data::resolve_data_dir(), rerank_cfg);
  const MethodUnderTest b0 = plain.make_method("brute"), b1 = rerank.make_method("brute"), kd = rerank.make_method("kdtree"),
                        ladder = rerank.make_method("rank(r=1)");
  const TransitionContext& ctx = rerank.context();
  const ClipPlayer& player = ctx.player(kWalk);
  int moved = 0, n = 0;
  for (int frame = 6; frame < player.clip().frames - 6; frame += 5) {
    for (bool backwards : {false, true}) {
      Handoff h = plain.handoff_from_mocap(kWalk, frame * player.clip().frame_time);
      if (backwards) h = reversed(h);
      Scenario s;
      s.id = "mocap-state";
      s.clip = kWalk;
      const ScenarioResult near = plain.finish(s, h, b0), re = rerank.finish(s, h, b1), rk = rerank.finish(s, h, kd),
                           lr = rerank.finish(s, h, ladder);
      EXPECT_FALSE(near.reranked);
      EXPECT_TRUE(std::isnan(near.root_velocity_mismatch_mps));
      EXPECT_FALSE(lr.reranked);  // the ladders answer their own frame
      EXPECT_EQ(lr.matched_frame, near.matched_frame);
      EXPECT_EQ(rk.matched_clip, re.matched_clip);  // an exact method re-ranks the same 16 candidates
      EXPECT_EQ(rk.matched_frame, re.matched_frame);
      // The nearest frame's own score, recomputed: the re-ranked answer's is no larger, and moves no worse.
      Ragdoll r(ctx.character, ctx.config.ragdoll);
      r.set_link_states(h.state);
      const Eigen::Vector3d v = ragdoll_root_velocity(ctx, r);
      const double near_mismatch = (clip_root_velocity(ctx, ctx.player(near.matched_clip), near.matched_frame) - v).norm();
      const double re_mismatch = (clip_root_velocity(ctx, ctx.player(re.matched_clip), re.matched_frame) - v).norm();
      EXPECT_NEAR(re.root_velocity_mismatch_mps, re_mismatch, 1e-9);
      EXPECT_LE(re.match_dist + 2.0 * re_mismatch, near.match_dist + 2.0 * near_mismatch + 1e-6);
      EXPECT_LE(re_mismatch, near_mismatch + 1e-9);
      EXPECT_GE(re.match_dist, near.match_dist - 1e-6);
      EXPECT_EQ(re.reranked, re.matched_frame != near.matched_frame || re.matched_clip != near.matched_clip);
      moved += re.reranked;
      ++n;
      if (!backwards) EXPECT_LT(re_mismatch, 0.3) << "frame " << frame;  // moving as its clip does: a near frame fits
    }
  }
  EXPECT_GE(n, 10);
  EXPECT_GT(moved, 0);  // a pose moving backwards is not always best served by the nearest frame
}
