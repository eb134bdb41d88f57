#include "bench/pipeline/transitions.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <limits>
#include <random>
#include <stdexcept>

#include "bench/pipeline/rank_method.h"
#include "search/registry.h"

namespace posebench::pipeline {

namespace fs = std::filesystem;
namespace dm = data::deepmimic;
using Eigen::Quaterniond;
using Eigen::Vector3d;
using Canon = std::array<Vector3d, data::kCanonicalJoints>;

namespace {


std::string fmt_id(int i, const std::string& clip, double t, double d, double m, const std::string& body) {
  std::string name = fs::path(clip).stem().string();
  const std::string pre = "humanoid3d_";
  if (name.rfind(pre, 0) == 0) name = name.substr(pre.size());
  char buf[160];
  char tb[16];
  if (t >= 1e6) std::snprintf(tb, sizeof tb, "end");  // the clip's last frame
  else std::snprintf(tb, sizeof tb, "%.2f", t);
  std::snprintf(buf, sizeof buf, "s%03d_%s_t%s_d%03d_m%.0f_%s", i, name.c_str(), tb, static_cast<int>(d), m, body.c_str());
  return buf;
}

double mean_aligned_distance_cm(const Canon& a, const Canon& b) {
  const data::AlignFrame fa = data::align_frame(a.data()), fb = data::align_frame(b.data());
  double s = 0;
  for (int j = 0; j < data::kCanonicalJoints; ++j) s += (fa.to_local(a[j]) - fb.to_local(b[j])).norm();
  return 100.0 * s / data::kCanonicalJoints;
}

// Largest joint jerk (m/s³, third differences f[k+2] - 3f[k+1] + 3f[k] - f[k-1]) over the frames that
// touch the blend: f[0] is the last simulated (or, for the reference, the first placed) frame, the blend
// is f[1..blend_frames].
double max_jerk(const std::vector<Canon>& f, int blend_frames, double fps) {
  double best = 0;
  for (int k = 1; k + 2 <= blend_frames && k + 2 < static_cast<int>(f.size()); ++k)
    for (int j = 0; j < data::kCanonicalJoints; ++j)
      best = std::max(best, ((f[k + 2][j] - 3 * f[k + 1][j] + 3 * f[k][j] - f[k - 1][j]) * fps * fps * fps).norm());
  return best;
}

Quaterniond body_heading(const Canon& c) {
  const data::AlignFrame a = data::align_frame(c.data());
  return Quaterniond(Eigen::AngleAxisd(a.yaw, Vector3d::UnitY()));
}

// Local pose (clip layout) of a world pose: parent-relative rotations, root translation.
LocalPose local_of(const data::Skeleton& sk, const data::WorldPose& w) {
  LocalPose p;
  p.root_position = w.position[0];
  p.rotation.resize(sk.size());
  for (int j = 0; j < sk.size(); ++j) {
    const int par = sk.joints[j].parent;
    p.rotation[j] = par < 0 ? w.orientation[j] : (w.orientation[par].conjugate() * w.orientation[j]).normalized();
  }
  return p;
}

double json_num(double v) { return v; }
nlohmann::json num_or_null(double v) { return std::isfinite(v) ? nlohmann::json(json_num(v)) : nlohmann::json(nullptr); }

}  // namespace

Placement planted_feet_placement(const Canon& ragdoll, const Canon& clip, Placement roots) {
  Vector3d shift = Vector3d::Zero();
  int planted = 0;
  for (int foot : {data::kLAnkle, data::kRAnkle})
    if (ragdoll[foot].y() < kFootDownM && clip[foot].y() < kFootDownM) {
      shift += ragdoll[foot] - clip[foot];
      ++planted;
    }
  if (planted > 0) roots.translation += Vector3d(shift.x(), 0.0, shift.z()) / planted;
  return roots;
}

const std::vector<ScenarioKind>& scenario_kinds() {
  static const std::vector<ScenarioKind> kinds = [] {
    const std::string d = "deepmimic/humanoid3d_";
    std::vector<ScenarioKind> k;
    // DeepMimic has no idle clip. jump ends in a quiet stance with the feet side by side and level
    // within a few degrees, so its last frame, held (feet levelled: held_pose), is the idle pose. The
    // ends of getup_faceup / getup_facedown are not settled stances (one foot raised, the feet
    // tilted): held, they fall with no push at all.
    // Two repeats of the 8 × 5 × 2 grid (the same pushes) keep the kind's share as large as the others'.
    k.push_back({"stand-push", "idle standing (jump's last frame, held, feet levelled), chest or pelvis push",
                 {d + "jump.txt"}, {1e9}, true, 16, {5, 10, 15, 20, 30}, {"chest", "pelvis"}});
    k.push_back({"walk-hit", "walking clips, light / medium / heavy impacts",
                 {d + "walk.txt", d + "stealthy_walk.txt", d + "zombie_walk.txt"}, {0.2, 0.5, 0.8}, false, 8,
                 {10, 25, 50}, {"chest", "head", "pelvis"}});
    k.push_back({"action-hit", "run, jog, kick and punch clips",
                 {d + "run.txt", d + "jog.txt", d + "kick.txt", d + "punch.txt"}, {0.2, 0.5, 0.8}, false, 8,
                 {15, 40}, {"chest", "head", "pelvis"}});
    k.push_back({"fall", "impacts strong enough that a fall is expected",
                 {d + "walk.txt", d + "jog.txt", d + "getup_faceup.txt"}, {0.3, 0.6, 1e9}, false, 8, {60, 90},
                 {"chest", "pelvis"}});
    return k;
  }();
  return kinds;
}

std::vector<ScenarioKind> scenario_kinds(const std::vector<std::string>& names) {
  std::vector<ScenarioKind> out;
  for (const auto& n : names) {
    bool found = false;
    for (const auto& k : scenario_kinds())
      if (k.name == n) { out.push_back(k); found = true; }
    if (!found) {
      std::string valid;
      for (const auto& k : scenario_kinds()) valid += (valid.empty() ? "" : ", ") + k.name;
      throw std::runtime_error("transitions: unknown scenario kind '" + n + "' (valid: " + valid + ")");
    }
  }
  return out;
}

std::vector<Scenario> make_scenarios(const std::vector<ScenarioKind>& kinds, int n, std::uint64_t seed) {
  std::vector<std::vector<Scenario>> grids;
  std::mt19937_64 rng(seed);
  for (const auto& k : kinds) {
    std::vector<Scenario> grid;
    for (const auto& c : k.clips)
      for (double t : k.times)
        for (int d = 0; d < k.directions; ++d)
          for (double m : k.magnitudes)
            for (const auto& b : k.bodies) grid.push_back({"", c, t, b, 360.0 * d / k.directions, m, k.name, k.hold});
    for (std::size_t i = grid.size(); i > 1; --i) {  // Fisher-Yates with our own draw: portable order
      const std::size_t j = static_cast<std::size_t>(rng() % i);
      std::swap(grid[i - 1], grid[j]);
    }
    grids.push_back(std::move(grid));
  }
  std::vector<Scenario> out;
  const std::size_t want = n > 0 ? static_cast<std::size_t>(n) : std::numeric_limits<std::size_t>::max();
  for (std::size_t round = 0; out.size() < want; ++round) {
    bool any = false;
    for (const auto& g : grids)
      if (round < g.size() && out.size() < want) { out.push_back(g[round]); any = true; }
    if (!any) break;
  }
  for (std::size_t i = 0; i < out.size(); ++i)
    out[i].id = fmt_id(static_cast<int>(i), out[i].clip, out[i].impact_time_s, out[i].direction_deg,
                       out[i].magnitude_ns, out[i].impact_body);
  return out;
}

TransitionRunner::TransitionRunner(const data::PoseDatabase& db, const std::string& data_dir, TransitionConfig config)
    : db_(db), data_dir_(data_dir), config_(config) {
  character_ = dm::read_character(dm::character_path((fs::path(data_dir) / "deepmimic").string()));
  map_ = data::make_joint_map(character_.skeleton(), "deepmimic", character_.source);
  const auto& m = db.manifest;
  if (m.contains("options")) {
    const auto& o = m["options"];
    features_.position_weight = o.value("position_weight", 1.0);
    features_.velocity_weight = o.value("velocity_weight", 0.0);
  }
  db_rate_ = m.value("rate_hz", 30.0);
  dim_ = static_cast<int>(db.dim());
  if (dim_ != data::feature_dim(features_))
    throw std::runtime_error("transitions: database " + db.path + " has dim " + std::to_string(dim_) +
                             ", its options give " + std::to_string(data::feature_dim(features_)));
  const auto& sources = m.at("sources");
  clip_paths_.resize(sources.size());
  clip_player_.assign(sources.size(), -1);
  for (std::size_t i = 0; i < sources.size(); ++i) {
    clip_paths_[i] = sources[i].at("path").get<std::string>();
    if (sources[i].value("family", "") == "deepmimic") clip_player_[i] = 0;
  }
  for (std::int64_t r = 0; r < db.size(); ++r) {
    const int clip = db.frames(r, 0);
    if (clip < 0 || clip >= static_cast<int>(sources.size()) || clip_player_[clip] < 0) continue;
    row_db_.push_back(r);
    rows_.insert(rows_.end(), db.features.data.begin() + r * dim_, db.features.data.begin() + (r + 1) * dim_);
  }
  if (row_db_.empty())
    throw std::runtime_error("transitions: database " + db.path + " has no DeepMimic rows (the ragdoll can only play back DeepMimic clips)");
  feat_dim_ = dim_;
  if (config_.window < 1) throw std::runtime_error("transitions: window must be >= 1 (got " + std::to_string(config_.window) + ")");
  if (config_.window > 1) {
    if (std::abs(config_.handoff_search_hz - db_rate_) > 1e-6)
      throw std::runtime_error("transitions: a search window needs handoff_search_hz = the database rate (" +
                               std::to_string(db_rate_) + " Hz), got " + std::to_string(config_.handoff_search_hz));
    const int w = config_.window;
    std::vector<float> wrows;
    std::vector<std::int64_t> wdb;
    const auto times = row_times_s();
    const auto clips = row_clips();
    for (std::size_t i = static_cast<std::size_t>(w - 1); i < row_db_.size(); ++i) {
      bool even = true;  // w consecutive rows of one clip, 1 / db_rate apart (a keyframe-reduced base has gaps)
      for (std::size_t k = i + 1 - w; k < i && even; ++k)
        even = clips[k] == clips[i] && std::abs(times[k + 1] - times[k] - 1.0 / db_rate_) < 0.25 / db_rate_;
      if (!even) continue;
      wrows.insert(wrows.end(), rows_.begin() + (i + 1 - w) * feat_dim_, rows_.begin() + (i + 1) * feat_dim_);
      wdb.push_back(row_db_[i]);
    }
    if (wdb.empty()) throw std::runtime_error("transitions: no clip has " + std::to_string(w) + " evenly spaced frames");
    rows_ = std::move(wrows);
    row_db_ = std::move(wdb);
    dim_ = w * feat_dim_;
  }
}

const ClipPlayer& TransitionRunner::player_for(const std::string& rel) const {
  for (std::size_t i = 0; i < player_paths_.size(); ++i)
    if (player_paths_[i] == rel) return *players_[i];
  dm::MotionInfo info;
  data::Clip clip = dm::read_motion((fs::path(data_dir_) / rel).string(), character_, &info);
  players_.push_back(std::make_unique<ClipPlayer>(std::move(clip), info.loop_wrap));
  player_paths_.push_back(rel);
  return *players_.back();
}

std::pair<int, int> TransitionRunner::row_source(std::int64_t row) const {
  const std::int64_t r = row_db_.at(static_cast<std::size_t>(row));
  return {db_.frames(r, 0), db_.frames(r, 1)};
}

Canon TransitionRunner::canonical_of(const Ragdoll& r) const { return canonical(r.joint_pose(), map_); }

std::vector<float> TransitionRunner::features_of(const Ragdoll& r) const {
  const data::WorldPose pose = r.joint_pose();
  const Canon now = canonical(pose, map_);
  std::vector<float> out(static_cast<std::size_t>(feat_dim_));
  if (features_.velocities()) {
    // Previous positions one database frame ago, from the rigid-body point velocities.
    const std::vector<Vector3d> v = r.joint_velocities();
    data::WorldPose prev = pose;
    const double dt = 1.0 / db_rate_;
    for (std::size_t j = 0; j < prev.position.size(); ++j) prev.position[j] -= v[j] * dt;
    const Canon before = canonical(prev, map_);
    data::pose_features(now.data(), before.data(), dt, features_, out.data());
  } else {
    data::pose_features(now.data(), nullptr, 0.0, features_, out.data());
  }
  return out;
}

std::vector<float> TransitionRunner::window_query(const std::vector<float>& stream) const {
  const int w = config_.window;
  const int have = static_cast<int>(stream.size()) / feat_dim_;
  std::vector<float> q;
  q.reserve(static_cast<std::size_t>(w) * feat_dim_);
  for (int k = have - w; k < have; ++k) {
    const int row = std::max(0, k);
    q.insert(q.end(), stream.begin() + row * feat_dim_, stream.begin() + (row + 1) * feat_dim_);
  }
  return q;
}

double TransitionRunner::exact_best(const std::vector<float>& q) const {
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t r = 0; r < row_db_.size(); ++r) {
    const float* p = rows_.data() + r * dim_;
    double s = 0;
    for (int c = 0; c < dim_; ++c) {
      const double d = static_cast<double>(p[c]) - q[c];
      s += d * d;
    }
    best = std::min(best, s);
  }
  return std::sqrt(best);
}

