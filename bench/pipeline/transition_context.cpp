#include "bench/pipeline/transition_context.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <stdexcept>

namespace posebench::pipeline {

namespace fs = std::filesystem;
namespace dm = data::deepmimic;
using Eigen::Vector3d;

const ClipCache::Entry& ClipCache::entry(const std::string& rel) const {
  if (const auto it = entries_.find(rel); it != entries_.end()) return it->second;
  Entry e;
  if (data::is_retargeted_source(*manifest_, rel)) {
    data::RetargetedSource src = data::source_clip_retargeted(*manifest_, rel);
    e.player = std::make_unique<ClipPlayer>(std::move(src.clip), false);
    e.source_frame = std::move(src.source_frame);
  } else {
    dm::MotionInfo info;
    data::Clip clip = dm::read_motion((fs::path(data_dir_) / rel).string(), *character_, &info);
    e.player = std::make_unique<ClipPlayer>(std::move(clip), info.loop_wrap);
  }
  return entries_.emplace(rel, std::move(e)).first->second;
}

const ClipPlayer& ClipCache::get(const std::string& rel) const { return *entry(rel).player; }

int ClipCache::frame_of(const std::string& rel, int source_frame) const {
  const std::vector<int>& s = entry(rel).source_frame;
  if (s.empty()) return source_frame;
  // Resampled frames map to non-decreasing source frames: the first equal one, else the nearest (the earlier on a tie).
  const auto it = std::lower_bound(s.begin(), s.end(), source_frame);
  if (it == s.end() || (*it != source_frame && it != s.begin() && source_frame - *(it - 1) <= *it - source_frame))
    return static_cast<int>(std::lower_bound(s.begin(), s.end(), *(it - 1)) - s.begin());
  return static_cast<int>(it - s.begin());
}

namespace {

// The database's rows whose clip the ragdoll can play (DeepMimic or retargeted), appended to ctx.rows / ctx.row_db.
void keep_playable_rows(TransitionContext& ctx) {
  const auto& sources = ctx.db.manifest.at("sources");
  std::vector<bool> playable(sources.size(), false);
  ctx.clip_paths.resize(sources.size());
  for (std::size_t i = 0; i < sources.size(); ++i) {
    ctx.clip_paths[i] = sources[i].at("path").get<std::string>();
    playable[i] = sources[i].value("family", "") == "deepmimic" || sources[i].contains("retargeted");
  }
  const int dim = ctx.dim;
  for (std::int64_t r = 0; r < ctx.db.size(); ++r) {
    const int clip = ctx.db.frames(r, 0);
    if (clip < 0 || clip >= static_cast<int>(sources.size()) || !playable[static_cast<std::size_t>(clip)]) continue;
    ctx.row_db.push_back(r);
    ctx.rows.insert(ctx.rows.end(), ctx.db.features.data.begin() + r * dim, ctx.db.features.data.begin() + (r + 1) * dim);
  }
  if (ctx.row_db.empty())
    throw std::runtime_error("transitions: database " + ctx.db.path +
                             " has no rows the ragdoll can play (DeepMimic clips, or BVH clips a ragdoll database "
                             "retargeted onto the character: posebench data build ragdoll-all)");
}

// Each searched row becomes `window` consecutive rows of one clip (TransitionConfig::window).
void make_windows(TransitionContext& ctx) {
  const TransitionConfig& config = ctx.config;
  if (config.window < 1) throw std::runtime_error("transitions: window must be >= 1 (got " + std::to_string(config.window) + ")");
  if (config.window == 1) return;
  const double db_rate = ctx.db_rate;
  if (std::abs(config.handoff_search_hz - db_rate) > 1e-6)
    throw std::runtime_error("transitions: a search window needs handoff_search_hz = the database rate (" +
                             std::to_string(db_rate) + " Hz), got " + std::to_string(config.handoff_search_hz));
  const int w = config.window, feat_dim = ctx.feat_dim;
  std::vector<float> wrows;
  std::vector<std::int64_t> wdb;
  const auto times = ctx.row_times_s();
  const auto clip_of = ctx.row_clips();
  for (std::size_t i = static_cast<std::size_t>(w - 1); i < ctx.row_db.size(); ++i) {
    bool even = true;  // w consecutive rows of one clip, 1 / db_rate apart (a keyframe-reduced base has gaps)
    for (std::size_t k = i + 1 - w; k < i && even; ++k)
      even = clip_of[k] == clip_of[i] && std::abs(times[k + 1] - times[k] - 1.0 / db_rate) < 0.25 / db_rate;
    if (!even) continue;
    wrows.insert(wrows.end(), ctx.rows.begin() + (i + 1 - w) * feat_dim, ctx.rows.begin() + (i + 1) * feat_dim);
    wdb.push_back(ctx.row_db[i]);
  }
  if (wdb.empty()) throw std::runtime_error("transitions: no clip has " + std::to_string(w) + " evenly spaced frames");
  ctx.rows = std::move(wrows);
  ctx.row_db = std::move(wdb);
  ctx.dim = w * feat_dim;
}

}  // namespace

TransitionContext::TransitionContext(const data::PoseDatabase& database, const std::string& dir, TransitionConfig cfg)
    : db(database), data_dir(dir), config(cfg), clips(dir, character, database.manifest) {
  character = dm::read_character(dm::character_path((fs::path(data_dir) / "deepmimic").string()));
  map = data::make_joint_map(character.skeleton(), "deepmimic", character.source);
  const auto& m = db.manifest;
  if (m.contains("options")) {
    const auto& o = m["options"];
    features.position_weight = o.value("position_weight", 1.0);
    features.velocity_weight = o.value("velocity_weight", 0.0);
  }
  db_rate = m.value("rate_hz", 30.0);
  dim = static_cast<int>(db.dim());
  if (dim != data::feature_dim(features))
    throw std::runtime_error("transitions: database " + db.path + " has dim " + std::to_string(dim) +
                             ", its options give " + std::to_string(data::feature_dim(features)));
  keep_playable_rows(*this);
  feat_dim = dim;
  make_windows(*this);
}

std::pair<int, int> TransitionContext::row_source(std::int64_t row) const {
  const std::int64_t r = row_db.at(static_cast<std::size_t>(row));
  const int clip = db.frames(r, 0);
  return {clip, clips.frame_of(clip_paths[static_cast<std::size_t>(clip)], db.frames(r, 1))};
}

std::vector<int> TransitionContext::row_clips() const {
  std::vector<int> out;
  out.reserve(row_db.size());
  for (std::int64_t r : row_db) out.push_back(db.frames(r, 0));
  return out;
}

std::vector<double> TransitionContext::row_times_s() const {
  std::vector<double> out;
  out.reserve(row_db.size());
  const auto& sources = db.manifest.at("sources");
  for (std::int64_t r : row_db) {
    const int clip = db.frames(r, 0);
    const auto& src = sources[static_cast<std::size_t>(clip)];
    if (src.contains("retargeted")) out.push_back(db.frames(r, 1) / src.at("rate_hz").get<double>());
    else out.push_back(db.frames(r, 1) * player(clip_paths[clip]).clip().frame_time);
  }
  return out;
}

double TransitionContext::body_mass() const {
  double m = 0;
  for (const auto& b : character.bodies) m += b.mass;
  return m;
}

CanonPose canonical_of(const TransitionContext& ctx, const Ragdoll& r) { return canonical(r.joint_pose(), ctx.map); }

std::vector<float> features_of(const TransitionContext& ctx, const Ragdoll& r) {
  const data::WorldPose pose = r.joint_pose();
  const CanonPose now = canonical(pose, ctx.map);
  std::vector<float> out(static_cast<std::size_t>(ctx.feat_dim));
  if (ctx.features.velocities()) {
    // Previous positions one database frame ago, from the rigid-body point velocities.
    const std::vector<Vector3d> v = r.joint_velocities();
    data::WorldPose prev = pose;
    const double dt = 1.0 / ctx.db_rate;
    for (std::size_t j = 0; j < prev.position.size(); ++j) prev.position[j] -= v[j] * dt;
    const CanonPose before = canonical(prev, ctx.map);
    data::pose_features(now.data(), before.data(), dt, ctx.features, out.data());
  } else {
    data::pose_features(now.data(), nullptr, 0.0, ctx.features, out.data());
  }
  return out;
}

std::vector<float> window_query(const TransitionContext& ctx, const std::vector<float>& stream) {
  const int w = ctx.config.window, feat_dim = ctx.feat_dim;
  const int have = static_cast<int>(stream.size()) / feat_dim;
  std::vector<float> q;
  q.reserve(static_cast<std::size_t>(w) * feat_dim);
  for (int k = have - w; k < have; ++k) {
    const int row = std::max(0, k);
    q.insert(q.end(), stream.begin() + row * feat_dim, stream.begin() + (row + 1) * feat_dim);
  }
  return q;
}

Vector3d clip_root_velocity(const TransitionContext& ctx, const ClipPlayer& player, int frame) {
  const data::Clip& clip = player.clip();
  const int f = std::clamp(frame, 0, clip.frames - 1);
  const int a = std::max(0, f - 1), b = std::min(clip.frames - 1, f + 1);
  const data::WorldPose before = data::forward_kinematics(clip, a), after = data::forward_kinematics(clip, b);
  const Vector3d v = (after.position[0] - before.position[0]) / ((b - a) * clip.frame_time);
  const CanonPose at = canonical(data::forward_kinematics(clip, f), ctx.map);
  return data::align_frame(at.data()).rotation * v;
}

Vector3d ragdoll_root_velocity(const TransitionContext& ctx, const Ragdoll& r) {
  return data::align_frame(canonical_of(ctx, r).data()).rotation * r.joint_velocities()[0];
}

namespace {
double squared_row_distance(const TransitionContext& ctx, const std::vector<float>& q, std::size_t r) {
  const float* p = ctx.rows.data() + r * static_cast<std::size_t>(ctx.dim);
  double s = 0;
  for (int c = 0; c < ctx.dim; ++c) {
    const double d = static_cast<double>(p[c]) - q[c];
    s += d * d;
  }
  return s;
}
}  // namespace

double exact_best(const TransitionContext& ctx, const std::vector<float>& q) {
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t r = 0; r < ctx.row_db.size(); ++r) best = std::min(best, squared_row_distance(ctx, q, r));
  return std::sqrt(best);
}

double row_distance(const TransitionContext& ctx, const std::vector<float>& q, std::int64_t row) {
  if (row < 0 || static_cast<std::size_t>(row) >= ctx.row_db.size()) return NAN;
  return std::sqrt(squared_row_distance(ctx, q, static_cast<std::size_t>(row)));
}

}  // namespace posebench::pipeline
