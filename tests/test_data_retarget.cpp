// Rotation retargeting onto the DeepMimic humanoid (datasets_tools/retarget.h): the character's own motions,
// taken to canonical positions and retargeted back, come back to those positions; real CMU and Bandai clips
// of the tiny data stay within the accuracy figures; limits hold; bad input is refused by name.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <random>
#include <unistd.h>

#include "datasets_tools/bvh.h"
#include "datasets_tools/database.h"
#include "search/brute.h"
#include "datasets_tools/data_dir.h"
#include "datasets_tools/deepmimic.h"
#include "datasets_tools/joint_map.h"
#include "datasets_tools/retarget.h"

namespace fs = std::filesystem;
using namespace posebench::data;

namespace {
std::string tiny() {
  try {
    return (fs::path(resolve_data_dir()) / "tiny").string();
  } catch (const std::exception&) {
    return "";
  }
}
double quantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
}
PoseTrack bvh_track(const std::string& file, double rate) {
  const Clip clip = read_bvh(file);
  const JointMap map = make_joint_map(clip.skeleton, "", file);
  return resample_track(clip, map, rate, std::min(skeleton_family(map.family).tpose_frames, clip.frames));
}
}  // namespace

TEST(Retarget, TheCharactersOwnMotionComesBack) {
  const std::string dir = tiny();
  if (dir.empty()) GTEST_SKIP() << "no mocap data";
  const deepmimic::Character ch = deepmimic::read_character((fs::path(dir) / "deepmimic" / "character_humanoid3d.txt").string());
  const Clip walk = deepmimic::read_motion((fs::path(dir) / "deepmimic" / "humanoid3d_walk.txt").string(), ch);
  const PoseTrack track = resample_track(walk, make_joint_map(walk.skeleton, "deepmimic", walk.source), 30, 0);
  const Retargeted r = retarget_to_character(track, ch, "walk");
  const RetargetAccuracy acc = retarget_accuracy(track, r);
  std::vector<double> per[16];
  for (std::size_t i = 0; i < acc.errors_m.size(); ++i) per[1 + i % 15].push_back(acc.errors_m[i]);
  for (int j = 1; j < 16; ++j)
    EXPECT_LT(quantile(per[j], 0.95), 0.02) << canonical_joint_names()[j] << " median " << quantile(per[j], 0.5);
  EXPECT_NEAR(r.stats.scale, 1.0, 0.01);
}

// Straight arms held in directions the shoulders can reach (random rotations within their limits, 0.25 rad
// inside each, the elbows straight) leave the twist about the arm free: the retargeter turns it to where the
// limits allow, so no frame needs a clamp over 0.1 rad and the arms come back where they were. (Taking the twist
// from the previous frame's hinge axis alone clamped most of these frames.)
TEST(Retarget, AStraightArmTwistsWithinItsLimitsInsteadOfBeingClamped) {
  const std::string dir = tiny();
  if (dir.empty()) GTEST_SKIP() << "no mocap data";
  const deepmimic::Character ch = deepmimic::read_character((fs::path(dir) / "deepmimic" / "character_humanoid3d.txt").string());
  Clip clip = deepmimic::read_motion((fs::path(dir) / "deepmimic" / "humanoid3d_walk.txt").string(), ch);
  std::mt19937 rng(7);
  const int nj = clip.skeleton.size();
  for (const char* side : {"right", "left"}) {
    const int sh = ch.find(std::string(side) + "_shoulder"), el = ch.find(std::string(side) + "_elbow");
    const auto& jd = ch.joints[sh];
    for (int f = 0; f < clip.frames; ++f) {
      double a[3];
      for (int k = 0; k < 3; ++k)
        a[k] = std::uniform_real_distribution<double>(jd.lim_low[k] + 0.25, jd.lim_high[k] - 0.25)(rng);
      const Eigen::Quaterniond r = Eigen::AngleAxisd(a[0], Eigen::Vector3d::UnitX()) *
                                   Eigen::AngleAxisd(a[1], Eigen::Vector3d::UnitY()) *
                                   Eigen::AngleAxisd(a[2], Eigen::Vector3d::UnitZ());
      clip.local_rotation[static_cast<std::size_t>(f) * nj + sh] = jd.attach_rotation * r;
      clip.local_rotation[static_cast<std::size_t>(f) * nj + el] = ch.joints[el].attach_rotation;
    }
  }
  const PoseTrack track = resample_track(clip, make_joint_map(clip.skeleton, "deepmimic", clip.source), clip.rate_hz(), 0);
  const Retargeted r = retarget_to_character(track, ch, "raised arms");
  EXPECT_LE(r.stats.frames_clamped, track.size() / 20) << "of " << track.size() << " frames";
  const RetargetAccuracy acc = retarget_accuracy(track, r);
  std::vector<double> wrists;
  for (std::size_t i = 0; i < acc.errors_m.size(); ++i)
    if (1 + i % 15 == kRWrist || 1 + i % 15 == kLWrist) wrists.push_back(acc.errors_m[i]);
  EXPECT_LT(quantile(wrists, 0.95), 0.03);
}

