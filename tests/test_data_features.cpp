// Pose features: root alignment invariance, facing convention, layout, velocities, keyframe error bound,
// resampling (slerp keeps bone lengths; identity rate reproduces the source frames).
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "datasets_tools/features.h"
#include "datasets_tools/joint_map.h"
#include "datasets_tools/motion_matching.h"
#include "datasets_tools/pose_track.h"

using namespace posebench::data;
using Pose = std::array<Eigen::Vector3d, kCanonicalJoints>;

namespace {
// A plausible standing pose facing +Z (left side at +x), metres.
Pose standing() {
  Pose p;
  p[kRoot] = {0, 1.0, 0};         p[kChest] = {0, 1.3, 0};      p[kNeck] = {0, 1.5, 0};     p[kHead] = {0, 1.65, 0.02};
  p[kLShoulder] = {0.18, 1.45, 0}; p[kLElbow] = {0.2, 1.17, 0}; p[kLWrist] = {0.22, 0.92, 0.1};
  p[kRShoulder] = {-0.18, 1.45, 0}; p[kRElbow] = {-0.2, 1.17, 0}; p[kRWrist] = {-0.22, 0.92, 0.05};
  p[kLHip] = {0.09, 0.95, 0};     p[kLKnee] = {0.1, 0.5, 0.05}; p[kLAnkle] = {0.1, 0.08, 0};
  p[kRHip] = {-0.09, 0.95, 0};    p[kRKnee] = {-0.1, 0.5, 0.0}; p[kRAnkle] = {-0.1, 0.08, -0.05};
  return p;
}
Pose transform(const Pose& p, double yaw, const Eigen::Vector3d& t) {
  const Eigen::Matrix3d r = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY()).toRotationMatrix();
  Pose q;
  for (int j = 0; j < kCanonicalJoints; ++j) q[j] = r * p[j] + t;
  return q;
}
}  // namespace

TEST(Features, CanonicalNamesAndLayout) {
  EXPECT_EQ(canonical_joint_names().size(), 16u);
  EXPECT_EQ(canonical_joint_names()[kRoot], "root");
  EXPECT_EQ(canonical_joint_names()[kRAnkle], "r_ankle");
  EXPECT_EQ(canonical_joint_index("l_wrist"), kLWrist);
  EXPECT_EQ(canonical_joint_index("tail"), -1);
  EXPECT_EQ(feature_dim({}), 48);
  const FeatureLayout l = feature_layout({1.0, 0.5});
  ASSERT_EQ(l.blocks.size(), 2u);
  EXPECT_EQ(l.dim, 96);
  EXPECT_EQ(l.blocks[1].offset, 48);
  EXPECT_EQ(l.blocks[1].units, "m/s");
}

TEST(Features, AlreadyAlignedPoseIsOnlyRecentred) {
  Pose p = transform(standing(), 0.0, {2.0, 0.0, -3.0});
  const auto f = pose_features(p);
  const Pose base = standing();
  for (int j = 0; j < kCanonicalJoints; ++j)
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(f[3 * j + c], base[j][c], 1e-6) << j << "," << c;
}

TEST(Features, RotatedAndTranslatedCopyGivesTheSameFeatures) {
  const auto f0 = pose_features(standing());
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> yaw(-M_PI, M_PI), t(-50.0, 50.0);
  for (int trial = 0; trial < 50; ++trial) {
    const Pose q = transform(standing(), yaw(rng), {t(rng), 0.0, t(rng)});  // height kept: only ground-plane moves
    const auto f = pose_features(q);
    for (int i = 0; i < 48; ++i) EXPECT_NEAR(f[i], f0[i], 2e-5) << "trial " << trial << " column " << i;
  }
}

TEST(Features, HeightIsKeptAndFacingIsPlusZ) {
  // Facing +x (yaw +90 deg): after alignment the left hip must again be at +x, the root at (0, h, 0).
  const Pose q = transform(standing(), M_PI / 2, {1, 0.25, 1});
  const AlignFrame a = align_frame(q.data());
  EXPECT_NEAR(a.yaw, M_PI / 2, 1e-12);
  const auto f = pose_features(q);
  EXPECT_NEAR(f[0], 0.0, 1e-6);
  EXPECT_NEAR(f[1], 1.25, 1e-6);  // root height kept (raised 0.25 m)
  EXPECT_NEAR(f[2], 0.0, 1e-6);
  EXPECT_GT(f[3 * kLHip], 0.05f);
  EXPECT_LT(f[3 * kRHip], -0.05f);
  // to_world inverts to_local
  const Eigen::Vector3d w = q[kLWrist];
  EXPECT_NEAR((a.to_world(a.to_local(w)) - w).norm(), 0.0, 1e-12);
}