double TransitionRunner::body_mass() const {
  double m = 0;
  for (const auto& b : character_.bodies) m += b.mass;
  return m;
}

MethodUnderTest TransitionRunner::make_method(const std::string& spec) const {
  MethodUnderTest m;
  m.spec = spec;
  if (is_rank_spec(spec)) {
    const int r = parse_rank_spec(spec);
    m.index = std::make_unique<RankIndex>(r, row_clips(), row_times_s());
    m.exact = r == 1;
    const auto t0 = std::chrono::steady_clock::now();
    m.index->build(rows());
    m.build_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return m;
  }
  const search::ParsedSpec parsed = search::parse_spec(spec);
  m.exact = search::is_exact(parsed);
  m.index = search::make_index(spec);
  const auto t0 = std::chrono::steady_clock::now();
  m.index->build(rows());
  m.build_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  m.params = m.index->make_query_params(parsed.query);
  return m;
}

std::vector<int> TransitionRunner::row_clips() const {
  std::vector<int> out;
  out.reserve(row_db_.size());
  for (std::int64_t r : row_db_) out.push_back(db_.frames(r, 0));
  return out;
}

std::vector<double> TransitionRunner::row_times_s() const {
  std::vector<double> out;
  out.reserve(row_db_.size());
  for (std::int64_t r : row_db_) {
    const int clip = db_.frames(r, 0);
    out.push_back(db_.frames(r, 1) * player_for(clip_paths_[clip]).clip().frame_time);
  }
  return out;
}

