// Saved indexes: the file Index::save writes and Index::load reads (docs/library.md, "Saved indexes").
// A built index is saved once (offline) and loaded at run time over the same base, which the file does
// NOT contain: only the base's shape and a checksum of its bytes, so loading over another base is an
// error instead of wrong answers.
//
// Layout (little-endian, format version kSavedIndexVersion):
//   "PBINDEX\n"              8 bytes magic
//   u32 version, u32 0x01020304 (byte-order check)
//   u64 length + bytes       the index's canonical spec (Index::spec(), build parameters only)
//   i64 rows, i64 cols       the base's shape
//   u64 base checksum        checksum64 of the base's rows * cols floats
//   u64 payload length, u64 payload checksum
//   u64 header checksum      checksum64 of the header from the version to the payload checksum, so the
//                            spec (whose query-time defaults, e.g. lsh's rerank, change answers), the
//                            shape and the lengths are covered as well as the payload
//   payload                  the method's state (Index::save_state), read back by load_state
// Errors: every problem (missing or unreadable file, a folder, bad magic, other version, truncated,
// checksum mismatch, other base, a method that cannot be saved) is a SearchError naming the file and the
// problem. A checksum is no defence against a crafted file, so load_state also checks the structure it
// reads (ids in range, sizes that agree, trees that are trees: check_tree below) before any search
// uses it.
// Threads: a writer or reader is used by one thread; save() only reads the index (const).
#pragma once

#include <cstdint>
#include <cstring>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "search/index.h"

namespace posebench::search {

/// 2: checksum64 gives each of the last (< 32) bytes a place of its own. Version 1 OR-ed them into one word
/// by position mod 8, so a flipped bit there could go unseen. 4: the header checksum (the spec text was
/// covered by nothing). Files of older versions are refused ("saved by an older posebench; save it again").
constexpr std::uint32_t kSavedIndexVersion = 4;

/// The deepest tree a saved index may hold (check_tree). The tree searches recurse once per level, and a
/// build halves a cell's spread along one of at most a few dozen coordinates per level, so real trees
/// stay far below this; a crafted deeper chain would overflow the stack.
constexpr int kMaxSavedTreeDepth = 4096;

/// A fast 64-bit checksum of `bytes` bytes (four interleaved multiply-rotate lanes; ~10 GB/s, not
/// cryptographic: it guards against the wrong or a damaged file, not against an adversary).
std::uint64_t checksum64(const void* data, std::size_t bytes);
/// checksum64 of the base's rows * cols floats.
std::uint64_t base_checksum(MatrixView base);

/// Appends a method's state to the payload. Values are raw bytes (same-machine format).
class IndexWriter {
 public:
  template <typename T>
  void pod(const T& v) {
    static_assert(std::is_trivially_copyable_v<T>);
    append(&v, sizeof v);
  }
  template <typename T>
  void vec(const std::vector<T>& v) {
    static_assert(std::is_trivially_copyable_v<T>);
    pod<std::uint64_t>(v.size());
    append(v.data(), v.size() * sizeof(T));
  }
  void str(const std::string& s) {
    pod<std::uint64_t>(s.size());
    append(s.data(), s.size());
  }
  const std::string& bytes() const { return bytes_; }

 private:
  void append(const void* p, std::size_t n) { bytes_.append(static_cast<const char*>(p), n); }
  std::string bytes_;
};

/// Reads a payload back; every read is bounds-checked and a short or inconsistent payload throws
/// SearchError naming the file, what was being read and the byte offset.
class IndexReader {
 public:
  /// `offset`: where `data` starts in the file (for the byte offsets in messages).
  IndexReader(std::string file, const char* data, std::size_t size, std::size_t offset = 0)
      : file_(std::move(file)), data_(data), size_(size), offset_(offset) {}