TEST(Features, VelocitiesAreFrameInvariantFiniteDifferences) {
  const double dt = 1.0 / 30.0;
  Pose p0 = standing(), p1 = standing();
  for (auto& v : p1) v += Eigen::Vector3d(0.0, 0.0, 0.05);  // 5 cm forward in one frame: 1.5 m/s
  const FeatureOptions o{1.0, 0.5};
  std::vector<float> a(96), b(96);
  pose_features(p1.data(), p0.data(), dt, o, a.data());
  for (int j = 0; j < kCanonicalJoints; ++j) {
    EXPECT_NEAR(a[48 + 3 * j + 0], 0.0, 1e-5);
    EXPECT_NEAR(a[48 + 3 * j + 2], 0.5 * 1.5, 1e-5);  // weight 0.5 x 1.5 m/s
  }
  const Pose q0 = transform(p0, 1.1, {3, 0, 4}), q1 = transform(p1, 1.1, {3, 0, 4});
  pose_features(q1.data(), q0.data(), dt, o, b.data());
  for (int i = 0; i < 96; ++i) EXPECT_NEAR(a[i], b[i], 2e-5) << i;
  EXPECT_THROW(pose_features(p1.data(), nullptr, dt, o, a.data()), DataError);
}

TEST(Keyframes, EveryDroppedRowIsWithinTauOfAKeptRow) {
  // A random walk in 48-d; check the bound directly against the kept rows.
  std::mt19937 rng(3);
  std::normal_distribution<float> step(0.0f, 0.01f);
  const int n = 2000, d = 48;
  std::vector<float> rows(n * d, 0.0f);
  for (int i = 1; i < n; ++i)
    for (int c = 0; c < d; ++c) rows[i * d + c] = rows[(i - 1) * d + c] + step(rng);
  for (double tau : {0.1, 0.3, 0.6}) {  // steps are ~0.07 (0.01 x sqrt(48))
    const KeyframeResult k = extract_keyframes(rows.data(), n, d, tau);
    ASSERT_FALSE(k.kept.empty());
    EXPECT_EQ(k.kept.front(), 0);
    EXPECT_LT(k.kept.size(), static_cast<std::size_t>(n));
    EXPECT_LE(k.max_error, tau);
    double worst = 0.0;
    std::size_t ki = 0;
    for (int i = 0; i < n; ++i) {
      while (ki + 1 < k.kept.size() && k.kept[ki + 1] <= i) ++ki;
      double s = 0.0;
      for (int c = 0; c < d; ++c) s += std::pow(rows[i * d + c] - rows[k.kept[ki] * d + c], 2);
      worst = std::max(worst, std::sqrt(s));
    }
    EXPECT_LE(worst, tau + 1e-6);
    EXPECT_NEAR(worst, k.max_error, 1e-6);  // the reported error is the true worst case
  }
  EXPECT_EQ(extract_keyframes(rows.data(), n, d, 0.0).kept.size(), static_cast<std::size_t>(n));
}

namespace {
// A 16-joint chain-free skeleton: canonical joints hang off the root at fixed offsets; joint l_elbow
// swings about z so resampling between frames can be checked.
Clip swing_clip(int frames, double frame_time) {
  Clip c;
  c.source = "swing";
  const Pose p = standing();
  for (int j = 0; j < kCanonicalJoints; ++j) {
    Joint jt;
    jt.name = std::string(canonical_joint_names()[j]);
    jt.parent = j == 0 ? -1 : (j == kLWrist ? kLElbow : 0);
    jt.offset = j == 0 ? p[0] : (j == kLWrist ? Eigen::Vector3d(0, -0.3, 0) : Eigen::Vector3d(p[j] - p[0]));
    c.skeleton.joints.push_back(jt);
  }
  c.frame_time = frame_time;
  c.frames = frames;
  for (int f = 0; f < frames; ++f)
    for (int j = 0; j < kCanonicalJoints; ++j) {
      const double angle = j == kLElbow ? f * 0.5 : 0.0;  // 0.5 rad per source frame
      c.local_rotation.push_back(Eigen::Quaterniond(Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitZ())));
      c.local_translation.push_back(c.skeleton.joints[j].offset);
    }
  return c;
}
JointMap identity_map() {
  JointMap m;
  m.family = "test";
  for (int j = 0; j < kCanonicalJoints; ++j) m.entries[j].joint = j;
  return m;
}
}  // namespace