TransitionRunner::Handoff TransitionRunner::handoff_from_mocap(const std::string& clip, double time) const {
  const ClipPlayer& player = player_for(clip);
  Ragdoll r(character_, config_.ragdoll);
  const double h = player.clip().frame_time;
  const data::WorldPose pose = player.world_pose(time), before = player.world_pose(std::max(0.0, time - h)),
                        after = player.world_pose(time + h);
  r.set_link_states(r.states_from_poses(pose, time >= h ? &before : nullptr, &after, h));
  Handoff out;
  out.state = r.link_states();
  if (config_.window > 1) {
    Ragdoll w(character_, config_.ragdoll);
    for (int k = config_.window - 1; k >= 1; --k) {
      const double tk = std::max(0.0, time - k / db_rate_);
      const data::WorldPose p = player.world_pose(tk), b = player.world_pose(std::max(0.0, tk - h)),
                            a = player.world_pose(tk + h);
      w.set_link_states(w.states_from_poses(p, tk >= h ? &b : nullptr, &a, h));
      const std::vector<float> f = features_of(w);
      out.stream.insert(out.stream.end(), f.begin(), f.end());
    }
  }
  const std::vector<float> now = features_of(r);
  out.stream.insert(out.stream.end(), now.begin(), now.end());
  out.query = config_.window > 1 ? window_query(out.stream) : now;
  out.exact_dist = exact_best(out.query);
  out.reason = "mocap state";
  out.penetration = std::min(0.0, r.lowest_point());
  out.trace.phase("mocap");
  out.trace.frames.push_back(canonical(pose, map_));
  return out;
}

PoseTarget TransitionRunner::clip_target(const ClipPlayer& player, double t) const {
  PoseTarget target = pose_target(player, player.local_pose(t));
  if (!config_.target_velocity) return target;
  const double h = 0.5 * player.clip().frame_time;
  const double ta = std::max(0.0, t - h), tb = t + h;
  const PoseTarget a = pose_target(player, player.local_pose(ta)), b = pose_target(player, player.local_pose(tb));
  target.velocity.assign(character_.size(), Vector3d::Zero());
  for (int j = 1; j < character_.size(); ++j) {
    if (character_.joints[j].type == dm::JointType::Revolute) {
      target.velocity[j].z() = std::remainder(b.state.angle[j] - a.state.angle[j], 2 * M_PI) / (tb - ta);
    } else if (character_.joints[j].type == dm::JointType::Spherical) {
      Quaterniond d = b.state.rotation[j] * a.state.rotation[j].conjugate();
      if (d.w() < 0) d.coeffs() = -d.coeffs();
      const Eigen::AngleAxisd aa(d.normalized());
      target.velocity[j] = aa.axis() * aa.angle() / (tb - ta);
    }
  }
  return target;
}

PoseTarget TransitionRunner::pose_target(const ClipPlayer& player, const LocalPose& lp) const {
  PoseTarget target;
  target.state = dm::joint_state(player.clip(), 0, character_);
  for (int j = 1; j < character_.size(); ++j) {
    target.state.rotation[j] = (character_.joints[j].attach_rotation.conjugate() * lp.rotation[j]).normalized();
    const Quaterniond& q = target.state.rotation[j];
    target.state.angle[j] = 2.0 * std::atan2(q.z(), q.w());
    if (target.state.angle[j] > M_PI) target.state.angle[j] -= 2 * M_PI;
  }
  return target;
}

TransitionRunner::HeldPose TransitionRunner::held_pose(const ClipPlayer& player, double t) const {
  // At t = duration a "wrap" clip is already in its next cycle, whose frame 0 equals the last frame
  // only for truly cyclic clips (jump is marked wrap but is not); a held end means the last frame.
  LocalPose lp = player.local_pose(std::min(t, std::nextafter(player.duration(), 0.0)));
  const data::Skeleton& sk = player.clip().skeleton;
  data::WorldPose w = forward_kinematics(sk, lp);
  for (const char* name : {"left_ankle", "right_ankle"}) {
    const int j = character_.find(name);
    if (j <= 0) continue;
    const Vector3d f = w.orientation[j] * Vector3d::UnitX();
    const Quaterniond level(Eigen::AngleAxisd(std::atan2(-f.z(), f.x()), Vector3d::UnitY()));
    lp.rotation[j] = (w.orientation[character_.joints[j].parent].conjugate() * level).normalized();
  }
  w = forward_kinematics(sk, lp);
  Ragdoll probe(character_, config_.ragdoll);
  probe.set_link_states(probe.states_from_poses(w, nullptr, nullptr, 0));
  lp.root_position.y() += 0.001 - probe.lowest_point();
  return {forward_kinematics(sk, lp), pose_target(player, lp)};
}

