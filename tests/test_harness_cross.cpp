// Cross query sets (bench/harness/data_access.h): Bandai clip labels, holding out a style or content,
// median bone lengths and bone rescaling on hand-computed skeletons, and the config's "cross" entry.
#include <gtest/gtest.h>

#include <cmath>

#include "bench/harness/config.h"
#include "bench/harness/data_access.h"

namespace pb = posebench::bench;
namespace data = posebench::data;
using nlohmann::json;

namespace {

TEST(HarnessCross, BandaiClipLabels) {
  std::string content, style;
  ASSERT_TRUE(pb::bandai_clip_labels("x.tar.xz/data/dataset-2_walk-turn-left_active_041.bvh", &content, &style));
  EXPECT_EQ(content, "walk-turn-left");
  EXPECT_EQ(style, "active");
  EXPECT_FALSE(pb::bandai_clip_labels("cmu/01/01_01.bvh", &content, &style));
  EXPECT_FALSE(pb::bandai_clip_labels("dataset-2_walk_active.bvh", &content, &style));
}

// Four clips (run/elderly, walk/elderly, walk/active, run/active) of 3, 2, 4, 1 rows; row i holds i.
data::PoseDatabase four_clips() {
  data::PoseDatabase db;
  db.manifest["sources"] = json::array();
  for (const char* n : {"d/dataset-2_run_elderly_001.bvh", "d/dataset-2_walk_elderly_002.bvh",
                        "d/dataset-2_walk_active_003.bvh", "d/dataset-2_run_active_004.bvh"})
    db.manifest["sources"].push_back({{"path", n}});
  const int clip_of[10] = {0, 0, 0, 1, 1, 2, 2, 2, 2, 3};
  db.features = data::Array2D<float>(10, 2);
  db.frames = data::Array2D<std::int32_t>(10, 2);
  for (int i = 0; i < 10; ++i) {
    db.features(i, 0) = static_cast<float>(i);
    db.frames(i, 0) = clip_of[i];
  }
  return db;
}

std::vector<float> column0(const data::Array2D<float>& a) {
  std::vector<float> out;
  for (std::int64_t i = 0; i < a.rows; ++i) out.push_back(a(i, 0));
  return out;
}

TEST(HarnessCross, HoldOutStyleAndContent) {
  const data::PoseDatabase db = four_clips();
  const pb::CrossSplit s = pb::hold_out_clips(db, "style", "elderly", 0);
  EXPECT_EQ(column0(s.base), (std::vector<float>{5, 6, 7, 8, 9}));
  EXPECT_EQ(column0(s.queries), (std::vector<float>{0, 1, 2, 3, 4}));
  EXPECT_EQ(s.held_out_rows, 5);
  EXPECT_EQ(s.held_out_clips, 2);
  const pb::CrossSplit c = pb::hold_out_clips(db, "content", "run", 2);  // rows 0,1,2,9: evenly spaced 2
  EXPECT_EQ(column0(c.base), (std::vector<float>{3, 4, 5, 6, 7, 8}));
  EXPECT_EQ(column0(c.queries), (std::vector<float>{0, 2}));
  try {
    pb::hold_out_clips(db, "style", "feminine", 0);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("values present: active, elderly"), std::string::npos) << e.what();
  }
  EXPECT_THROW(pb::hold_out_clips(db, "mood", "x", 0), std::invalid_argument);
  // A clip without Bandai labels (as `all` holds CMU and DeepMimic clips) is never held out: it stays in the base.
  data::PoseDatabase mixed = four_clips();
  mixed.manifest["sources"][2]["path"] = "cmu/01/01_01.bvh";
  const pb::CrossSplit m = pb::hold_out_clips(mixed, "style", "elderly", 0);
  EXPECT_EQ(column0(m.base), (std::vector<float>{5, 6, 7, 8, 9}));
  EXPECT_EQ(m.held_out_rows, 5);
  const pb::CrossSplit ma = pb::hold_out_clips(mixed, "style", "active", 0);  // clip 3 only; the CMU clip stays
  EXPECT_EQ(column0(ma.base), (std::vector<float>{0, 1, 2, 3, 4, 5, 6, 7, 8}));
  // No labelled clip at all: an error naming the first clip.
  data::PoseDatabase cmu = four_clips();
  for (auto& src : cmu.manifest["sources"]) src["path"] = "cmu/01/01_01.bvh";
  try {
    pb::hold_out_clips(cmu, "style", "elderly", 0);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("cmu/01/01_01.bvh"), std::string::npos) << e.what();
  }
}