namespace {
const deepmimic::Character& character() {
  static const deepmimic::Character ch =
      deepmimic::read_character((fs::path(tiny()) / "deepmimic" / "character_humanoid3d.txt").string());
  return ch;
}
const char* kBvh[] = {"cmu/07_12.bvh", "cmu/09_01.bvh", "cmu/16_01.bvh", "bandai_namco/dataset-2_run_normal_001.bvh",
                      "bandai_namco/dataset-2_walk_normal_001.bvh"};
}  // namespace

// The tiny data's real clips: Bandai's within the accuracy figures (observed median 2.3-2.8 cm, p95
// under 4 cm); every clip's planted ankles slip no more than the source's + 1 cm; the character's limits hold
// in the written clip (read back as the ragdoll reads it); the ankles' low point sits at the character's
// standing ankle height even for a source whose floor is 0.87 m below y = 0 (07_12).
TEST(Retarget, RealClipsStayCloseKeepTheirFeetAndTheLimits) {
  if (tiny().empty()) GTEST_SKIP() << "no mocap data";
  const deepmimic::Character& ch = character();
  for (const char* f : kBvh) {
    const PoseTrack track = bvh_track((fs::path(tiny()) / f).string(), 30);
    const Retargeted r = retarget_to_character(track, ch, f);
    ASSERT_EQ(r.clip.frames, track.size());
    const RetargetAccuracy acc = retarget_accuracy(track, r);
    if (std::string(f).rfind("bandai", 0) == 0) {
      EXPECT_LT(quantile(acc.errors_m, 0.5), 0.03) << f;
      EXPECT_LT(quantile(acc.errors_m, 0.95), 0.08) << f;
    }
    EXPECT_LE(acc.retarget_slip_m, acc.source_slip_m + 0.01) << f;
    EXPECT_GT(acc.slip_frames_retarget, 0) << f << ": no planted frame at all";
    for (int t = 0; t < r.clip.frames; ++t) {
      const deepmimic::JointState js = deepmimic::joint_state(r.clip, t, ch);
      for (int j = 0; j < ch.size(); ++j) {
        const auto& jd = ch.joints[j];
        if (jd.type == deepmimic::JointType::Revolute) {
          EXPECT_GE(js.angle[j], jd.lim_low[0] - 1e-6) << f << " " << jd.name << " frame " << t;
          EXPECT_LE(js.angle[j], jd.lim_high[0] + 1e-6) << f << " " << jd.name << " frame " << t;
        } else if (jd.type == deepmimic::JointType::Spherical) {
          // Intrinsic x-y-z angles, either of the two sets, within the limits.
          const Eigen::Matrix3d m = js.rotation[j].toRotationMatrix();
          const double b = std::asin(std::clamp(m(0, 2), -1.0, 1.0));
          const double a = std::atan2(-m(1, 2), m(2, 2)), c = std::atan2(-m(0, 1), m(0, 0));
          const double pi = 3.14159265358979323846;
          const auto in = [&](double x, int k) { return x >= jd.lim_low[k] - 1e-5 && x <= jd.lim_high[k] + 1e-5; };
          const bool first = in(a, 0) && in(b, 1) && in(c, 2);
          const bool second = in(std::remainder(a + pi, 2 * pi), 0) && in(std::remainder(pi - b, 2 * pi), 1) &&
                              in(std::remainder(c + pi, 2 * pi), 2);
          EXPECT_TRUE(first || second) << f << " " << jd.name << " frame " << t << " angles " << a << " " << b << " " << c;
        }
      }
    }
    const PoseTrack back = resample_track(r.clip, make_joint_map(r.clip.skeleton, "deepmimic", f), 30, 0);
    std::vector<double> lows;
    for (const auto& p : back.positions) lows.push_back(std::min(p[kLAnkle].y(), p[kRAnkle].y()));
    EXPECT_NEAR(quantile(lows, 0.05), 0.05, 0.02) << f << ": the feet are not on the ground";
  }
}

// A source twice as large retargets to the same joint rotations (only its scale differs), and bad input
// is refused by name.
TEST(Retarget, SizeDoesNotMatterAndBadInputIsRefused) {
  if (tiny().empty()) GTEST_SKIP() << "no mocap data";
  const deepmimic::Character& ch = character();
  PoseTrack track = bvh_track((fs::path(tiny()) / kBvh[4]).string(), 30);
  const Retargeted a = retarget_to_character(track, ch, "a");
  PoseTrack big = track;
  for (auto& p : big.positions)
    for (auto& v : p) v *= 2.0;
  const Retargeted b = retarget_to_character(big, ch, "b");
  EXPECT_NEAR(b.stats.scale, a.stats.scale / 2, 1e-9);
  for (std::size_t i = 0; i < a.clip.local_rotation.size(); ++i)
    ASSERT_LT(a.clip.local_rotation[i].angularDistance(b.clip.local_rotation[i]), 1e-6) << i;
  PoseTrack one = track;
  one.positions.resize(1);
  EXPECT_THROW(retarget_to_character(one, ch, "one"), DataError);
  PoseTrack nan = track;
  nan.positions[3][kLWrist].x() = std::nan("");
  try {
    retarget_to_character(nan, ch, "clip.bvh");
    ADD_FAILURE() << "a NaN position was retargeted";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("clip.bvh"), std::string::npos) << e.what();
  }
  deepmimic::Character kneeless = ch;
  kneeless.joints[kneeless.find("left_knee")].name = "left_shin";
  EXPECT_THROW(retarget_to_character(track, kneeless, "x"), DataError);
}

