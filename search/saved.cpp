// Index::save / Index::load and the file format of search/saved.h.
#include "search/saved.h"

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <unistd.h>

#include "search/common.h"
#include "search/projection.h"
#include "search/registry.h"

namespace posebench::search {
namespace {

constexpr char kMagic[8] = {'P', 'B', 'I', 'N', 'D', 'E', 'X', '\n'};
constexpr std::uint32_t kByteOrder = 0x01020304u;

constexpr std::uint64_t kMul = 0x9E3779B97F4A7C15ull;

inline std::uint64_t mix(std::uint64_t h, std::uint64_t w) {
  h ^= w * 0xC2B2AE3D27D4EB4Full;
  h = (h << 31) | (h >> 33);
  return h * kMul;
}

}  // namespace

std::uint64_t checksum64(const void* data, std::size_t bytes) {
  const auto* p = static_cast<const unsigned char*>(data);
  std::uint64_t h[4] = {kMul, kMul ^ 1, kMul ^ 2, kMul ^ 3};
  std::size_t i = 0;
  for (; i + 32 <= bytes; i += 32)
    for (int l = 0; l < 4; ++l) {
      std::uint64_t w;
      std::memcpy(&w, p + i + 8 * l, 8);
      h[l] = mix(h[l], w);
    }
  // The last bytes (< 32): whole words into the lanes, then the < 8 bytes left as one zero-padded word,
  // so every byte has a place of its own (the length below tells the padding from zeros).
  for (int l = 0; i + 8 <= bytes; i += 8, ++l) {
    std::uint64_t w;
    std::memcpy(&w, p + i, 8);
    h[l] = mix(h[l], w);
  }
  std::uint64_t tail = 0;
  for (std::size_t j = 0; i + j < bytes; ++j) tail |= std::uint64_t(p[i + j]) << (8 * j);
  std::uint64_t out = mix(mix(mix(mix(h[0], h[1]), h[2]), h[3]), tail);
  return mix(out, bytes);
}

std::uint64_t base_checksum(MatrixView base) {
  return checksum64(base.data, static_cast<std::size_t>(base.rows * base.cols) * sizeof(float));
}

const char* IndexReader::take(std::size_t n, const char* what) {
  if (n > size_ - pos_)
    fail(std::string("truncated while reading ") + what + " (needs " + std::to_string(n) + " bytes, " +
         std::to_string(size_ - pos_) + " left)");
  const char* p = data_ + pos_;
  pos_ += n;
  return p;
}

void IndexReader::expect_end() const {
  if (pos_ != size_) fail(std::to_string(size_ - pos_) + " unexpected bytes after the index state");
}

void IndexReader::fail(const std::string& problem) const {
  throw SearchError("saved index '" + file_ + "': " + problem + " (at byte " + std::to_string(offset_ + pos_) + ")");
}

MatrixView Index::saved_base() const { return {}; }

void Index::save_state(IndexWriter&) const {
  throw SearchError("index '" + spec() + "' cannot be saved (its method has no save/load)");
}

void Index::load_state(IndexReader& in, MatrixView) {
  in.fail("index '" + spec() + "' cannot be loaded (its method has no save/load)");
}

void Index::save(const std::string& path) const {
  if (size() <= 0) throw SearchError("cannot save index '" + spec() + "' to '" + path + "': it is not built");
  const MatrixView base = saved_base();
  if (base.data == nullptr)
    throw SearchError("cannot save index '" + spec() + "' to '" + path + "': its method has no save/load");
  IndexWriter payload;
  save_state(payload);
  IndexWriter head;
  const std::string s = spec();
  head.pod(kSavedIndexVersion);
  head.pod(kByteOrder);
  head.str(s);
  head.pod<std::int64_t>(size());
  head.pod<std::int64_t>(dim());
  head.pod<std::uint64_t>(base_checksum(base));
  head.pod<std::uint64_t>(payload.bytes().size());
  head.pod<std::uint64_t>(checksum64(payload.bytes().data(), payload.bytes().size()));
  head.pod<std::uint64_t>(checksum64(head.bytes().data(), head.bytes().size()));

  const std::string tmp = path + ".tmp-" + std::to_string(::getpid());
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw SearchError("cannot write saved index '" + path + "': " + std::strerror(errno));
    out.write(kMagic, sizeof kMagic);
    out.write(head.bytes().data(), static_cast<std::streamsize>(head.bytes().size()));
    out.write(payload.bytes().data(), static_cast<std::streamsize>(payload.bytes().size()));
    out.flush();
    if (!out) {
      const int err = errno;
      std::filesystem::remove(tmp);
      throw SearchError("cannot write saved index '" + path + "': " + std::strerror(err));
    }
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::filesystem::remove(tmp);
    throw SearchError("cannot write saved index '" + path + "': " + ec.message());
  }
}