PoseTarget TransitionRunner::current_target(const Ragdoll& r, const ClipPlayer& player) const {
  PoseTarget target;
  target.state = dm::joint_state(player.clip(), 0, character_);
  for (int j = 1; j < character_.size(); ++j) {
    target.state.rotation[j] = r.local_rotation(j);
    target.state.angle[j] = character_.joints[j].type == dm::JointType::Revolute ? r.hinge_angle(j) : 0.0;
  }
  return target;
}

std::pair<int, Vector3d> TransitionRunner::impulse_of(const Scenario& s, const Ragdoll& r, const Canon& start) const {
  // Horizontal, relative to the character's facing; scaled by push_scale.
  const Vector3d facing = body_heading(start) * Vector3d::UnitZ();
  const Vector3d dir = Quaterniond(Eigen::AngleAxisd(s.direction_deg * M_PI / 180.0, Vector3d::UnitY())) * facing;
  int body_joint = 0;
  if (s.impact_body == "chest") body_joint = character_.find("chest");
  else if (s.impact_body == "head") body_joint = character_.find("neck");
  else if (s.impact_body == "pelvis") body_joint = 0;
  else throw std::runtime_error("transitions: unknown impact body '" + s.impact_body + "' (chest, head, pelvis)");
  return {r.link_of_joint(body_joint), dir * (s.magnitude_ns * config_.push_scale)};
}

TransitionRunner::Handoff TransitionRunner::simulate_to_handoff(const Scenario& s) const {
  Handoff out;
  const ClipPlayer& player = player_for(s.clip);
  const double fps = config_.fps;
  const double t0 = std::clamp(s.impact_time_s, 0.0, player.duration());
  // The reference the ragdoll tracks: the clip played on from the impact, or held there (idle).
  auto ref_time = [&](double t) { return s.hold ? t0 : t0 + t; };
  const HeldPose held = s.hold ? held_pose(player, t0) : HeldPose{};
  // Lead-in mocap for the trace.
  out.trace.phase("mocap");
  const int lead = static_cast<int>(std::round(config_.lead_in * fps));
  double lowest = std::numeric_limits<double>::infinity();
  Ragdoll r(character_, config_.ragdoll);
  for (int k = lead; k > 0; --k) {
    const data::WorldPose w = s.hold ? held.world : player.world_pose(std::max(0.0, t0 - k / fps));
    out.trace.frames.push_back(canonical(w, map_));
    r.set_link_states(r.states_from_poses(w, nullptr, nullptr, 0));
    lowest = std::min(lowest, r.lowest_point());
  }
  // Place on the impact frame with velocities (none when held).
  const double h = player.clip().frame_time;
  const data::WorldPose pose = s.hold ? held.world : player.world_pose(t0), before = player.world_pose(std::max(0.0, t0 - h)),
                        after = player.world_pose(t0 + h);
  if (s.hold) {
    r.set_link_states(r.states_from_poses(pose, nullptr, nullptr, 0));
  } else
    r.set_link_states(r.states_from_poses(pose, t0 >= h ? &before : nullptr, &after, h));
  const auto [body_link, impulse] = impulse_of(s, r, canonical(pose, map_));
  const std::clock_t cpu0 = std::clock();
  double lowest_sim = std::numeric_limits<double>::infinity();
  // The mocap frame the ragdoll starts from may already sink into the ground (DeepMimic's feet do, by a
  // few cm); the solver pushes that out within a few steps. Penetration the simulation adds is what
  // counts against it, so depths up to the placement's own are not charged to the simulation.
  const double placed = std::min(0.0, r.lowest_point());
  const double dt = config_.ragdoll.time_step;
  const double weight = r.total_mass() * std::abs(config_.ragdoll.gravity);

  PdController pd(r, config_.pd);
  out.trace.phase("simulation");
  const int per_frame = std::max(1, static_cast<int>(std::round(1.0 / (fps * dt))));
  // Exact searches at handoff_search_hz, on trace-frame steps (a multiple of per_frame).
  const int search_every =
      config_.handoff_search_hz > 0
          ? per_frame * std::max(1, static_cast<int>(std::round(1.0 / (config_.handoff_search_hz * dt * per_frame))))
          : 0;
  bool searched_last = false;
  bool fell = false, landed = false;
  double fall_at = 0, rest_for = 0, cp_out_for = 0;
  PoseTarget frozen;  // the targets at fall onset
  for (long long step = 0;; ++step) {
    const double t = step * dt;
    const double tr = ref_time(t);
    const data::WorldPose ref_pose = s.hold ? held.world : player.world_pose(tr);
    const data::WorldPose ref_before = player.world_pose(std::max(0.0, tr - h)), ref_after = player.world_pose(tr + h);
    const bool moving = !s.hold;
    PoseTarget target = s.hold ? held.target : clip_target(player, tr);
    BalanceState bal;
    if (!fell) {
      const BalanceReference ref = balance_reference(r, ref_pose, moving ? &ref_before : nullptr,
                                                     moving ? &ref_after : nullptr, h);
      BalanceGains bg = config_.balance;
      // In gait the capture point leaves the support polygon every step and the lagging ragdoll's
      // differs from the clip's by tens of cm, so for moving clips only a gross deviation counts.
      if (moving) bg.cp_deviation = config_.moving_cp_deviation;
      bal = apply_balance(r, pd, ref, target, bg);
    }
    if (step % per_frame == 0) {
      out.trace.frames.push_back(canonical_of(r));
      // Decisions once per trace frame: loss of balance (BalanceController's tests), rest, and the
      // transition request.
      // A capture point outside the support polygon is a fall only once it has stayed out for
      // capture_point_persist_s: right after a push it always is, and the hip strategy and the
      // virtual force bring a recoverable one back within a few frames.
      cp_out_for = bal.lost && bal.why == "capture point" ? cp_out_for + per_frame * dt : 0.0;
      if (!fell && bal.lost && (bal.why != "capture point" || cp_out_for >= config_.capture_point_persist_s - 1e-9)) {
        fell = true;
        fall_at = t;
        out.fall_reason = bal.why;
        frozen = target;
        frozen.torque.clear();
        frozen.velocity.clear();  // frozen targets hold still
      }
      rest_for = r.kinetic_energy() < config_.rest_energy_j ? rest_for + per_frame * dt : 0.0;
      searched_last = false;
      bool close = false;
      if (search_every > 0 && step % search_every == 0) {
        const std::vector<float> q = features_of(r);
        out.stream.insert(out.stream.end(), q.begin(), q.end());
        searched_last = true;
        if (t >= config_.handoff_min_time - 1e-9) {
          bool finite = true;
          for (float v : q) finite = finite && std::isfinite(v);
          close = finite && exact_best(config_.window > 1 ? window_query(out.stream) : q) <= config_.handoff_dist_used();
        }
      }
      // Not while the capture-point test is failing: a body still deciding whether it falls is
      // handed off once it has caught itself, or falls.
      const bool asap = !fell && t >= config_.reaction_time && cp_out_for == 0.0;
      const bool rested = fell && rest_for >= config_.rest_hold;
      out.rest_detected = rested;
      if (close || asap || rested || t >= config_.max_fall_time) {
        out.reason = close ? "close match" : asap ? "reaction time" : rested ? "rest" : "time cap";
        break;
      }
    }
    if (fell) {
      // Targets frozen at the onset, blending into a protective crouch; the arms reach for the ground.
      if (!landed && (r.com().y() < config_.landed_com_height || t - fall_at > config_.max_reach_time)) {
        // Down (or long enough): stop reaching and hold whatever pose the body landed in, so the PD
        // acts as a damper and the body comes to rest instead of jittering under the reaching arms.
        landed = true;
        frozen = current_target(r, player);
      }
      PoseTarget ft = frozen;
      if (landed) {
        pd.apply(r, ft, std::vector<double>(character_.size(), config_.fall.body_scale));
      } else {
        protective_pose(character_, ft, (t - fall_at) / std::max(config_.fall.protective_blend_s, 1e-6));
        const FallReaction fr = fall_reaction(r, ft, config_.fall);
        pd.apply(r, ft, fr.scale);
      }
    } else {
      pd.apply(r, target, std::vector<double>(character_.size(), config_.tracking_scale));
      // Assistance helps tracking, not resisting a push: it lets go while the capture point is out,
      // so a body knocked off balance falls as it would (the fall kind keeps its falls).
      // ... and while a push has carried the capture point far from the clip's (its momentum is the
      // push's, not a tracking error).
      if (config_.assist && moving && cp_out_for == 0.0 && bal.cp_error.norm() <= config_.assist_release_cp_m) {
        double power = 0;
        const double f = apply_docking(r, r.states_from_poses(ref_pose, &ref_before, &ref_after, h),
                                       config_.assist_gains, config_.assist_max_fraction * weight, &power);
        out.assist_peak_n = std::max(out.assist_peak_n, f);
        out.assist_work_j += std::abs(power) * dt;
      }
    }
    if (step == 0 && impulse.norm() > 0) r.add_link_force_at_com(body_link, impulse / dt);
    r.step();
    lowest_sim = std::min(lowest_sim, r.lowest_point());
    if (step % 10 == 9) {
      const std::string bad = r.check_state();
      if (!bad.empty()) {
        out.failure = bad + " at " + std::to_string(t) + " s after impact";
        break;
      }
    }
  }
  out.fell = fell;
  out.fall_time = fell ? fall_at : NAN;
  out.time_since_impact = r.time();
  out.sim_seconds = r.time();
  out.penetration = std::min({0.0, lowest, lowest_sim});
  out.sim_penetration = lowest_sim < placed - 0.005 ? std::min(0.0, lowest_sim) : 0.0;
  out.cpu_s = static_cast<double>(std::clock() - cpu0) / CLOCKS_PER_SEC;
  if (!out.failure.empty()) return out;
  out.state = r.link_states();
  out.query = features_of(r);
  if (!searched_last) out.stream.insert(out.stream.end(), out.query.begin(), out.query.end());
  if (config_.window > 1) out.query = window_query(out.stream);
  for (float v : out.query)
    if (!std::isfinite(v)) {
      out.failure = "non-finite query features";
      return out;
    }
  out.exact_dist = exact_best(out.query);
  return out;
}

