// Rotation retargeting onto the DeepMimic humanoid: any motion the joint maps turn into the 16 canonical joint
// positions (a PoseTrack from any BVH family, or a user's own through --joint-map) becomes a clip in the
// character's own layout (deepmimic.h: the 15 file joints plus the virtual head), which playback, settling,
// blending and the pose features read like a DeepMimic motion.
//
// Per frame, parents first, from the source's canonical world positions:
//   root       the rotation that best aligns (Kabsch, unit directions) the character's rest root->chest and
//              root->hip directions with the source's;
//   chest      the same over chest->neck and chest->shoulder (the source's spine and collars collapse into
//              the character's one chest joint);
//   neck       the swing from the rest neck->head direction (the head sphere's centre) to the source's;
//   hips, shoulders and knees, elbows: the upper segment's direction exactly, the limb's plane from its two
//              segments (the hinge axis, oriented so the joint bends its own way; near a straight limb the
//              parent's lateral axis takes over smoothly), and the hinge angle projected onto that axis;
//   ankles     the foot level with the ground, heading along the shin (the canonical joints have no toes);
//   wrists     fixed, as in the character.
// Every spherical joint is clamped to the character's limits (intrinsic x-y-z angles, as the ragdoll's
// motors read them) and every hinge to its range; the child joints are then solved from the clamped frame.
// Root: the source's root scaled by the ratio of leg lengths (character's hip-knee-ankle over the
// source's), so strides keep their proportion to the legs, then moved vertically so that the ankles'
// low point (5th percentile over the clip) sits at the character's standing ankle height.
// Units: metres, radians, seconds; y up. Threads: pure functions.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "datasets_tools/deepmimic.h"
#include "datasets_tools/pose_track.h"

namespace posebench::data {

/// A joint turning faster than this (rad/s) between two frames counts as a pop (RetargetStats::frames_popping).
constexpr double kPopRadPerS = 15.0;

struct RetargetStats {
  int frames = 0;
  int frames_clamped = 0;      ///< frames where some joint's clamp exceeded 0.1 rad
  double max_clamp_rad = 0.0;  ///< largest clamp (angle between the solved and the clamped rotation)
  std::string worst_joint;     ///< the joint of that largest clamp
  std::map<std::string, int> clamped_by_joint;  ///< frames where that joint's clamp exceeded 0.1 rad
  double scale = 1.0;          ///< character leg length / source leg length
  /// Frames (after the first) where some non-root joint's local rotation turns faster than kPopRadPerS from
  /// the frame before, and the fastest such turn (rad/s): pops the retargeting may add.
  int frames_popping = 0;
  double max_turn_rad_per_s = 0.0;
};

struct Retargeted {
  Clip clip;  ///< family "deepmimic", character.skeleton(), the track's rate
  RetargetStats stats;
};

/// Retargets `track` (at least 2 frames; throws DataError otherwise or when the character lacks a
/// humanoid3d joint) onto `character`. `source` names the clip in the result and in messages.
Retargeted retarget_to_character(const PoseTrack& track, const deepmimic::Character& character,
                                 const std::string& source);

/// The canonical pose track of a retargeted clip at its own rate (the character's joints through the
/// deepmimic joint map).
PoseTrack retargeted_track(const Retargeted& result);
/// `track` retargeted onto `character`, as canonical positions: what a ragdoll database holds for a source
/// clip (and what its streams re-read). Each frame keeps the track's source_frame.
PoseTrack retarget_track(const PoseTrack& track, const deepmimic::Character& character, const std::string& source);

/// How close a retargeted clip stays to its source (the retarget report's figures), per joint and frame (root
/// excluded), both root-aligned (features.h): the retargeted clip's canonical positions against the source
/// rebuilt with the character's bone lengths along the source's own bone directions, root outwards (its
/// root scaled as the retargeter scales it; a segment under 1 cm, two canonical joints on one point, takes
/// the retargeted clip's direction, having none of its own), grounded by the retargeter's own rule so that a
/// source whose floor is not at y = 0 is not counted against the pose. Where two skeletons place a joint
/// differently (one's chest is mid-spine, another's at the neck) the difference counts: it is what this
/// character cannot reproduce. Per clip also the mean horizontal ankle slip per frame while an ankle is
/// below 0.12 m, of each.
struct RetargetAccuracy {
  std::vector<double> errors_m;   ///< per frame and non-root joint, metres
  double source_slip_m = 0.0;     ///< per frame, source
  double retarget_slip_m = 0.0;   ///< per frame, retargeted
  int slip_frames_source = 0, slip_frames_retarget = 0;  ///< frames counted in each mean
};
RetargetAccuracy retarget_accuracy(const PoseTrack& source, const Retargeted& result);

}  // namespace posebench::data