// ragdoll-tiny: the tiny data's BVH clips retargeted onto the character beside its DeepMimic motions. Every
// BVH source is marked retargeted, the rows of a retargeted clip are the retargeted clip's own canonical
// features (re-read the way streams re-read a clip), the DeepMimic rows are those of the plain tiny database,
// and --with-misc belongs to ragdoll databases only.
TEST(Retarget, RagdollDatabasesHoldTheRetargetedClips) {
  if (tiny().empty()) GTEST_SKIP() << "no mocap data";
  const fs::path root = fs::temp_directory_path() / ("posebench_ragdoll_" + std::to_string(::getpid()));
  fs::remove_all(root);
  const auto knn = [](posebench::search::MatrixView base, posebench::search::MatrixView q, int k, std::int64_t* ids,
                      float* dists) { posebench::search::exact_knn(base, q, k, ids, dists); };
  DatabaseSpec spec;
  spec.name = "ragdoll-tiny";
  spec.holdout_every = 0;
  build_database(spec, resolve_data_dir(), (root / "ragdoll").string(), knn);
  DatabaseSpec plain = spec;
  plain.name = "tiny";
  build_database(plain, resolve_data_dir(), (root / "plain").string(), knn);
  const PoseDatabase r = load_database((root / "ragdoll").string(), false);
  const PoseDatabase p = load_database((root / "plain").string(), false);
  ASSERT_EQ(r.size(), p.size());
  int retargeted = 0;
  for (std::size_t c = 0; c < r.manifest["sources"].size(); ++c) {
    const auto& src = r.manifest["sources"][c];
    const bool dm = src.value("family", "") == "deepmimic";
    EXPECT_EQ(src.contains("retargeted"), !dm) << src.dump();
    retargeted += !dm;
    const Array2D<float> again =  // DeepMimic motions are not re-read from the manifest (they need the character)
        dm ? Array2D<float>() : source_clip_features(r.manifest, src.at("path").get<std::string>(), 30);
    std::int64_t row = 0, matched = 0;
    for (std::int64_t i = 0; i < r.size(); ++i) {
      if (r.frames(i, 0) != static_cast<int>(c)) continue;
      float worst = 0;
      for (int j = 0; j < 48; ++j) {
        worst = std::max(worst, std::abs(r.features(i, j) - (dm ? p.features(i, j) : again(row, j))));
      }
      EXPECT_LT(worst, 1e-5f) << src.at("path") << " row " << row;
      ++row;
      ++matched;
    }
    EXPECT_GT(matched, 0);
    if (!dm) {
      // A retargeted row differs from the source's own (other bone lengths): the database is not the plain one.
      float moved = 0;
      for (std::int64_t i = 0; i < r.size(); ++i)
        if (r.frames(i, 0) == static_cast<int>(c))
          for (int j = 0; j < 48; ++j) moved = std::max(moved, std::abs(r.features(i, j) - p.features(i, j)));
      EXPECT_GT(moved, 0.01f) << src.at("path");
    }
  }
  EXPECT_EQ(retargeted, 5);
  // A retargeted source re-read without the character among the manifest's inputs: an error naming it.
  nlohmann::json stripped = r.manifest;
  stripped["inputs"] = nlohmann::json::array();
  const std::string bvh = r.manifest["sources"][0].at("path").get<std::string>();
  try {
    source_clip_track(stripped, bvh, 30);
    ADD_FAILURE() << "a retargeted clip was re-read without its character";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("without its character"), std::string::npos) << e.what();
  }
  DatabaseSpec unknown = spec;
  unknown.name = "ragdoll-deepmimic";
  try {
    build_database(unknown, resolve_data_dir(), (root / "unknown").string(), knn);
    ADD_FAILURE() << "an unknown ragdoll database was built";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("unknown database 'ragdoll-deepmimic'"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(root / "unknown"));
  DatabaseSpec misc = plain;
  misc.with_misc = true;
  try {
    build_database(misc, resolve_data_dir(), (root / "misc").string(), knn);
    ADD_FAILURE() << "--with-misc was accepted for a database that retargets nothing";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("ragdoll databases"), std::string::npos) << e.what();
  }
  fs::remove_all(root);
}
