// The caps the readers enforce on untrusted input, in one place (docs/limits.md lists them with the
// messages a file that breaks them gets). A header number is checked against these and against what
// the rest of the file can hold BEFORE anything is reserved, so a corrupt or hostile header is a
// DataError naming the file, never a std::bad_alloc, a wrapped size or a float-to-int cast out of range.
// They are far above any real mocap clip: they exist to turn nonsense into a clear error.
#pragma once

#include <cstdint>

namespace posebench::data::limits {

// ---- clips (BVH and DeepMimic) ----
/// Frames per clip, as read and after resampling (a day of capture at 120 Hz is ~10.4 M).
inline constexpr std::int64_t kMaxFrames = 10'000'000;
/// Seconds per frame: 10 kHz .. 0.1 Hz. Outside this a file's frame time is a unit error or garbage.
inline constexpr double kMinFrameTime = 1e-4;
inline constexpr double kMaxFrameTime = 10.0;

// ---- BVH hierarchy ----
inline constexpr int kMaxHierarchyDepth = 256;  ///< ROOT/JOINT/End Site nesting
inline constexpr int kMaxJoints = 1024;         ///< joints including End Sites
inline constexpr int kMaxChannelsPerJoint = 6;  ///< 3 position + 3 rotation

// ---- .npy ----
/// Each dimension of a shape; also keeps rows and cols inside the int32 ids the indexes use.
inline constexpr std::int64_t kMaxNpyDim = 2147483647;

// ---- hand-written inputs (json_input.h) ----
/// Bytes of a joint map (a few hundred in practice) and of a benchmark config (a few kilobytes).
inline constexpr std::uint64_t kMaxJointMapBytes = 1ull << 20;
inline constexpr std::uint64_t kMaxConfigBytes = 16ull << 20;
/// The smallest scale a build accepts (a joint map's units_m, --position-weight): below it the
/// features round to zero in float32 and every row looks the same.
inline constexpr double kMinScale = 1e-6;
/// Rows of a generated query set (--heldout-queries, --perturbed-queries): each stores 100 true
/// neighbours (12 bytes each) besides its pose.
inline constexpr std::int64_t kMaxQuerySetRows = 1'000'000;

// ---- HDF5 import (posebench data import) ----
/// Bytes of one dataset held in memory (train, test, neighbors or distances, as converted): far above
/// the largest ann-benchmarks file; a shape past it is a corrupt or hostile header, not a dataset.
inline constexpr std::uint64_t kMaxImportBytes = 64ull << 30;
/// How far a filtered (compressed) dataset may expand past the bytes it stores: deflate cannot expand
/// more than about 1032:1, so a larger claim is a header that the stored data cannot fill.
inline constexpr std::uint64_t kMaxFilterExpansion = 1100;

}  // namespace posebench::data::limits