// The matched frame a method's answer leads to: its clip, time, joint targets and canonical pose.
struct TransitionRunner::Match {
  const ClipPlayer* player = nullptr;
  int frame = 0;
  double time = 0;
  PoseTarget target;
  Canon canon;
};

ScenarioResult TransitionRunner::finish(const Scenario& s, const Handoff& h, const MethodUnderTest& m) const {
  ScenarioResult res = start_result(s, h, m);
  Penetration pen{h.penetration, h.sim_penetration};
  if (!h.failure.empty()) {
    res.failure_reason = h.failure;
    res.failures.push_back(h.failure);
    record_penetration(res, pen);
    return res;
  }
  if (!search_match(h, m, res)) return res;
  Match match = load_match(res);
  const std::clock_t cpu0 = std::clock();
  Ragdoll r(character_, config_.ragdoll);
  r.set_link_states(h.state);
  const bool settled_ok = settle(r, match, res, pen);
  if (settled_ok) {
    const double blend_s = blend_into_mocap(r, match, res, pen);
    res.time_to_mocap_s = h.time_since_impact + res.sim_seconds + blend_s;
  }
  record_penetration(res, pen);
  res.cpu_s = static_cast<double>(std::clock() - cpu0) / CLOCKS_PER_SEC;
  if (settled_ok) judge(res);
  else res.failures.push_back(res.failure_reason);
  return res;
}

ScenarioResult TransitionRunner::start_result(const Scenario& s, const Handoff& h, const MethodUnderTest& m) const {
  ScenarioResult res;
  res.method = m.spec;
  res.scenario = s;
  res.trace = h.trace;
  res.fell = h.fell;
  res.rest_detected = h.rest_detected;
  res.fall_time_s = h.fall_time;
  res.fall_reason = h.fall_reason;
  res.assist_peak_n = h.assist_peak_n;
  res.assist_work_j = h.assist_work_j;
  res.time_to_search_s = h.time_since_impact;
  res.handoff_reason = h.reason;
  res.handoff_exact_dist = h.exact_dist;
  return res;
}

void TransitionRunner::record_penetration(ScenarioResult& res, const Penetration& pen) const {
  res.penetration_all_cm = std::max(0.0, -100.0 * std::min(pen.lowest, pen.lowest_sim));
  res.penetration_cm = std::max(0.0, -100.0 * pen.lowest_sim);
}

bool TransitionRunner::search_match(const Handoff& h, const MethodUnderTest& m, ScenarioResult& res) const {
  const search::MatrixView q{h.query.data(), 1, dim_};
  std::int64_t id = -1;
  float dist = 0;
  const int reps = std::max(1, config_.latency_repeats);
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < reps; ++i) m.index->search(q, 1, &id, &dist, m.params.get(), nullptr);
  res.search_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  res.latency_us = 1e6 * res.search_s / reps;
  if (id < 0) {
    res.failure_reason = "search returned no result (the method found no candidate)";
    res.failures.push_back(res.failure_reason);
    return false;
  }
  res.match_dist = dist;
  res.match_ratio = (dist + 1e-6) / (h.exact_dist + 1e-6);
  const auto [clip, frame] = row_source(id);
  res.matched_clip = clip_paths_[clip];
  res.matched_frame = frame;
  return true;
}

