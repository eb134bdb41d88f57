#include "datasets_tools/bvh.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "datasets_tools/joint_map.h"
#include "datasets_tools/limits.h"

namespace posebench::data {
namespace {

enum class Channel { Xpos, Ypos, Zpos, Xrot, Yrot, Zrot };

struct ParsedJoint {
  std::vector<Channel> channels;
};

std::string fmt_g(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

bool is_space(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v'; }

// Cursor over the text with line numbers. The hierarchy is read token by token; the motion block line by line.
class Reader {
 public:
  Reader(std::string_view text, const std::string& source) : s_(text), source_(source) {}

  [[noreturn]] void fail(const std::string& what, int line = -1) const {
    throw DataError(source_ + ":" + std::to_string(line < 0 ? line_ : line) + ": " + what);
  }
  int line() const { return line_; }
  bool at_end() const { return i_ >= s_.size(); }
  std::size_t remaining() const { return at_end() ? 0 : s_.size() - i_; }

  // Next whitespace-separated token; '{' and '}' are tokens of their own. Empty at EOF.
  std::string_view token() {
    skip_ws();
    if (at_end()) return {};
    const std::size_t start = i_;
    if (s_[i_] == '{' || s_[i_] == '}') return s_.substr(i_++, 1);
    while (i_ < s_.size() && !is_space(s_[i_]) && s_[i_] != '\n' && s_[i_] != '{' && s_[i_] != '}') ++i_;
    return s_.substr(start, i_ - start);
  }
  std::string_view expect_token(const std::string& what) {
    const std::string_view t = token();
    if (t.empty()) fail("truncated hierarchy: end of file where " + what + " was expected");
    return t;
  }
  double number(const char* what) {
    const std::string_view t = expect_token(what);
    return parse_number(t, what);
  }
  double parse_number(std::string_view t, const char* what) const {
    double v = 0.0;
    const char* b = t.data();
    const char* e = b + t.size();
    if (b != e && *b == '+') ++b;
    const auto r = std::from_chars(b, e, v);
    if (r.ec != std::errc() || r.ptr != e) fail(std::string("expected a number for ") + what + ", got '" + std::string(t) + "'");
    if (!std::isfinite(v)) fail(std::string("non-finite value '") + std::string(t) + "' for " + what);
    return v;
  }
  // The rest of the current line (from the cursor), advancing past its newline.
  std::string_view rest_of_line() {
    const std::size_t start = i_;
    while (i_ < s_.size() && s_[i_] != '\n') ++i_;
    std::string_view l = s_.substr(start, i_ - start);
    if (i_ < s_.size()) { ++i_; ++line_; }
    return l;
  }
  // Skips to the start of the next line (after a keyword such as MOTION).
  void next_line() { rest_of_line(); }

 private:
  void skip_ws() {
    while (i_ < s_.size() && (is_space(s_[i_]) || s_[i_] == '\n')) {
      if (s_[i_] == '\n') ++line_;
      ++i_;
    }
  }
  std::string_view s_;
  std::size_t i_ = 0;
  int line_ = 1;
  const std::string& source_;
};

Channel parse_channel(Reader& r, std::string_view t) {
  if (t == "Xposition") return Channel::Xpos;
  if (t == "Yposition") return Channel::Ypos;
  if (t == "Zposition") return Channel::Zpos;
  if (t == "Xrotation") return Channel::Xrot;
  if (t == "Yrotation") return Channel::Yrot;
  if (t == "Zrotation") return Channel::Zrot;
  r.fail("unknown channel name '" + std::string(t) +
         "' (expected Xposition Yposition Zposition Xrotation Yrotation Zrotation)");
}

// Parses the body of a joint after its name: { OFFSET .. CHANNELS .. children } recursively.
void parse_joint(Reader& r, Skeleton& sk, std::vector<ParsedJoint>& pj, const std::string& name, int parent,
                 bool end_site, int depth) {
  if (depth > limits::kMaxHierarchyDepth)
    r.fail("hierarchy nested more than " + std::to_string(limits::kMaxHierarchyDepth) + " levels deep");
  if (sk.size() >= limits::kMaxJoints)
    r.fail("more than " + std::to_string(limits::kMaxJoints) + " joints (End Sites included) in the hierarchy");
  const int index = sk.size();
  sk.joints.push_back(Joint{name, parent, Eigen::Vector3d::Zero(), end_site});
  pj.emplace_back();
  if (r.expect_token("'{'") != "{") r.fail("expected '{' after joint '" + name + "'");
  bool have_offset = false;
  for (;;) {
    const std::string_view t = r.expect_token("'}' closing joint '" + name + "'");
    if (t == "}") break;
    if (t == "OFFSET") {
      Eigen::Vector3d o;
      for (int c = 0; c < 3; ++c) o[c] = r.number("OFFSET");
      sk.joints[index].offset = o;
      have_offset = true;
    } else if (t == "CHANNELS") {
      if (end_site) r.fail("End Site of '" + sk.joints[parent].name + "' has CHANNELS");
      const int line = r.line();
      const double n = r.number("CHANNELS count");
      if (n < 0 || n > limits::kMaxChannelsPerJoint || n != std::floor(n))
        r.fail("CHANNELS count " + std::to_string(n) + " for joint '" + name + "' (expected 0.." +
               std::to_string(limits::kMaxChannelsPerJoint) + ")");
      for (int c = 0; c < static_cast<int>(n); ++c) {
        const std::string_view ct = r.expect_token("a channel name");
        if (r.line() != line) r.fail("CHANNELS of '" + name + "' lists fewer than " + std::to_string(int(n)) + " names", line);
        pj[index].channels.push_back(parse_channel(r, ct));
      }
    } else if (t == "JOINT") {
      if (end_site) r.fail("End Site cannot have child joints");
      const std::string child(r.expect_token("a joint name"));
      parse_joint(r, sk, pj, child, index, false, depth + 1);
    } else if (t == "End") {
      if (r.expect_token("'Site'") != "Site") r.fail("expected 'End Site'");
      parse_joint(r, sk, pj, name + "_end", index, true, depth + 1);
    } else {
      r.fail("unexpected '" + std::string(t) + "' in joint '" + name + "' (expected OFFSET, CHANNELS, JOINT, End Site or '}')");
    }
  }
  if (!have_offset) r.fail("joint '" + name + "' has no OFFSET");
}

// "Frames: 264" / "Frame Time:\t0.0083" -> the text after the colon.
std::string_view after_colon(Reader& r, std::string_view line, const char* key) {
  std::size_t k = 0;
  while (k < line.size() && is_space(line[k])) ++k;
  line.remove_prefix(k);
  const std::string_view kv(key);
  if (line.substr(0, kv.size()) != kv) r.fail(std::string("truncated motion block: expected '") + key + "'", r.line() - 1);
  line.remove_prefix(kv.size());
  while (!line.empty() && (is_space(line.front()))) line.remove_prefix(1);
  while (!line.empty() && (is_space(line.back()))) line.remove_suffix(1);
  return line;
}

// HIERARCHY ... up to and including the MOTION line (one ROOT).
void read_hierarchy(Reader& r, std::string_view text, Skeleton& sk, std::vector<ParsedJoint>& pj) {
  std::size_t k = 0;
  while (k < text.size() && (is_space(text[k]) || text[k] == '\n')) ++k;
  if (k == text.size()) r.fail("empty file", 1);
  if (r.token() != "HIERARCHY") r.fail("not a BVH file: expected 'HIERARCHY'");
  {
    const std::string_view t = r.token();
    if (t != "ROOT") r.fail(t.empty() ? "truncated hierarchy: no ROOT" : "expected 'ROOT', got '" + std::string(t) + "'");
    const std::string name(r.expect_token("the root's name"));
    parse_joint(r, sk, pj, name, -1, false, 0);
  }
  const std::string_view t = r.token();
  if (t.empty()) r.fail("truncated file: hierarchy ends without a MOTION block");
  if (t != "MOTION") r.fail("expected 'MOTION' after the hierarchy, got '" + std::string(t) + "' (only one ROOT is supported)");
  r.next_line();
}

// Channel layout: per joint its first column in a row, and the row width.
struct Columns {
  std::vector<int> first;
  int count = 0;
};

Columns channel_columns(const std::vector<ParsedJoint>& pj) {
  Columns c;
  c.first.resize(pj.size());
  for (std::size_t j = 0; j < pj.size(); ++j) {
    c.first[j] = c.count;
    c.count += static_cast<int>(pj[j].channels.size());
  }
  return c;
}

struct MotionHeader {
  int frames_line = 0;       // line of "Frames:", named in the count warning
  double header_frames = 0;  // a whole number in [0, kMaxFrames]
  double frame_time = 0;     // seconds, in [kMinFrameTime, kMaxFrameTime]
};

// "Frames: N" and "Frame Time: T", each checked where it is read.
MotionHeader read_motion_header(Reader& r) {
  MotionHeader h;
  if (r.at_end()) r.fail("truncated motion block: missing 'Frames:'");
  h.frames_line = r.line();
  const std::string_view fl = after_colon(r, r.rest_of_line(), "Frames:");
  h.header_frames = r.parse_number(fl, "Frames:");
  if (h.header_frames < 0 || h.header_frames != std::floor(h.header_frames)) r.fail("'Frames:' is not a count", h.frames_line);
  // Bounded before it is cast or used to reserve: a double beyond int's range is UB to convert.
  if (h.header_frames > static_cast<double>(limits::kMaxFrames))
    r.fail("'Frames: " + std::string(fl) + "' exceeds the limit of " + std::to_string(limits::kMaxFrames) + " frames",
           h.frames_line);
  if (r.at_end()) r.fail("truncated motion block: missing 'Frame Time:'");
  const int ft_line = r.line();
  const std::string_view ftl = after_colon(r, r.rest_of_line(), "Frame Time:");
  h.frame_time = r.parse_number(ftl, "Frame Time:");
  if (!(h.frame_time > 0.0)) r.fail("frame time " + std::string(ftl) + " is not positive", ft_line);
  // Outside this range the resampler would make a clip of one frame (tiny times) or billions (huge ones).
  if (h.frame_time < limits::kMinFrameTime || h.frame_time > limits::kMaxFrameTime)
    r.fail("frame time " + std::string(ftl) + " s is outside the supported range [" + fmt_g(limits::kMinFrameTime) +
               ", " + fmt_g(limits::kMaxFrameTime) + "] s",
           ft_line);
  return h;
}

struct Rows {
  std::vector<double> values;  // rows × columns, as in the file (degrees, file units)
  int count = 0;
};

// One frame's values appended to `values`; the line must hold exactly `columns` numbers.
void read_row(Reader& r, std::string_view l, int line, int columns, int row, std::vector<double>& values) {
  const char* p = l.data();
  const char* e = p + l.size();
  while (p < e && is_space(*p)) ++p;
  int n = 0;
  while (p < e) {
    double v;
    const char* q = (*p == '+') ? p + 1 : p;
    const auto res = std::from_chars(q, e, v);
    if (res.ec != std::errc() || (res.ptr < e && !is_space(*res.ptr))) {
      const char* end = p;
      while (end < e && !is_space(*end)) ++end;
      r.fail("value " + std::to_string(n + 1) + " of frame " + std::to_string(row) + " is not a number: '" +
                 std::string(p, end) + "'", line);
    }
    if (!std::isfinite(v))
      r.fail("value " + std::to_string(n + 1) + " of frame " + std::to_string(row) + " is not finite (" +
                 std::string(p, res.ptr) + ")", line);
    if (n < columns) values.push_back(v);
    ++n;
    p = res.ptr;
    while (p < e && is_space(*p)) ++p;
  }
  if (n != columns) {
    if (n < columns) values.resize(values.size() - n);
    r.fail("frame " + std::to_string(row) + " has " + std::to_string(n) + " values, the hierarchy has " +
               std::to_string(columns) + " channels", line);
  }
}

// Every non-blank line to the end of the file is a frame row. Numbers are parsed in place with
// from_chars (no streams: this is the hot loop of a build).
Rows read_rows(Reader& r, int columns, double header_frames) {
  // The header count may disagree with the rows (the rows win, with a warning), so it only sizes the
  // reservation, and never beyond what the rest of the file can hold: each value takes at least one
  // character and one separator.
  const std::uint64_t max_rows = columns > 0 ? (r.remaining() + 1) / (2 * static_cast<std::uint64_t>(columns)) : 0;
  const std::uint64_t reserve_rows = std::min<std::uint64_t>(static_cast<std::uint64_t>(header_frames), max_rows);
  Rows rows;
  rows.values.reserve(static_cast<std::size_t>(std::max<std::uint64_t>(reserve_rows, 1) * columns));
  while (!r.at_end()) {
    const int line = r.line();
    const std::string_view l = r.rest_of_line();
    if (std::all_of(l.begin(), l.end(), is_space)) continue;  // blank line (trailing newlines, CRLF)
    if (rows.count >= limits::kMaxFrames)
      r.fail("more than " + std::to_string(limits::kMaxFrames) + " frame rows (the limit per clip)", line);
    read_row(r, l, line, columns, rows.count, rows.values);
    ++rows.count;
  }
  if (rows.count == 0) r.fail("truncated motion block: no frame rows after 'Frame Time:'");
  return rows;
}

// Metres per file unit: the option when given, else the detected family's (an error if none). Scales
// the offsets and records the family.
double apply_units(Clip& clip, const BvhOptions& options, const std::string& source) {
  double scale = options.metres_per_unit;
  const SkeletonFamily* family = try_detect_family(clip.skeleton);
  if (scale <= 0.0) {
    family = &detect_family(clip.skeleton, source);
    scale = family->metres_per_unit;
  }
  if (family) clip.family = family->name;
  for (auto& j : clip.skeleton.joints) j.offset *= scale;
  return scale;
}

// Per frame and joint: rotation channels compose in the order listed; position channels replace the
// OFFSET component they name (already scaled to metres).
void fill_local_transforms(Clip& clip, const std::vector<ParsedJoint>& pj, const Columns& cols, const Rows& rows,
                           double scale) {
  const int nj = clip.skeleton.size();
  clip.frames = rows.count;
  clip.local_rotation.resize(static_cast<std::size_t>(rows.count) * nj);
  clip.local_translation.resize(static_cast<std::size_t>(rows.count) * nj);
  constexpr double kDeg = 3.14159265358979323846 / 180.0;
  for (int f = 0; f < rows.count; ++f) {
    const double* row = rows.values.data() + static_cast<std::size_t>(f) * cols.count;
    for (int j = 0; j < nj; ++j) {
      Eigen::Vector3d t = clip.skeleton.joints[j].offset;
      Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
      const double* v = row + cols.first[j];
      for (std::size_t c = 0; c < pj[j].channels.size(); ++c) {
        switch (pj[j].channels[c]) {
          case Channel::Xpos: t.x() = v[c] * scale; break;
          case Channel::Ypos: t.y() = v[c] * scale; break;
          case Channel::Zpos: t.z() = v[c] * scale; break;
          case Channel::Xrot: q = q * Eigen::Quaterniond(Eigen::AngleAxisd(v[c] * kDeg, Eigen::Vector3d::UnitX())); break;
          case Channel::Yrot: q = q * Eigen::Quaterniond(Eigen::AngleAxisd(v[c] * kDeg, Eigen::Vector3d::UnitY())); break;
          case Channel::Zrot: q = q * Eigen::Quaterniond(Eigen::AngleAxisd(v[c] * kDeg, Eigen::Vector3d::UnitZ())); break;
        }
      }
      const std::size_t k = static_cast<std::size_t>(f) * nj + j;
      clip.local_rotation[k] = q.normalized();
      clip.local_translation[k] = t;
    }
  }
}

}  // namespace

std::string read_file_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw DataError(path + ": cannot open file (missing or unreadable)");
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throw DataError(path + ": read error");
  return std::move(ss).str();
}

Clip read_bvh(const std::string& path, const BvhOptions& options, std::vector<std::string>* warnings) {
  const std::string text = read_file_bytes(path);
  return parse_bvh(text, path, options, warnings);
}

Clip parse_bvh(std::string_view text, const std::string& source, const BvhOptions& options,
               std::vector<std::string>* warnings) {
  // Editors on Windows save UTF-8 with a byte-order mark; it is not part of the first token.
  if (text.starts_with("\xEF\xBB\xBF")) text.remove_prefix(3);
  Reader r(text, source);
  Clip clip;
  clip.source = source;
  std::vector<ParsedJoint> pj;
  read_hierarchy(r, text, clip.skeleton, pj);
  const Columns cols = channel_columns(pj);
  const MotionHeader header = read_motion_header(r);
  clip.frame_time = header.frame_time;
  const Rows rows = read_rows(r, cols.count, header.header_frames);
  if (rows.count != static_cast<int>(header.header_frames) && warnings)
    warnings->push_back(source + ":" + std::to_string(header.frames_line) + ": header says " +
                        std::to_string(static_cast<long long>(header.header_frames)) + " frames, the file has " +
                        std::to_string(rows.count) + " rows; using the rows");
  const double scale = apply_units(clip, options, source);
  fill_local_transforms(clip, pj, cols, rows, scale);
  return clip;
}

}  // namespace posebench::data