  template <typename T>
  T pod(const char* what) {
    static_assert(std::is_trivially_copyable_v<T>);
    T v;
    std::memcpy(&v, take(sizeof v, what), sizeof v);
    return v;
  }
  /// A vector of at most `max_count` elements (a sanity bound against a damaged length field).
  template <typename T>
  std::vector<T> vec(const char* what, std::uint64_t max_count = UINT64_MAX) {
    static_assert(std::is_trivially_copyable_v<T>);
    const auto n = pod<std::uint64_t>(what);
    if (n > max_count || n > (size_ - pos_) / sizeof(T))
      fail(std::string("truncated or corrupt: ") + what + " of " + std::to_string(n) + " elements does not fit the " +
           std::to_string(size_ - pos_) + " bytes left");
    std::vector<T> v(static_cast<std::size_t>(n));
    if (n) std::memcpy(v.data(), take(n * sizeof(T), what), n * sizeof(T));
    return v;
  }
  std::string str(const char* what) {
    const auto n = pod<std::uint64_t>(what);
    if (n > size_ - pos_)
      fail(std::string("truncated or corrupt: ") + what + " of " + std::to_string(n) + " bytes does not fit the " +
           std::to_string(size_ - pos_) + " bytes left");
    return std::string(take(n, what), n);
  }
  /// Throws unless `ok`: a structural check of loaded state (an id out of range, sizes that disagree).
  void check(bool ok, const std::string& problem) const {
    if (!ok) fail(problem);
  }
  /// Throws if bytes are left over.
  void expect_end() const;
  [[noreturn]] void fail(const std::string& problem) const;
  const std::string& file() const { return file_; }
  std::size_t position() const { return pos_; }

 private:
  const char* take(std::size_t n, const char* what);
  std::string file_;
  const char* data_;
  std::size_t size_;
  std::size_t offset_;
  std::size_t pos_ = 0;
};

namespace detail {

/// Checks that nodes 0 .. count - 1 form one tree rooted at node 0, at most kMaxSavedTreeDepth deep:
/// every child's index is greater than its parent's and below count, and every node but the root has
/// exactly one parent. `children(i, add)` calls add(c) for each child c of node i (none for a leaf).
/// Without it a crafted file with a valid checksum overflows the stack (a deep chain) or makes a
/// search revisit shared subtrees exponentially often (a graph). Throws through in.fail naming `method`.
template <class Children>
void check_tree(IndexReader& in, std::int64_t count, const std::string& method, Children&& children) {
  in.check(count > 0, method + ": no nodes");
  std::vector<std::int32_t> depth(static_cast<std::size_t>(count), -1);
  depth[0] = 0;
  for (std::int64_t i = 0; i < count; ++i) {
    in.check(depth[i] >= 0, method + ": node " + std::to_string(i) + " has no parent (not part of the tree)");
    children(i, [&](std::int64_t c) {
      in.check(c > i && c < count, method + ": node " + std::to_string(i) + " has child " + std::to_string(c) +
                                       ", outside (" + std::to_string(i) + ", " + std::to_string(count) + ")");
      in.check(depth[c] < 0, method + ": node " + std::to_string(c) + " has two parents");
      depth[c] = depth[i] + 1;
      in.check(depth[c] <= kMaxSavedTreeDepth, method + ": the tree is deeper than " +
                                                   std::to_string(kMaxSavedTreeDepth) + " levels");
    });
  }
}

/// Checks that leaf slot ranges [first, first + count) lie in [0, slots), do not overlap (each point
/// belongs to one leaf: an overlap would return one id twice) and hold points only: slot_ids[s] >= 0
/// (a padding slot, id -1, inside a leaf would be measured as base row -1). Sorts `ranges`.
void check_leaf_ranges(IndexReader& in, std::vector<std::pair<std::int64_t, std::int64_t>>& ranges,
                       const std::vector<std::int32_t>& slot_ids, const std::string& method);

struct Projection;
struct BlockStore;
/// The shared parts of the tree methods' state (projection.h).
void save_projection(IndexWriter& out, const Projection& p);
Projection load_projection(IndexReader& in, std::int64_t d);
void save_block_store(IndexWriter& out, const BlockStore& s);
/// Checks the shape against p and every id against [-1, n).
BlockStore load_block_store(IndexReader& in, int p, std::int64_t n);
}  // namespace detail

}  // namespace posebench::search