TEST(Resample, SameRateReproducesSourceFramesAndSkipsLeadIn) {
  const Clip c = swing_clip(10, 0.1);
  const PoseTrack t = resample_track(c, identity_map(), 10.0, 2);
  ASSERT_EQ(t.size(), 8);
  for (int k = 0; k < t.size(); ++k) {
    EXPECT_EQ(t.source_frame[k], k + 2);
    const WorldPose w = forward_kinematics(c, k + 2);
    for (int j = 0; j < kCanonicalJoints; ++j) EXPECT_NEAR((t.positions[k][j] - w.position[j]).norm(), 0, 1e-12);
  }
}

TEST(Resample, UpsamplingSlerpsAndKeepsBoneLengths) {
  const Clip c = swing_clip(5, 0.1);             // 10 Hz
  const PoseTrack t = resample_track(c, identity_map(), 40.0, 0);  // 40 Hz: 3 new frames between each pair
  ASSERT_EQ(t.size(), 17);
  for (int k = 0; k < t.size(); ++k) {
    const double bone = (t.positions[k][kLWrist] - t.positions[k][kLElbow]).norm();
    EXPECT_NEAR(bone, 0.3, 1e-12) << k;  // a lerp of positions would shorten it mid-swing
    // Frame k is at source frame k/4: the elbow angle is 0.5 * k / 4 rad.
    const double angle = 0.5 * k / 4.0;
    const Eigen::Vector3d want = t.positions[k][kLElbow] + Eigen::Vector3d(0.3 * std::sin(angle), -0.3 * std::cos(angle), 0);
    EXPECT_NEAR((t.positions[k][kLWrist] - want).norm(), 0, 1e-12) << k;
  }
  EXPECT_THROW(resample_track(c, identity_map(), 40.0, 4), DataError);  // one frame left after the skip
}

// A walk along +Z at 1.5 m/s, facing +Z, at 60 Hz for 2 s: root at (0, 1, 1.5 t), hips and shoulders
// across x (the left side at +x), the ankles swinging 0.2 sin(2 pi t) m ahead of and behind the root.
namespace {
PoseTrack walk_track(double yaw = 0.0, const Eigen::Vector3d& offset = Eigen::Vector3d::Zero()) {
  PoseTrack t;
  t.dt = 1.0 / 60.0;
  for (int f = 0; f < 120; ++f) {
    const double time = f * t.dt, z = 1.5 * time, swing = 0.2 * std::sin(2 * M_PI * time);
    Pose p;
    for (auto& j : p) j = Eigen::Vector3d(0, 1, z);
    p[kLHip] = {0.1, 1, z};
    p[kRHip] = {-0.1, 1, z};
    p[kLShoulder] = {0.2, 1.4, z};
    p[kRShoulder] = {-0.2, 1.4, z};
    p[kLAnkle] = {0.1, 0.05, z + swing};
    p[kRAnkle] = {-0.1, 0.05, z - swing};
    t.positions.push_back(transform(p, yaw, offset));
  }
  return t;
}
}  // namespace

TEST(MotionMatching, AHandMadeWalkGivesKnownFeaturesInAnyPlacement) {
  const Array2D<float> f = motion_matching_raw(walk_track());
  ASSERT_EQ(f.cols, kMotionMatchingDims);
  ASSERT_EQ(f.rows, 120);
  const double dt = 1.0 / 60.0;
  const int t = 10;
  const double swing = 0.2 * std::sin(2 * M_PI * t * dt), swing_before = 0.2 * std::sin(2 * M_PI * (t - 1) * dt);
  const double expected[27] = {
      0.1, 0.05, swing, -0.1, 0.05, -swing,                                       // feet positions
      0, 0, 1.5 + (swing - swing_before) / dt, 0, 0, 1.5 - (swing - swing_before) / dt,  // feet velocities
      0, 0, 1.5,                                                                   // hip velocity
      0, 0.5, 0, 1.0, 0, 1.5,                                                      // 20, 40, 60 frames ahead
      0, 1, 0, 1, 0, 1};                                                           // facing +Z throughout
  for (int c = 0; c < 27; ++c) EXPECT_NEAR(f(t, c), expected[c], 1e-4) << "column " << c;
  // Near the clip's end the future is clamped at its last frame (119): 19, 19 and 19 frames ahead.
  for (int c : {16, 18, 20}) EXPECT_NEAR(f(100, c), 1.5 * 19 * dt, 1e-4) << "column " << c;
  // The same walk turned and moved anywhere gives the same features (the body-aligned frame).
  const Array2D<float> g = motion_matching_raw(walk_track(1.1, {3, 0, -2}));
  for (std::int64_t i = 0; i < f.rows; ++i)
    for (int c = 0; c < 27; ++c) ASSERT_NEAR(g(i, c), f(i, c), 1e-4) << i << " " << c;
}