// A skeleton whose bone b points along a fixed unit direction with length (b + 1) * scale.
data::Array2D<float> skeleton(double scale, double root_y) {
  data::Array2D<float> a(1, 48);
  double p[16][3] = {};
  p[0][1] = root_y;
  const auto& bones = pb::canonical_bones();
  for (std::size_t b = 0; b < bones.size(); ++b) {
    const auto [pa, ch] = bones[b];
    const double dir[3] = {b % 3 == 0 ? 0.6 : 0.0, b % 3 == 1 ? 1.0 : -0.8, b % 3 == 2 ? 0.0 : 0.0};
    const double n = std::sqrt(dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]);
    for (int j = 0; j < 3; ++j) p[ch][j] = p[pa][j] + dir[j] / n * (b + 1) * scale;
  }
  for (int j = 0; j < 16; ++j)
    for (int c = 0; c < 3; ++c) a(0, 3 * j + c) = static_cast<float>(p[j][c]);
  return a;
}

TEST(HarnessCross, MedianBoneLengthsAndRescaling) {
  data::Array2D<float> three(3, 48);
  for (int r = 0; r < 3; ++r) {
    const auto s = skeleton(0.1 * (r + 1), 1.0);  // scales 0.1, 0.2, 0.3: the median is 0.2
    std::copy_n(s.row(0), 48, three.row(r));
  }
  const auto med = pb::median_bone_lengths(three);
  for (int b = 0; b < 15; ++b) EXPECT_NEAR(med[b], 0.2 * (b + 1), 1e-6) << b;

  const auto small = skeleton(0.1, 1.0);
  const auto out = pb::rescale_bones(small, med);
  const auto want = skeleton(0.2, 1.0);  // same directions, the median lengths
  // Rescaled from the root outwards, then shifted so the lowest ankle keeps its height.
  const double old_floor = std::min(small(0, 3 * data::kLAnkle + 1), small(0, 3 * data::kRAnkle + 1));
  const double new_floor = std::min(want(0, 3 * data::kLAnkle + 1), want(0, 3 * data::kRAnkle + 1));
  for (int j = 0; j < 48; ++j)
    EXPECT_NEAR(out(0, j), want(0, j) + (j % 3 == 1 ? old_floor - new_floor : 0.0), 1e-5) << j;
  EXPECT_NEAR(std::min(out(0, 3 * data::kLAnkle + 1), out(0, 3 * data::kRAnkle + 1)), old_floor, 1e-5);
  EXPECT_THROW(pb::rescale_bones(data::Array2D<float>(1, 96), med), std::invalid_argument);
  EXPECT_THROW(pb::median_bone_lengths(data::Array2D<float>(0, 48)), std::invalid_argument);
}

TEST(HarnessCross, ConfigEntry) {
  auto cfg = [](json cross) {
    json j = {{"name", "t"},
              {"methods", {"brute"}},
              {"datasets", {{{"name", "bx"}, {"source", "bandai"}, {"query_sets", json::array()}, {"cross", cross}}}}};
    return pb::parse_config(j, "t.json", {"bandai", "cmu"});
  };
  const pb::Config c = cfg({{"set", "xstyle"}, {"hold_out", {{"style", "elderly"}}}});
  ASSERT_EQ(c.datasets.size(), 1u);
  EXPECT_EQ(c.datasets[0].source, "bandai");
  EXPECT_EQ(c.datasets[0].query_sets, (std::vector<std::string>{"xstyle"}));
  EXPECT_EQ(c.datasets[0].cross.hold_out_field, "style");
  EXPECT_EQ(c.datasets[0].cross.hold_out_value, "elderly");
  const pb::Config f = cfg({{"set", "c2b"}, {"from", "cmu"}, {"from_build", {{"rate_hz", 30}}}, {"queries", 50}});
  EXPECT_EQ(f.datasets[0].cross.from, "cmu");
  EXPECT_EQ(f.datasets[0].cross.queries, 50);
  auto error = [&](json cross) {
    try {
      cfg(cross);
    } catch (const pb::ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(error({{"set", "x"}}).find("t.json.datasets[0].cross: give exactly one of"), std::string::npos);
  EXPECT_NE(error({{"set", "x"}, {"from", "cmu"}, {"hold_out", {{"style", "a"}}}}).find("exactly one"), std::string::npos);
  EXPECT_NE(error({{"set", "x"}, {"from", "mars"}}).find("cross.from: unknown dataset 'mars'"), std::string::npos);
  EXPECT_NE(error({{"set", "x"}, {"hold_out", {{"mood", "a"}}}}).find("cross.hold_out: expected"), std::string::npos);
  EXPECT_NE(error({{"set", "x"}, {"from", "cmu"}, {"from_build", {{"fps", 3}}}}).find("unknown database build option 'fps'"),
            std::string::npos);
  EXPECT_NE(error({{"set", "a b"}, {"from", "cmu"}}).find("bad query set name"), std::string::npos);
}

}  // namespace