std::unique_ptr<Index> Index::load(const std::string& path, MatrixView base) {
  {
    std::error_code ec;
    const auto st = std::filesystem::status(path, ec);
    if (std::filesystem::is_directory(st))
      throw SearchError("saved index '" + path + "': is a folder, not a saved index file");
    if (std::filesystem::exists(st) && !std::filesystem::is_regular_file(st))
      throw SearchError("saved index '" + path + "': not a regular file (a device, pipe or socket)");
  }
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) throw SearchError("saved index '" + path + "': cannot open: " + std::strerror(errno));
  const std::streamoff file_size = in.tellg();
  if (file_size < 0) throw SearchError("saved index '" + path + "': cannot read its size");
  std::string bytes(static_cast<std::size_t>(file_size), '\0');
  in.seekg(0);
  if (!in.read(bytes.data(), file_size)) throw SearchError("saved index '" + path + "': read error");
  if (bytes.size() < sizeof kMagic || std::memcmp(bytes.data(), kMagic, sizeof kMagic) != 0)
    throw SearchError("saved index '" + path + "': not a posebench index file (no PBINDEX header)");
  IndexReader head(path, bytes.data() + sizeof kMagic, bytes.size() - sizeof kMagic, sizeof kMagic);
  const auto version = head.pod<std::uint32_t>("format version");
  if (version < kSavedIndexVersion)
    throw SearchError("saved index '" + path + "': saved by an older posebench (format version " +
                      std::to_string(version) + ", this build reads version " + std::to_string(kSavedIndexVersion) +
                      "); save it again");
  if (version != kSavedIndexVersion)
    throw SearchError("saved index '" + path + "': format version " + std::to_string(version) +
                      ", this build reads version " + std::to_string(kSavedIndexVersion) +
                      " (saved by a newer posebench, or not an index file)");
  if (head.pod<std::uint32_t>("byte order") != kByteOrder)
    throw SearchError("saved index '" + path + "': written on a machine of the other byte order");
  const std::string spec = head.str("spec");
  const auto rows = head.pod<std::int64_t>("base rows");
  const auto cols = head.pod<std::int64_t>("base columns");
  const auto base_sum = head.pod<std::uint64_t>("base checksum");
  const auto payload_size = head.pod<std::uint64_t>("payload length");
  const auto payload_sum = head.pod<std::uint64_t>("payload checksum");
  const std::size_t header_bytes = head.position();
  if (head.pod<std::uint64_t>("header checksum") != checksum64(bytes.data() + sizeof kMagic, header_bytes))
    throw SearchError("saved index '" + path + "': corrupt: the header's checksum does not match (its spec, " +
                      "base shape or lengths are damaged)");
  // The payload follows the header.
  const std::size_t consumed = sizeof kMagic + head.position();
  const std::size_t have = bytes.size() - consumed;
  if (have < payload_size)
    throw SearchError("saved index '" + path + "': truncated: the header announces " + std::to_string(payload_size) +
                      " bytes of index state, the file holds " + std::to_string(have));
  if (have > payload_size)
    throw SearchError("saved index '" + path + "': " + std::to_string(have - payload_size) +
                      " unexpected bytes after the index state");
  const char* payload = bytes.data() + consumed;
  if (checksum64(payload, payload_size) != payload_sum)
    throw SearchError("saved index '" + path + "': corrupt: the index state's checksum does not match");
  if (base.rows != rows || base.cols != cols)
    throw SearchError("saved index '" + path + "' (" + spec + ") was built over a " + std::to_string(rows) + " x " +
                      std::to_string(cols) + " base, loaded over a " + std::to_string(base.rows) + " x " +
                      std::to_string(base.cols) + " one");
  if (base.data == nullptr) throw SearchError("saved index '" + path + "': base data pointer is null");
  if (base_checksum(base) != base_sum)
    throw SearchError("saved index '" + path + "' (" + spec + ") was built over a different base: same shape " +
                      std::to_string(rows) + " x " + std::to_string(cols) + ", other values (checksum mismatch)");
  std::unique_ptr<Index> index;
  try {
    index = make_index(spec);
  } catch (const SearchError& e) {
    throw SearchError("saved index '" + path + "': spec '" + spec + "': " + e.what());
  }
  IndexReader state(path, payload, payload_size, consumed);
  index->load_state(state, base);
  state.expect_end();
  return index;
}