TEST(MotionMatching, EachBlockIsScaledByItsWeightOverItsMeanVarianceAndBadWeightsAreRefused) {
  // Three rows; in the foot-positions block only column 0 varies (1, 2, 3): its variance 2/3, the block's
  // mean variance (2/3) / 6 = 1/9, its standard deviation 1/3, so the factor is 0.75 / (1/3) = 2.25.
  Array2D<float> raw(3, 27);
  for (std::int64_t i = 0; i < 3; ++i)
    for (int c = 0; c < 27; ++c) raw(i, c) = static_cast<float>(c == 0 ? i + 1 : c < 6 ? 0 : (i == 1 ? c + 1 : 0));
  const FeatureLayout layout = motion_matching_layout({});
  const Normalisation z = fit_normalisation(raw, layout);
  EXPECT_FLOAT_EQ(z.mean[0], 2.0f);
  EXPECT_FLOAT_EQ(z.factor[0], 2.25f);
  EXPECT_FLOAT_EQ(z.factor[5], 2.25f);  // one factor per block
  // Hip velocity block (columns 12-14): values (0, c+1, 0), variance 2 (c+1)^2 / 9 each.
  double mean_var = 0;
  for (int c = 12; c < 15; ++c) mean_var += 2.0 * (c + 1) * (c + 1) / 9.0 / 3.0;
  EXPECT_NEAR(z.factor[12], 1.0 / std::sqrt(mean_var), 1e-6);
  std::vector<float> row(raw.row(0), raw.row(0) + 27);
  z.apply(row.data());
  EXPECT_FLOAT_EQ(row[0], -2.25f);
  EXPECT_EQ(motion_matching_layout({{"hip_velocity", 3.0}}).blocks[2].weight, 3.0);
  EXPECT_THROW(motion_matching_layout({{"feet", 1.0}}), DataError);
  EXPECT_THROW(motion_matching_layout({{"hip_velocity", 0.0}}), DataError);
  EXPECT_THROW(motion_matching_layout({{"hip_velocity", std::nan("")}}), DataError);
  Array2D<float> still(4, 27);  // no variance anywhere: refused, naming the block
  try {
    fit_normalisation(still, layout);
    ADD_FAILURE() << "a block without variance was normalised";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("foot_positions"), std::string::npos) << e.what();
  }
}

// The manifest's normalisation reads back as written; a short list, a NaN or a factor <= 0 is refused.
TEST(MotionMatching, NormalisationReadsBackFromTheManifestAndBadOnesAreRefused) {
  Normalisation z;
  for (int c = 0; c < 27; ++c) {
    z.mean.push_back(0.1f * c);
    z.factor.push_back(1.0f + c);
  }
  const Normalisation back = Normalisation::from_json(z.to_json(), "m");
  EXPECT_EQ(back.mean, z.mean);
  EXPECT_EQ(back.factor, z.factor);
  nlohmann::json j = z.to_json();
  j["factor"][3] = 0.0;
  EXPECT_THROW(Normalisation::from_json(j, "m"), DataError);
  j = z.to_json();
  j["mean"].erase(j["mean"].begin());
  EXPECT_THROW(Normalisation::from_json(j, "m"), DataError);
  j = z.to_json();
  j["mean"][0] = "x";
  try {
    Normalisation::from_json(j, "manifest of clip.bvh");
    ADD_FAILURE() << "a mean that is not a number was read";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("manifest of clip.bvh: normalisation.mean"), std::string::npos) << e.what();
  }
}