TransitionRunner::Match TransitionRunner::load_match(const ScenarioResult& res) const {
  Match mt;
  mt.player = &player_for(res.matched_clip);
  mt.frame = std::clamp(res.matched_frame, 0, mt.player->clip().frames - 1);
  mt.time = mt.frame * mt.player->clip().frame_time;
  mt.target.state = dm::joint_state(mt.player->clip(), mt.frame, character_);
  mt.canon = canonical(data::forward_kinematics(mt.player->clip(), mt.frame), map_);
  return mt;
}

bool TransitionRunner::settle(Ragdoll& r, Match& mt, ScenarioResult& res, Penetration& pen) const {
  const double fps = config_.fps, dt = config_.ragdoll.time_step;
  PdController pd(r, config_.pd);
  res.trace.phase("settle");
  const int per_frame = std::max(1, static_cast<int>(std::round(1.0 / (fps * dt))));
  const bool upright_target = mt.target.state.root_position.y() > 0.6;
  const long long max_steps = static_cast<long long>(std::round(config_.settle_time / dt));
  const double start_time = mt.time;
  // dock_playing: the target is the matched clip playing on from the matched frame, not that frame.
  auto advance = [&](double t) {
    if (!config_.dock_playing) return;
    mt.time = start_time + t;
    mt.target = clip_target(*mt.player, mt.time);
    mt.canon = canonical(mt.player->world_pose(mt.time), map_);
  };
  Canon last = canonical_of(r);
  double path = 0, work = 0;
  double residual = mean_aligned_distance_cm(last, mt.canon);
  // Settling ends when the pose is within tolerance, when the time budget is spent, or when it has
  // stopped getting closer (no new best for settle_patience s): holding a frame that is not statically
  // balanced (a walking frame, say) only drifts further away, so blending from the closest pose wins.
  // The settle is simulated ahead and hands back at the closest pose it reached: the shown motion
  // ends there (the frames after it are dropped), as a game would decide by stepping a copy of the
  // ragdoll. Without this the blend starts settle_patience after the best, from a pose that has
  // drifted away again (a moving body held at a static frame), and an early hand-off is judged by
  // that drift rather than by its match.
  struct Best {
    std::vector<LinkState> state;
    double time = 0, path = 0, work = 0, lowest_sim = 0, match_time = 0;
    std::size_t frames = 0;
  };
  auto snapshot = [&](double path_now, double work_now) {
    return Best{r.link_states(), r.time(), path_now, work_now, pen.lowest_sim, mt.time, res.trace.frames.size()};
  };
  const double time0 = r.time();
  Best best_state = snapshot(0, 0);
  double best = residual;
  long long best_step = 0;
  const long long patience = static_cast<long long>(std::round(config_.settle_patience / dt));
  for (long long step = 0; step < max_steps && residual > config_.settle_tolerance_cm && step - best_step <= patience;
       ++step) {
    // The target frame placed at the ragdoll's root position and heading: what docking pulls toward and
    // where balance takes its COM target from.
    const Placement pl = Placement::matching(data::align_frame(mt.canon.data()), data::align_frame(canonical_of(r).data()));
    const data::WorldPose tw = mt.player->world_pose(mt.time, pl);
    if (config_.docking) {
      double power = 0;
      if (config_.dock_playing) {
        const double h = mt.player->clip().frame_time;
        const data::WorldPose before = mt.player->world_pose(std::max(0.0, mt.time - h), pl),
                              after = mt.player->world_pose(mt.time + h, pl);
        apply_docking(r, r.states_from_poses(tw, &before, &after, h), config_.docking_gains, 0, &power);
      } else {
        apply_docking(r, r.states_from_poses(tw, nullptr, nullptr, 0), config_.docking_gains, 0, &power);
      }
      work += std::abs(power) * dt;
    }
    PoseTarget goal = mt.target;
    if (upright_target) apply_balance(r, pd, balance_reference(r, tw, nullptr, nullptr, 0), goal, config_.balance);
    pd.apply(r, goal);
    r.step();
    advance(r.time());
    pen.lowest_sim = std::min(pen.lowest_sim, r.lowest_point());
    if (step % per_frame == 0) {
      const Canon c = canonical_of(r);
      for (int j = 0; j < data::kCanonicalJoints; ++j) path += (c[j] - last[j]).norm();
      last = c;
      res.trace.frames.push_back(c);
      residual = mean_aligned_distance_cm(c, mt.canon);
      if (residual < best - 0.05) {
        best = residual;
        best_step = step;
        best_state = snapshot(path, work);
      }
    }
    if (step % 10 == 9) {
      const std::string bad = r.check_state();
      if (!bad.empty()) {
        res.failure_reason = bad + " while settling";
        res.sim_seconds = r.time() - time0;
        return false;
      }
    }
  }
  Canon end = canonical_of(r);
  for (int j = 0; j < data::kCanonicalJoints; ++j) path += (end[j] - last[j]).norm();
  double settle_s = r.time() - time0;
  if (config_.settle_at_best && mean_aligned_distance_cm(end, mt.canon) > best) {
    r.set_link_states(best_state.state);
    res.trace.frames.resize(best_state.frames);
    path = best_state.path;
    work = best_state.work;
    pen.lowest_sim = best_state.lowest_sim;
    settle_s = best_state.time - time0;
    if (config_.dock_playing) advance(best_state.match_time - start_time);
    end = canonical_of(r);
  }
  res.sim_seconds = settle_s;
  res.settle_path_m = path;
  res.assist_work_j += work;
  res.settle_residual_cm = mean_aligned_distance_cm(end, mt.canon);
  res.settled = res.settle_residual_cm <= config_.settle_tolerance_cm;
  return true;
}

Placement TransitionRunner::foot_placement(const Canon& end, const Match& mt) const {
  const Placement roots = Placement::matching(data::align_frame(mt.canon.data()), data::align_frame(end.data()));
  return planted_feet_placement(end, canonical(mt.player->world_pose(mt.time, roots), map_), roots);
}