namespace detail {

void save_projection(IndexWriter& out, const Projection& p) {
  out.pod(p.d);
  out.pod(p.p);
  out.vec(p.mean);
  out.vec(p.axes);
  out.vec(p.variance);
}

Projection load_projection(IndexReader& in, std::int64_t d) {
  Projection p;
  p.d = in.pod<std::int64_t>("projection dimension");
  p.p = in.pod<int>("projection coordinates");
  in.check(p.d == d && p.p >= 1 && p.p <= d, "projection shape " + std::to_string(p.p) + " x " +
                                                  std::to_string(p.d) + " does not fit a base of d = " +
                                                  std::to_string(d));
  p.mean = in.vec<float>("projection mean");
  p.axes = in.vec<float>("projection axes");
  p.variance = in.vec<double>("projection variances");
  // The axes fill p rows, or p - 1 when the last coordinate is the residual norm (projection.h).
  in.check(p.mean.size() == std::size_t(d) &&
               (p.axes.size() == std::size_t(p.p * d) || (p.p >= 2 && p.axes.size() == std::size_t((p.p - 1) * d))) &&
               p.variance.size() == std::size_t(d),
           "projection arrays of the wrong size");
  return p;
}

void check_leaf_ranges(IndexReader& in, std::vector<std::pair<std::int64_t, std::int64_t>>& ranges,
                       const std::vector<std::int32_t>& slot_ids, const std::string& method) {
  const auto slots = static_cast<std::int64_t>(slot_ids.size());
  std::sort(ranges.begin(), ranges.end());
  std::int64_t end = 0;
  for (const auto& [first, count] : ranges) {
    in.check(first >= end && count >= 0 && count <= slots - first,
             method + ": leaf slots [" + std::to_string(first) + ", " + std::to_string(first + count) +
                 ") overlap another leaf or run past the " + std::to_string(slots) + " slots");
    for (std::int64_t s = first; s < first + count; ++s)
      in.check(slot_ids[s] >= 0, method + ": leaf slot " + std::to_string(s) + " holds no point (padding)");
    end = first + count;
  }
}

void save_block_store(IndexWriter& out, const BlockStore& s) {
  out.pod(s.p);
  out.pod(s.slots);
  out.vec(s.values);
  out.vec(s.ids);
}

BlockStore load_block_store(IndexReader& in, int p, std::int64_t n) {
  BlockStore s;
  s.p = in.pod<int>("block store coordinates");
  s.slots = in.pod<std::int64_t>("block store slots");
  s.values = in.vec<float>("block store values");
  s.ids = in.vec<std::int32_t>("block store ids");
  const std::int64_t blocks = (s.slots + kLanes - 1) / kLanes;
  in.check(s.p == p && s.slots >= 0 && std::int64_t(s.ids.size()) == blocks * kLanes &&
               std::int64_t(s.values.size()) == blocks * kLanes * p,
           "block store of the wrong shape");
  std::vector<bool> seen(static_cast<std::size_t>(std::max<std::int64_t>(n, 0)), false);
  for (std::int32_t id : s.ids) {
    in.check(id >= -1 && id < n, "block store id " + std::to_string(id) + " out of range");
    if (id < 0) continue;
    in.check(!seen[id], "block store id " + std::to_string(id) + " stored twice (it would be answered twice)");
    seen[id] = true;
  }
  return s;
}

}  // namespace detail

}  // namespace posebench::search