namespace {
// `clips` clips of `frames` rows facing +Z, trajectory positions 0, under an identity normalisation with
// the noise added; returns the raw position offsets (column 15) and direction angles (columns 21, 22),
// and checks that the feet and hip columns kept their values.
struct NoiseSample {
  std::vector<std::vector<double>> pos, angle;  // per clip, per frame
};
NoiseSample sample_noise(const TrajectoryNoise& noise, int clips, int frames) {
  Normalisation z;
  z.mean.assign(27, 0.f);
  z.factor.assign(27, 1.f);
  NoiseSample out;
  for (int c = 0; c < clips; ++c) {
    Array2D<float> rows(frames, 27);
    for (std::int64_t t = 0; t < rows.rows; ++t) {
      for (int k = 0; k < 15; ++k) rows(t, k) = 0.25f * k + 0.01f * static_cast<float>(t);
      for (int k = 21; k < 27; k += 2) rows(t, k + 1) = 1.f;  // facing +Z
    }
    const Array2D<float> before = rows;
    add_trajectory_noise(rows, z, 60.0, noise, 1000 + static_cast<std::uint64_t>(c));
    std::vector<double> p, a;
    for (std::int64_t t = 0; t < rows.rows; ++t) {
      for (int k = 0; k < 15; ++k) EXPECT_EQ(rows(t, k), before(t, k)) << "feet or hip column " << k << " moved";
      p.push_back(rows(t, 15));
      a.push_back(std::atan2(rows(t, 21), rows(t, 22)));
    }
    out.pos.push_back(std::move(p));
    out.angle.push_back(std::move(a));
  }
  return out;
}
double pooled_sd(const std::vector<std::vector<double>>& v) {
  double s = 0, n = 0;
  for (const auto& c : v)
    for (double x : c) s += x * x, n += 1;
  return std::sqrt(s / n);
}
double mean_abs_step(const std::vector<std::vector<double>>& v) {
  double s = 0, n = 0;
  for (const auto& c : v)
    for (std::size_t t = 1; t < c.size(); ++t) s += std::abs(c[t] - c[t - 1]), n += 1;
  return s / n;
}
double lag1_correlation(const std::vector<std::vector<double>>& v) {
  double xy = 0, xx = 0;
  for (const auto& c : v)
    for (std::size_t t = 1; t < c.size(); ++t) xy += c[t] * c[t - 1], xx += c[t - 1] * c[t - 1];
  return xy / xx;
}
}  // namespace

// A player's noise on the desired trajectory: every frame N(0, sigma^2) in each position offset and
// direction angle (60 clips x 1000 frames at 60 Hz, about 2,000 independent draws per process at
// tau = 0.5 s: the sample sd is within a few percent), smooth noise changing far less per frame than the
// Ornstein-Uhlenbeck process of the same sigma and tau, tau = 0 uncorrelated, the feet and hip untouched,
// and the draws fixed by the seeds.
TEST(MotionMatching, TrajectoryNoiseHasItsSigmaAtEveryFrameAndItsSmoothness) {
  TrajectoryNoise smooth;  // 0.1 m, 10 degrees, tau 0.5 s, smooth
  TrajectoryNoise rough = smooth;
  rough.smooth = false;
  TrajectoryNoise iid = smooth;
  iid.tau_s = 0;
  const NoiseSample s = sample_noise(smooth, 60, 1000), r = sample_noise(rough, 60, 1000), i = sample_noise(iid, 20, 1000);
  const double deg = 3.14159265358979323846 / 180.0;
  for (const NoiseSample* n : {&s, &r, &i}) {
    EXPECT_NEAR(pooled_sd(n->pos), 0.1, 0.012);
    EXPECT_NEAR(pooled_sd(n->angle), 10 * deg, 1.2 * deg);
  }
  // The first frames are as noisy as the rest (the processes start stationary).
  std::vector<std::vector<double>> first(1);
  for (const auto& c : s.pos) first[0].push_back(c[0]);
  EXPECT_NEAR(pooled_sd(first), 0.1, 0.035);
  EXPECT_LT(mean_abs_step(s.pos), 0.4 * mean_abs_step(r.pos));
  EXPECT_GT(lag1_correlation(s.pos), 0.99);
  EXPECT_GT(lag1_correlation(r.pos), 0.9);
  EXPECT_LT(std::abs(lag1_correlation(i.pos)), 0.05);
  // Fixed by the seeds: the same call gives the same rows; another clip seed other rows.
  const NoiseSample again = sample_noise(smooth, 2, 50);
  EXPECT_EQ(again.pos[0], sample_noise(smooth, 1, 50).pos[0]);
  EXPECT_NE(again.pos[0], again.pos[1]);
  // Rows of another width, a rate of 0 or a negative sigma are refused.
  Normalisation z;
  z.mean.assign(27, 0.f);
  z.factor.assign(27, 1.f);
  Array2D<float> pose(3, 48), mm(3, 27);
  EXPECT_THROW(add_trajectory_noise(pose, z, 60, smooth, 1), DataError);
  EXPECT_THROW(add_trajectory_noise(mm, z, 0, smooth, 1), DataError);
  TrajectoryNoise negative = smooth;
  negative.position_m = -0.1;
  EXPECT_THROW(add_trajectory_noise(mm, z, 60, negative, 1), DataError);
}