double TransitionRunner::blend_into_mocap(const Ragdoll& r, const Match& mt, ScenarioResult& res, Penetration& pen) const {
  const double fps = config_.fps;
  const Canon end_canon = canonical_of(r);
  const Placement pl = foot_placement(end_canon, mt);
  const data::Skeleton& sk = mt.player->clip().skeleton;
  const LocalPose sim_pose = local_of(sk, r.joint_pose());
  Ragdoll probe(character_, config_.ragdoll);  // kinematic penetration probe
  const int blend_frames = std::max(1, static_cast<int>(std::round(config_.blend_time * fps)));
  const int after_frames = static_cast<int>(std::round(config_.playback_after * fps));
  const int blend_start = static_cast<int>(res.trace.frames.size());
  res.trace.phase("blend");
  std::vector<Canon> reference;  // the placed clip alone over the same frames (jerk_ratio's denominator)
  reference.push_back(canonical(mt.player->world_pose(mt.time, pl), map_));
  double jump = 0;
  for (int j = 0; j < data::kCanonicalJoints; ++j) jump = std::max(jump, (reference[0][j] - end_canon[j]).norm());
  res.blend_jump_cm = 100.0 * jump;
  double skate = 0;
  Canon prev = end_canon;
  LocalPose mp0 = mt.player->local_pose(mt.time);  // the matched frame, placed
  mp0.root_position = pl.apply(mp0.root_position);
  mp0.rotation[0] = pl.apply(mp0.rotation[0]).normalized();
  // Foot locks (config_.foot_lock): a foot planted in the clip stays where the shown foot already is
  // and moves only with the clip's own foot (two-bone IK on that leg); a lock holds past the blend
  // until the clip lifts that foot, and its offset then decays while the foot is in the air. The
  // shown motion is back on the clip once no lock holds an offset.
  struct Lock {
    bool on = false;
    Vector3d offset = Vector3d::Zero();  // target − free ankle, horizontal
    Vector3d released = Vector3d::Zero();  // the offset when the clip lifted the foot
    int air_frames = 0;                    // frames since, with the clip's foot in the air
    int held = 0;                          // frames the lock has held
  };
  const int release_frames = std::max(1, static_cast<int>(std::round(config_.foot_lock_release_s * fps)));
  const int ease_frames = std::max(1, static_cast<int>(std::round(config_.foot_lock_ease_s * fps)));
  std::array<Lock, 2> locks;
  const std::array<int, 2> feet{data::kLAnkle, data::kRAnkle};
  const std::array<std::array<int, 3>, 2> legs{
      {{character_.find("left_hip"), character_.find("left_knee"), character_.find("left_ankle")},
       {character_.find("right_hip"), character_.find("right_knee"), character_.find("right_ankle")}}};
  // Each leg's length straight, and its knee's flexing axis: DeepMimic knees are revolute about z (no
  // attach rotation) with limits [−π, 0], so flexion is a negative rotation (the sign is read from the
  // limits).
  std::array<double, 2> leg_reach{};
  std::array<std::optional<Vector3d>, 2> knee_flex;
  for (std::size_t i = 0; i < 2; ++i) {
    const auto& leg = legs[i];
    if (leg[1] <= 0 || leg[2] <= 0) continue;
    leg_reach[i] = sk.joints[static_cast<std::size_t>(leg[1])].offset.norm() + sk.joints[static_cast<std::size_t>(leg[2])].offset.norm();
    const auto& knee = character_.joints[static_cast<std::size_t>(leg[1])];
    if (knee.type == dm::JointType::Revolute && knee.attach_rotation.angularDistance(Quaterniond::Identity()) < 1e-9)
      knee_flex[i] = Vector3d(0, 0, knee.lim_high[0] <= 0 ? -1.0 : 1.0);
  }
  int mocap_from = blend_frames;  // the first frame shown exactly as the clip from there on
  for (int k = 1; k <= blend_frames + after_frames; ++k) {
    if (k == blend_frames + 1) res.trace.phase("mocap");
    LocalPose mp = mt.player->local_pose(mt.time + k / fps);
    mp.root_position = pl.apply(mp.root_position);
    mp.rotation[0] = pl.apply(mp.rotation[0]).normalized();
    LocalPose shown = mp;
    if (k <= blend_frames) {
      const double u = static_cast<double>(k) / blend_frames, a = u * u * (3 - 2 * u);  // smoothstep
      if (config_.offset_blend) {
        // The clip plays on from the matched frame and the sim-to-clip offset at the hand-back decays
        // to none: the clip's own motion (a planted foot, say) shows through from the first frame.
        shown.root_position = mp.root_position + (1 - a) * (sim_pose.root_position - mp0.root_position);
        for (std::size_t j = 0; j < shown.rotation.size(); ++j) {
          const Quaterniond off = (sim_pose.rotation[j] * mp0.rotation[j].conjugate()).normalized();
          shown.rotation[j] = (off.slerp(a, Quaterniond::Identity()) * mp.rotation[j]).normalized();
        }
      } else {
        shown.root_position = (1 - a) * sim_pose.root_position + a * mp.root_position;
        for (std::size_t j = 0; j < shown.rotation.size(); ++j)
          shown.rotation[j] = sim_pose.rotation[j].slerp(a, mp.rotation[j]).normalized();
      }
    }
    reference.push_back(canonical(forward_kinematics(sk, mp), map_));
    const Canon& rn = reference.back();
    const Canon& rp = reference[reference.size() - 2];
    if (config_.foot_lock) {
      // The pose before the locks' IK: each lock moves only its own leg, so the hips stay where this has them.
      const data::WorldPose free_world = forward_kinematics(sk, shown);
      const Canon free = canonical(free_world, map_);
      for (int i = 0; i < 2; ++i) {
        const int f = feet[static_cast<std::size_t>(i)];
        Lock& lock = locks[static_cast<std::size_t>(i)];
        // Planted: low, and still in the clip (a shuffling foot near the ground is not planted).
        const Vector3d step = rn[f] - rp[f];
        const bool planted = rn[f].y() < kFootDownM && rp[f].y() < kFootDownM && prev[f].y() < kFootDownM &&
                             Eigen::Vector2d(step.x(), step.z()).norm() * fps < config_.foot_lock_speed;
        if (planted && (k <= blend_frames || lock.on)) {
          if (!lock.on) lock.held = 0;
          lock.on = true;
          // Full at the blend's first frame (the shown foot is still the simulated one); later, eased in
          // from the offset it had (none, or a fading earlier lock's) over ease_frames.
          const double w = k == 1 ? 1.0 : std::min(1.0, (lock.held + 1.0) / ease_frames);
          ++lock.held;
          lock.offset = w * (prev[f] + (rn[f] - rp[f]) - free[f]) + (1.0 - w) * lock.offset;
          lock.offset.y() = 0.0;
        } else if (!lock.offset.isZero()) {
          // Released: the offset fades out along a smootherstep (zero velocity and acceleration at
          // both ends), so letting go adds no kink to the foot's path.
          if (lock.on) {
            lock.on = false;
            lock.released = lock.offset;
            lock.air_frames = 0;
          }
          // The fade's clock runs only while the clip has the foot in the air: a foot released low
          // and fast (a run's toe-off) would otherwise slide along the ground as its offset fades.
          lock.air_frames += rn[f].y() >= kFootDownM;
          const double u = std::min(1.0, static_cast<double>(lock.air_frames) / release_frames);
          lock.offset = (1.0 - u * u * u * (u * (6 * u - 15) + 10)) * lock.released;
          if (u >= 1.0) lock.offset.setZero();
        }
        const auto& leg = legs[static_cast<std::size_t>(i)];
        if (!lock.offset.isZero() && leg[0] > 0 && leg[1] > 0 && leg[2] > 0) {
          const Vector3d& hip = free_world.position[static_cast<std::size_t>(leg[0])];
          const Vector3d goal = reachable_foot_target(hip, free[f] + lock.offset, free[f], leg_reach[static_cast<std::size_t>(i)],
                                                      config_.foot_lock_soft_reach);
          two_bone_ik(sk, shown, leg[0], leg[1], leg[2], goal, knee_flex[static_cast<std::size_t>(i)]);
        }
        if (lock.on || !lock.offset.isZero()) mocap_from = std::max(mocap_from, k + 1);
      }
    }
    const data::WorldPose w = forward_kinematics(sk, shown);
    const Canon c = canonical(w, map_);
    res.trace.frames.push_back(c);
    probe.set_link_states(probe.states_from_poses(w, nullptr, nullptr, 0));
    pen.lowest = std::min(pen.lowest, probe.lowest_point());
    // Skate = how far the shown ankle slides relative to where the clip puts it, while that foot is
    // on the ground (below kFootDownM, shown and clip): the horizontal part of (shown step - clip step),
    // over every frame shown (zero once the clip is shown as it is). The clip's own foot motion (a
    // rolling stance foot, a low swing foot) is the data's, and a transition that shows the clip
    // exactly has no skate.
    for (int foot : feet)
      if (c[foot].y() < kFootDownM && prev[foot].y() < kFootDownM && rn[foot].y() < kFootDownM && rp[foot].y() < kFootDownM) {
        const Vector3d slip = (c[foot] - prev[foot]) - (rn[foot] - rp[foot]);
        skate += Eigen::Vector2d(slip.x(), slip.z()).norm();
      }
    prev = c;
  }
  // Jerk over every frame that is not yet the clip as it is (the blend, and any lock still held).
  const int differs = std::min(mocap_from, blend_frames + after_frames);
  const std::vector<Canon> blended(res.trace.frames.begin() + blend_start - 1, res.trace.frames.end());
  const double j_blend = max_jerk(blended, differs, fps);
  const double j_ref = max_jerk(reference, differs, fps);
  res.jerk_ratio = j_blend / std::max(j_ref, config_.jerk_floor);
  res.foot_skate_cm = 100.0 * skate;
  return mocap_from / fps;
}

