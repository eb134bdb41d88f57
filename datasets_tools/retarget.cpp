#include "datasets_tools/retarget.h"

#include <Eigen/SVD>
#include <algorithm>
#include <array>
#include <cmath>

#include "datasets_tools/errors.h"
#include "datasets_tools/features.h"
#include "datasets_tools/joint_map.h"

namespace posebench::data {

using Eigen::Matrix3d;
using Eigen::Quaterniond;
using Eigen::Vector3d;
using deepmimic::Character;
using deepmimic::JointType;

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kClampReport = 0.1;  // rad: a clamp larger than this counts the frame as clamped
constexpr double kTwistStep = kPi / 12;  // rad: the twists least_clamped_axis tries, 15 degrees apart
constexpr double kTwistCost = 0.01;      // m of position error per radian of twist away from the limb plane's axis
constexpr double kSlipHeight = 0.12;  // m: an ankle below this is taken as planted (the rule)
// Ankle heights above the clip's ground (m, at the character's scale) between which a foot goes from level
// (planted) to in line with the shin (lifted).
constexpr double kPlantedHeight = 0.06, kLiftedHeight = 0.25;
// A source segment shorter than this (m) says nothing about its direction (two canonical joints on one point).
constexpr double kShortBone = 0.01;

// The rotation R minimising sum w |R a_i - b_i|^2 over unit directions (Kabsch, proper rotation).
Matrix3d kabsch(const std::vector<Vector3d>& a, const std::vector<Vector3d>& b) {
  Matrix3d h = Matrix3d::Zero();
  for (std::size_t i = 0; i < a.size(); ++i) {
    const double na = a[i].norm(), nb = b[i].norm();
    if (na > 1e-9 && nb > 1e-9) h += (a[i] / na) * (b[i] / nb).transpose();
  }
  const Eigen::JacobiSVD<Matrix3d> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Matrix3d d = Matrix3d::Identity();
  d(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1.0 : 1.0;
  return svd.matrixV() * d * svd.matrixU().transpose();
}

// The rotation taking orthonormal frame (a1, a2) to (b1, b2): a1 -> b1 exactly, a2 -> b2 as nearly as that allows.
Matrix3d frame_to_frame(Vector3d a1, Vector3d a2, Vector3d b1, Vector3d b2) {
  const auto frame = [](Vector3d x, Vector3d y) {
    x.normalize();
    y = (y - y.dot(x) * x).normalized();
    Matrix3d m;
    m.col(0) = x;
    m.col(1) = y;
    m.col(2) = x.cross(y);
    return m;
  };
  return frame(b1, b2) * frame(a1, a2).transpose();
}

// Intrinsic x-y-z angles of R = Rx(a) Ry(b) Rz(c), the ragdoll's Euler motor convention.
Vector3d xyz_angles(const Matrix3d& r) {
  const double b = std::asin(std::clamp(r(0, 2), -1.0, 1.0));
  return {std::atan2(-r(1, 2), r(2, 2)), b, std::atan2(-r(0, 1), r(0, 0))};
}
Matrix3d from_xyz(const Vector3d& e) {
  return (Eigen::AngleAxisd(e.x(), Vector3d::UnitX()) * Eigen::AngleAxisd(e.y(), Vector3d::UnitY()) *
          Eigen::AngleAxisd(e.z(), Vector3d::UnitZ()))
      .toRotationMatrix();
}
double angle_between(const Matrix3d& a, const Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle();
}

double angle_between_vectors(const Vector3d& a, const Vector3d& b) { return std::atan2(a.cross(b).norm(), a.dot(b)); }
double smoothstep(double lo, double hi, double x) {
  const double t = std::clamp((x - lo) / (hi - lo), 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

struct Limb {
  int upper, hinge, end;      // character joints (hip, knee, ankle / shoulder, elbow, wrist)
  int cu, ch, ce;             // canonical joints
  bool bends_negative;        // knees bend with a negative angle about z, elbows with a positive one
};

class Solver {
 public:
  explicit Solver(const Character& c) : c_(c) {
    const auto need = [&](const char* name) {
      const int j = c.find(name);
      if (j < 0) throw DataError("retarget: character " + c.source + " has no joint '" + name + "' (humanoid3d expected)");
      return j;
    };
    root_ = need("root");
    chest_ = need("chest");
    neck_ = need("neck");
    limbs_ = {{need("right_hip"), need("right_knee"), need("right_ankle"), kRHip, kRKnee, kRAnkle, true},
              {need("left_hip"), need("left_knee"), need("left_ankle"), kLHip, kLKnee, kLAnkle, true},
              {need("right_shoulder"), need("right_elbow"), need("right_wrist"), kRShoulder, kRElbow, kRWrist, false},
              {need("left_shoulder"), need("left_elbow"), need("left_wrist"), kLShoulder, kLElbow, kLWrist, false}};
    for (const Limb& l : limbs_)
      if (c.joints[l.hinge].type != JointType::Revolute || c.joints[l.upper].type != JointType::Spherical)
        throw DataError("retarget: character " + c.source + ": " + c.joints[l.hinge].name +
                        " must be a hinge below a ball joint (humanoid3d)");
    head_offset_ = c.bodies[neck_].attach;
    // Rest world positions (every rotation identity) for the bone lengths and the standing ankle height.
    // Leg length: hip to knee to ankle, the two legs' mean (the attach offsets are the rest segments).
    leg_ = 0.0;
    for (int leg = 0; leg < 2; ++leg)
      leg_ += 0.5 * (c.joints[limbs_[leg].hinge].attach.norm() + c.joints[limbs_[leg].end].attach.norm());
    // Standing ankle height: the foot body's lowest point below the ankle (a box, level).
    const auto& foot = c.bodies[limbs_[0].end];
    ankle_height_ = foot.shape == deepmimic::Shape::Box ? foot.param[1] / 2 - foot.attach.y() : 0.05;
  }

  double leg() const { return leg_; }
  /// The clip's ground (y, character scale) and the source-to-character scale: an ankle's height above it decides
  /// whether its foot is levelled.
  void set_ground(double ground_y, double scale) {
    ground_y_ = ground_y;
    scale_ = scale;
  }
  double ankle_height() const { return ankle_height_; }
  const Character& character() const { return c_; }

  // Root and chest world rotations (before limits): the spine segment above each exactly, the hip or shoulder
  // line as nearly as that allows (where skeletons differ most, so a joint below them takes the difference,
  // not the spine).
  void torso(const std::array<Vector3d, kCanonicalJoints>& p, Matrix3d& root, Matrix3d& chest) const {
    const auto attach = [&](int j) { return c_.joints[j].attach; };
    root = frame_to_frame(attach(chest_), attach(limbs_[0].upper) - attach(limbs_[1].upper), p[kChest] - p[kRoot],
                          p[kRHip] - p[kLHip]);
    // Some skeletons put the canonical neck on the chest (a zero-length segment): the spine then points at the head.
    const Vector3d up = (p[kNeck] - p[kChest]).norm() > kShortBone ? Vector3d(p[kNeck] - p[kChest]) : Vector3d(p[kHead] - p[kChest]);
    chest = frame_to_frame(attach(neck_), attach(limbs_[2].upper) - attach(limbs_[3].upper), up, p[kRShoulder] - p[kLShoulder]);
  }
  int root() const { return root_; }
  int chest() const { return chest_; }
  int neck() const { return neck_; }
  const std::vector<Limb>& limbs() const { return limbs_; }

  // One frame: world rotations of every character joint and the clamps applied; root position set later.
  void solve(const std::array<Vector3d, kCanonicalJoints>& p, std::vector<Matrix3d>& world, std::vector<Matrix3d>& local,
             RetargetStats& st, bool& clamped) {
    const int n = c_.size();
    world.assign(n, Matrix3d::Identity());
    local.assign(n, Matrix3d::Identity());
    clamped = false;
    Matrix3d chest_w;
    torso(p, world[root_], chest_w);
    local[root_] = world[root_];
    set_spherical(chest_, world[root_], chest_w, world, local, st, clamped);
    // Neck: swing of the head direction.
    const Vector3d rest_head = world[chest_] * head_offset_, want_head = p[kHead] - p[kNeck];
    const Matrix3d swing = Quaterniond::FromTwoVectors(rest_head, want_head.norm() > 1e-9 ? want_head : rest_head).toRotationMatrix();
    set_spherical(neck_, world[chest_], swing * world[chest_], world, local, st, clamped);
    for (const Limb& l : limbs_) solve_limb(l, p, world, local, st, clamped);
  }

 private:
  // Sets joint j's world rotation to `want` within its limits (relative to the parent's world `parent`).
  // Joint j's own rotation that brings it to world rotation `want` under `parent`, within its limits, and
  // how far (rad) the limits moved it.
  std::pair<Matrix3d, double> within_limits(int j, const Matrix3d& parent, const Matrix3d& want) const {
    const auto& jd = c_.joints[j];
    const Matrix3d attach = jd.attach_rotation.toRotationMatrix();
    const Matrix3d rel = attach.transpose() * parent.transpose() * want;  // the joint's own rotation
    // A rotation has two sets of x-y-z angles, (a, b, c) and (a + pi, pi - b, c + pi): the one that needs the
    // least clamping is kept (clamping the other could turn a small excess into half a turn).
    const Vector3d e0 = xyz_angles(rel);
    const auto wrap = [](double x) { return std::remainder(x, 2 * kPi); };
    const Vector3d e1(wrap(e0.x() + kPi), wrap(kPi - e0.y()), wrap(e0.z() + kPi));
    const auto clamp_all = [&](Vector3d e) {
      for (int k = 0; k < 3; ++k)
        if (jd.lim_low[k] <= jd.lim_high[k]) e[k] = std::clamp(e[k], jd.lim_low[k], jd.lim_high[k]);
      return e;
    };
    const Matrix3d k0 = from_xyz(clamp_all(e0)), k1 = from_xyz(clamp_all(e1));
    const double a0 = angle_between(rel, k0), a1 = angle_between(rel, k1);
    return a1 < a0 ? std::make_pair(k1, a1) : std::make_pair(k0, a0);
  }

  void set_spherical(int j, const Matrix3d& parent, const Matrix3d& want, std::vector<Matrix3d>& world,
                     std::vector<Matrix3d>& local, RetargetStats& st, bool& clamped) const {
    const auto& jd = c_.joints[j];
    const auto [kept, moved] = within_limits(j, parent, want);
    note_clamp(jd.name, moved, st, clamped);
    local[j] = kept;
    world[j] = parent * jd.attach_rotation.toRotationMatrix() * kept;
  }

  // A limb's position error (m, at its hinge and end joints) when its hinge axis is `axis` (world, unit, normal
  // to the upper segment u), after the limits: the upper joint's clamp moves the hinge off u, the hinge's
  // clamp the end off e. Also the larger of the two clamps (rad).
  std::pair<double, double> limb_error(const Limb& l, const Matrix3d& parent_w, const Vector3d& u, const Vector3d& e,
                                       const Vector3d& axis) const {
    const Vector3d u0 = c_.joints[l.hinge].attach, e0 = c_.joints[l.end].attach;
    const auto [kept_u, cu] = within_limits(l.upper, parent_w, frame_to_frame(u0, Vector3d::UnitZ(), u, axis));
    const Matrix3d upper_w = parent_w * c_.joints[l.upper].attach_rotation.toRotationMatrix() * kept_u;
    const Vector3d el = upper_w.transpose() * e;
    const double theta = std::atan2(e0.x() * el.y() - e0.y() * el.x(), e0.x() * el.x() + e0.y() * el.y());
    const auto& hd = c_.joints[l.hinge];
    const double kept_h = std::clamp(theta, hd.lim_low[0], hd.lim_high[0]);
    const Matrix3d hinge_w = upper_w * hd.attach_rotation.toRotationMatrix() * Eigen::AngleAxisd(kept_h, Vector3d::UnitZ());
    const double at_hinge = u0.norm() * angle_between_vectors(upper_w * u0, u);
    const double at_end = at_hinge + e0.norm() * angle_between_vectors(hinge_w * e0, e);
    return {at_hinge + at_end, std::max(cu, std::abs(theta - kept_h))};
  }

  // When the limits would clamp a limb by more than kClampReport, its twist about the upper segment is the one
  // thing left free to choose: the hinge axis is turned about u, in steps of kTwistStep each way, to the turn
  // of least position error (limb_error) plus kTwistCost per radian turned, so that a limb the limits do not
  // bind, or barely, keeps the axis its plane gives, and a straight limb's free twist goes where the shoulder
  // can take it.
  Vector3d least_clamped_axis(const Limb& l, const Matrix3d& parent_w, const Vector3d& u, const Vector3d& e,
                              const Vector3d& axis) const {
    const auto [err0, clamp0] = limb_error(l, parent_w, u, e, axis);
    if (clamp0 <= kClampReport) return axis;
    const Vector3d un = u.normalized();
    Vector3d best = axis;
    double best_cost = err0;
    for (int k = 1; k * kTwistStep < kPi + 1e-9; ++k)
      for (int sign : {1, -1}) {
        const double psi = sign * k * kTwistStep;
        const Vector3d a = Eigen::AngleAxisd(psi, un) * axis;
        const double cost = limb_error(l, parent_w, u, e, a).first + kTwistCost * std::abs(psi);
        if (cost < best_cost) best_cost = cost, best = a;
      }
    return best;
  }

  void note_clamp(const std::string& name, double a, RetargetStats& st, bool& clamped) const {
    if (a > kClampReport) {
      clamped = true;
      ++st.clamped_by_joint[name];
    }
    if (a > st.max_clamp_rad) {
      st.max_clamp_rad = a;
      st.worst_joint = name;
    }
  }

  void solve_limb(const Limb& l, const std::array<Vector3d, kCanonicalJoints>& p, std::vector<Matrix3d>& world,
                  std::vector<Matrix3d>& local, RetargetStats& st, bool& clamped) {
    const int parent = c_.joints[l.upper].parent;
    const Vector3d u = p[l.ch] - p[l.cu], e = p[l.ce] - p[l.ch];
    const Vector3d u0 = c_.joints[l.hinge].attach, e0 = c_.joints[l.end].attach;
    // The hinge axis in the world: the limb's plane normal, oriented so the joint bends its own way
    // (a knee's negative angle swings the shin backwards about +z, an elbow's positive one the forearm
    // forwards), blended into the previous frame's axis (the parent's lateral axis at the first) as the
    // limb straightens and the plane vanishes. The normal flips when the limb passes through straight
    // into hyperextension: it is then turned back to the side of the previous axis, which leaves the
    // hinge angle at its stop, rather than twisting the upper segment half a turn.
    const std::size_t li = static_cast<std::size_t>(&l - limbs_.data());
    const Vector3d un = u.normalized();
    const Vector3d bend = l.bends_negative ? e.cross(u) : u.cross(e);
    const double sin_bend = bend.norm() / std::max(1e-12, u.norm() * e.norm());
    const Vector3d lateral = world[parent] * Vector3d::UnitZ();
    Vector3d ref = have_axis_[li] ? axis_[li] : lateral;
    ref -= ref.dot(un) * un;
    if (ref.norm() < 1e-6) ref = lateral - lateral.dot(un) * un;
    ref.normalize();
    Vector3d axis = ref;
    if (bend.norm() > 1e-12) {
      Vector3d n = bend.normalized();
      // Only near straight (within 30 degrees): a deep bend cannot come from passing through straight in a frame.
      if (n.dot(ref) < 0 && sin_bend < 0.5 && u.dot(e) > 0) n = -n;
      const double w = smoothstep(0.05, 0.25, sin_bend);
      axis = w * n + (1 - w) * ref;
      if (axis.norm() < 1e-6) axis = n;
    }
    axis.normalize();
    axis = least_clamped_axis(l, world[parent], u, e, axis);
    axis_[li] = axis;
    have_axis_[li] = true;
    const Matrix3d upper_w = frame_to_frame(u0, Vector3d::UnitZ(), u, axis);
    set_spherical(l.upper, world[parent], upper_w, world, local, st, clamped);
    // Hinge angle: the lower segment in the upper joint's frame, projected on its xy plane.
    const Vector3d el = world[l.upper].transpose() * e;
    double theta = std::atan2(e0.x() * el.y() - e0.y() * el.x(), e0.x() * el.x() + e0.y() * el.y());
    const auto& hd = c_.joints[l.hinge];
    const double kept = std::clamp(theta, hd.lim_low[0], hd.lim_high[0]);
    note_clamp(hd.name, std::abs(theta - kept), st, clamped);
    local[l.hinge] = Eigen::AngleAxisd(kept, Vector3d::UnitZ()).toRotationMatrix();
    world[l.hinge] = world[l.upper] * hd.attach_rotation.toRotationMatrix() * local[l.hinge];
    // End: an ankle near the ground levels its foot with the least turn from the shin (the canonical joints
    // have no toes to say more); one in the air keeps the foot in line with the shin, as at rest. A fixed
    // wrist follows the forearm.
    const auto& ed = c_.joints[l.end];
    if (ed.type == JointType::Spherical) {
      const Matrix3d along = world[l.hinge] * ed.attach_rotation.toRotationMatrix();
      const Matrix3d level = Quaterniond::FromTwoVectors(along * Vector3d::UnitY(), Vector3d::UnitY()).toRotationMatrix() * along;
      const double w = 1.0 - smoothstep(kPlantedHeight, kLiftedHeight, scale_ * p[l.ce].y() - ground_y_);
      const Matrix3d want = Quaterniond(along).slerp(w, Quaterniond(level)).toRotationMatrix();
      set_spherical(l.end, world[l.hinge], want, world, local, st, clamped);
    } else {
      world[l.end] = world[l.hinge] * ed.attach_rotation.toRotationMatrix();
    }
  }

  const Character& c_;
  int root_ = 0, chest_ = 0, neck_ = 0;
  std::vector<Limb> limbs_;
  Vector3d head_offset_ = Vector3d::Zero();
  double leg_ = 0, ankle_height_ = 0.05;
  double ground_y_ = 0, scale_ = 1;           // the clip's ground (ankles' low point less the ankle height), scaled
  std::array<Vector3d, 4> axis_{};            // each limb's hinge axis at the previous frame (world)
  std::array<bool, 4> have_axis_{};
};

// Canonical positions of a retargeted clip at its own rate (the deepmimic joint map).
PoseTrack canonical(const Clip& clip) {
  return resample_track(clip, make_joint_map(clip.skeleton, "deepmimic", clip.source), clip.rate_hz(), 0);
}

double source_leg(const PoseTrack& t) {
  double s = 0;
  for (const auto& p : t.positions)
    s += 0.5 * ((p[kRKnee] - p[kRHip]).norm() + (p[kRAnkle] - p[kRKnee]).norm() + (p[kLKnee] - p[kLHip]).norm() +
                (p[kLAnkle] - p[kLKnee]).norm());
  return s / static_cast<double>(t.positions.size());
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  const std::size_t i = static_cast<std::size_t>(std::clamp(q, 0.0, 1.0) * static_cast<double>(v.size() - 1));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(i), v.end());
  return v[i];
}

}  // namespace

Retargeted retarget_to_character(const PoseTrack& track, const Character& character, const std::string& source) {
  if (track.size() < 2) throw DataError("retarget " + source + ": needs at least 2 frames, got " + std::to_string(track.size()));
  if (!(track.dt > 0)) throw DataError("retarget " + source + ": the track's frame time must be > 0");
  for (const auto& p : track.positions)
    for (const auto& v : p)
      if (!v.allFinite()) throw DataError("retarget " + source + ": a joint position is not finite");
  Solver solver(character);
  Retargeted out;
  Clip& clip = out.clip;
  clip.source = source;
  clip.family = "deepmimic";
  clip.skeleton = character.skeleton();
  clip.frame_time = track.dt;
  clip.frames = track.size();
  const int nj = clip.skeleton.size(), n = character.size();
  clip.local_rotation.assign(static_cast<std::size_t>(clip.frames) * nj, Quaterniond::Identity());
  clip.local_translation.assign(static_cast<std::size_t>(clip.frames) * nj, Vector3d::Zero());
  const double src_leg = source_leg(track);
  if (!(src_leg > 1e-3)) throw DataError("retarget " + source + ": the source's legs have no length");
  out.stats.scale = solver.leg() / src_leg;
  out.stats.frames = clip.frames;
  // The clip's ground at the character's scale: its ankles' low point (5th percentile) less the character's
  // standing ankle height, so the feet level where they are planted.
  std::vector<double> src_lows;
  for (const auto& p : track.positions) src_lows.push_back(out.stats.scale * std::min(p[kLAnkle].y(), p[kRAnkle].y()));
  solver.set_ground(percentile(src_lows, 0.05) - solver.ankle_height(), out.stats.scale);
  std::vector<Matrix3d> world, local;
  for (int f = 0; f < clip.frames; ++f) {
    bool clamped = false;
    solver.solve(track.positions[f], world, local, out.stats, clamped);
    out.stats.frames_clamped += clamped;
    const std::size_t base = static_cast<std::size_t>(f) * nj;
    for (int j = 0; j < n; ++j) {
      const auto& jd = character.joints[j];
      clip.local_translation[base + j] = jd.parent < 0 ? Vector3d(out.stats.scale * track.positions[f][kRoot]) : jd.attach;
      clip.local_rotation[base + j] =
          jd.parent < 0 ? Quaterniond(world[j]).normalized() : (jd.attach_rotation * Quaterniond(local[j])).normalized();
    }
    clip.local_translation[base + n] = clip.skeleton.joints[n].offset;
  }
  for (int f = 1; f < clip.frames; ++f) {
    double fastest = 0;
    for (int j = 0; j < n; ++j)
      if (character.joints[j].parent >= 0)
        fastest = std::max(fastest, clip.rotation(f - 1, j).angularDistance(clip.rotation(f, j)) / clip.frame_time);
    out.stats.frames_popping += fastest > kPopRadPerS;
    out.stats.max_turn_rad_per_s = std::max(out.stats.max_turn_rad_per_s, fastest);
  }
  // Ground the clip: its ankles' low point at the character's standing ankle height.
  const PoseTrack placed = canonical(clip);
  std::vector<double> lows;
  for (const auto& p : placed.positions) lows.push_back(std::min(p[kLAnkle].y(), p[kRAnkle].y()));
  const double dy = solver.ankle_height() - percentile(lows, 0.05);
  for (int f = 0; f < clip.frames; ++f) clip.local_translation[static_cast<std::size_t>(f) * nj].y() += dy;
  return out;
}

PoseTrack retargeted_track(const Retargeted& result) { return canonical(result.clip); }

PoseTrack retarget_track(const PoseTrack& track, const Character& character, const std::string& source) {
  PoseTrack out = canonical(retarget_to_character(track, character, source).clip);
  out.source_frame = track.source_frame;
  return out;
}

RetargetAccuracy retarget_accuracy(const PoseTrack& source, const Retargeted& result) {
  const PoseTrack ret = canonical(result.clip);
  if (ret.size() != source.size())
    throw DataError("retarget accuracy: " + std::to_string(ret.size()) + " retargeted frames for " +
                    std::to_string(source.size()) + " source frames");
  static const int parent[kCanonicalJoints] = {-1,     kRoot,      kChest,  kNeck,       kChest, kLShoulder,
                                               kLElbow, kChest,    kRShoulder, kRElbow,  kRoot,  kLHip,
                                               kLKnee, kRoot,      kRHip,   kRKnee};
  RetargetAccuracy acc;
  std::array<double, kCanonicalJoints> length{};
  for (int j = 1; j < kCanonicalJoints; ++j) length[j] = (ret.positions[0][j] - ret.positions[0][parent[j]]).norm();
  // The source rebuilt with the character's bone lengths along its own bone directions, root outwards.
  // Where skeletons place a joint differently (one's chest is mid-spine, another's at the neck) that
  // difference is counted: it is what a ragdoll of this character cannot reproduce.
  std::vector<std::array<Vector3d, kCanonicalJoints>> norm(static_cast<std::size_t>(source.size()));
  std::vector<double> lows_n, lows_r;
  for (int f = 0; f < source.size(); ++f) {
    const auto& s = source.positions[f];
    auto& n = norm[f];
    n[kRoot] = s[kRoot] * result.stats.scale;
    for (int j = 1; j < kCanonicalJoints; ++j) {
      // A source segment of no length has no direction to keep: the retargeted clip's own is taken.
      const Vector3d d = s[j] - s[parent[j]];
      const Vector3d dir = d.norm() > kShortBone ? Vector3d(d.normalized())
                                                 : Vector3d((ret.positions[f][j] - ret.positions[f][parent[j]]).normalized());
      n[j] = n[parent[j]] + dir * length[j];
    }
    lows_n.push_back(std::min(n[kLAnkle].y(), n[kRAnkle].y()));
    lows_r.push_back(std::min(ret.positions[f][kLAnkle].y(), ret.positions[f][kRAnkle].y()));
  }
  const double dy = percentile(lows_r, 0.05) - percentile(lows_n, 0.05);
  double slip_s = 0, slip_r = 0;
  for (int f = 0; f < source.size(); ++f) {
    auto& n = norm[f];
    for (auto& v : n) v.y() += dy;
    const AlignFrame an = align_frame(n.data()), ar = align_frame(ret.positions[f].data());
    for (int j = 1; j < kCanonicalJoints; ++j)
      acc.errors_m.push_back((an.to_local(n[j]) - ar.to_local(ret.positions[f][j])).norm());
    if (f == 0) continue;
    for (int a : {kLAnkle, kRAnkle}) {
      const auto horizontal = [](const Vector3d& v) { return std::hypot(v.x(), v.z()); };
      // The source as normalised and grounded (its strides scaled with its legs, as the retargeted clip's).
      if (n[a].y() < kSlipHeight) {
        slip_s += horizontal(n[a] - norm[f - 1][a]);
        ++acc.slip_frames_source;
      }
      if (ret.positions[f][a].y() < kSlipHeight) {
        slip_r += horizontal(ret.positions[f][a] - ret.positions[f - 1][a]);
        ++acc.slip_frames_retarget;
      }
    }
  }
  acc.source_slip_m = acc.slip_frames_source ? slip_s / acc.slip_frames_source : 0.0;
  acc.retarget_slip_m = acc.slip_frames_retarget ? slip_r / acc.slip_frames_retarget : 0.0;
  return acc;
}

}  // namespace posebench::data