void TransitionRunner::judge(ScenarioResult& res) const {
  auto fail = [&](const std::string& why) { res.failures.push_back(why); };
  auto cm = [](double v) {
    char b[32];
    std::snprintf(b, sizeof b, "%.2f", v);
    return std::string(b);
  };
  if (!(res.settle_residual_cm <= config_.success_residual_cm))
    fail("settle residual " + cm(res.settle_residual_cm) + " cm over " + cm(config_.success_residual_cm) + " cm");
  if (!(res.foot_skate_cm <= config_.max_skate_cm))
    fail("foot skate " + cm(res.foot_skate_cm) + " cm over " + cm(config_.max_skate_cm) + " cm");
  if (!(res.jerk_ratio <= config_.max_jerk_ratio))
    fail("jerk ratio " + cm(res.jerk_ratio) + " over " + cm(config_.max_jerk_ratio));
  if (!(res.penetration_cm <= config_.max_penetration_cm))
    fail("simulated ground penetration " + cm(res.penetration_cm) + " cm over " + cm(config_.max_penetration_cm) + " cm");
  if (res.fell && res.scenario.kind != "fall") fail("fell where no fall was expected (" + res.fall_reason + ")");
  if (!std::isfinite(res.time_to_mocap_s)) fail("not back on mocap");
  if (res.failure_reason.empty() && !res.failures.empty()) res.failure_reason = res.failures.front();
  res.success = res.failures.empty() && res.failure_reason.empty();
}

nlohmann::json ScenarioResult::to_json() const {
  return {{"method", method},
          {"scenario_id", scenario.id},
          {"clip", scenario.clip},
          {"impact_time_s", scenario.impact_time_s},
          {"impact_body", scenario.impact_body},
          {"direction_deg", scenario.direction_deg},
          {"magnitude_ns", scenario.magnitude_ns},
          {"latency_us", num_or_null(latency_us)},
          {"match_dist", num_or_null(match_dist)},
          {"match_ratio", num_or_null(match_ratio)},
          {"matched_clip", matched_clip},
          {"matched_frame", matched_frame},
          {"settle_residual_cm", num_or_null(settle_residual_cm)},
          {"blend_jump_cm", num_or_null(blend_jump_cm)},
          {"foot_skate_cm", num_or_null(foot_skate_cm)},
          {"jerk_ratio", num_or_null(jerk_ratio)},
          {"time_to_mocap_s", num_or_null(time_to_mocap_s)},
          {"settle_path_m", num_or_null(settle_path_m)},
          {"penetration_cm", num_or_null(penetration_cm)},
          {"penetration_all_cm", num_or_null(penetration_all_cm)},
          {"handoff_reason", handoff_reason},
          {"handoff_exact_dist", num_or_null(handoff_exact_dist)},
          {"settled", settled},
          {"kind", scenario.kind},
          {"hold", scenario.hold},
          {"fell", fell},
          {"fall_time_s", num_or_null(fall_time_s)},
          {"fall_reason", fall_reason},
          {"rest_detected", rest_detected},
          {"assist_peak_n", assist_peak_n},
          {"assist_work_j", assist_work_j},
          {"time_to_search_s", num_or_null(time_to_search_s)},
          {"success", success},
          {"failure_reason", failure_reason},
          {"failures", failures},
          {"sim_seconds", sim_seconds}};
}

nlohmann::json trace_json(const ScenarioResult& r, double fps) {
  nlohmann::json joints = nlohmann::json::array();
  for (auto n : data::canonical_joint_names()) joints.push_back(std::string(n));
  nlohmann::json phases = nlohmann::json::array();
  for (const auto& [name, start] : r.trace.phases) phases.push_back({{"name", name}, {"start_frame", start}});
  nlohmann::json frames = nlohmann::json::array();
  for (const auto& f : r.trace.frames) {
    nlohmann::json row = nlohmann::json::array();
    for (const auto& p : f) row.push_back({std::round(p.x() * 1e4) / 1e4, std::round(p.y() * 1e4) / 1e4, std::round(p.z() * 1e4) / 1e4});
    frames.push_back(std::move(row));
  }
  return {{"schema_version", 1}, {"kind", "transition-trace"}, {"method", r.method}, {"scenario_id", r.scenario.id},
          {"fps", fps},          {"joints", joints},             {"phases", phases},  {"frames", frames}};
}

}  // namespace posebench::pipeline
