#include "datasets_tools/npy.h"

#include "datasets_tools/durable.h"

#include <cctype>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>
#include <string_view>

#include "datasets_tools/limits.h"

namespace posebench::data {
namespace {

template <class T> constexpr const char* descr_of();
template <> constexpr const char* descr_of<float>() { return "<f4"; }
template <> constexpr const char* descr_of<std::int32_t>() { return "<i4"; }
template <> constexpr const char* descr_of<std::int64_t>() { return "<i8"; }

[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw DataError(path + ": " + what);
}

// The header is a Python dict literal; numpy writes it as
//   {'descr': '<f4', 'fortran_order': False, 'shape': (3, 48), }
// We parse the three keys in any order, with either quote style, tolerating whitespace.
struct HeaderParser {
  std::string_view s;
  std::size_t i = 0;
  const std::string& path;

  void ws() { while (i < s.size() && std::isspace(static_cast<unsigned char>(s[i]))) ++i; }
  bool eat(char c) { ws(); if (i < s.size() && s[i] == c) { ++i; return true; } return false; }
  void expect(char c) {
    if (!eat(c)) fail(path, std::string("malformed .npy header: expected '") + c + "' at offset " +
                                std::to_string(i) + " in \"" + std::string(s) + "\"");
  }
  std::string str() {
    ws();
    if (i >= s.size() || (s[i] != '\'' && s[i] != '"'))
      fail(path, "malformed .npy header: expected a string at offset " + std::to_string(i));
    const char q = s[i++];
    const std::size_t start = i;
    while (i < s.size() && s[i] != q) ++i;
    if (i >= s.size()) fail(path, "malformed .npy header: unterminated string");
    return std::string(s.substr(start, i++ - start));
  }
  std::string word() {
    ws();
    const std::size_t start = i;
    while (i < s.size() && std::isalnum(static_cast<unsigned char>(s[i]))) ++i;
    return std::string(s.substr(start, i - start));
  }
  std::int64_t integer() {
    ws();
    const std::size_t start = i;
    while (i < s.size() && std::isdigit(static_cast<unsigned char>(s[i]))) ++i;
    if (start == i) fail(path, "malformed .npy header: expected a dimension at offset " + std::to_string(i));
    if (i - start > 15) fail(path, "malformed .npy header: dimension too large");
    return std::stoll(std::string(s.substr(start, i - start)));
  }
};

NpyHeader parse_header(std::istream& in, const std::string& path, std::uint64_t file_size) {
  char magic[8];
  if (!in.read(magic, 8)) fail(path, "truncated .npy file: shorter than the 8-byte magic");
  if (std::memcmp(magic, "\x93NUMPY", 6) != 0) fail(path, "not a .npy file (bad magic string)");
  const int major = static_cast<unsigned char>(magic[6]);
  std::uint32_t header_len = 0;
  std::size_t prefix = 0;
  if (major == 1) {
    unsigned char b[2];
    if (!in.read(reinterpret_cast<char*>(b), 2)) fail(path, "truncated .npy header length");
    header_len = b[0] | (b[1] << 8);
    prefix = 10;
  } else if (major == 2 || major == 3) {
    unsigned char b[4];
    if (!in.read(reinterpret_cast<char*>(b), 4)) fail(path, "truncated .npy header length");
    header_len = b[0] | (b[1] << 8) | (b[2] << 16) | (static_cast<std::uint32_t>(b[3]) << 24);
    prefix = 12;
  } else {
    fail(path, "unsupported .npy format version " + std::to_string(major));
  }
  if (prefix + header_len > file_size)
    fail(path, "truncated .npy header: header says " + std::to_string(header_len) + " bytes, file has " +
                   std::to_string(file_size - prefix));
  std::string text(header_len, '\0');
  if (!in.read(text.data(), header_len)) fail(path, "truncated .npy header");

  NpyHeader h;
  h.data_offset = prefix + header_len;
  HeaderParser p{text, 0, path};
  p.expect('{');
  bool have_descr = false, have_order = false, have_shape = false;
  while (!p.eat('}')) {
    const std::string key = p.str();
    p.expect(':');
    if (key == "descr") {
      h.descr = p.str();
      have_descr = true;
    } else if (key == "fortran_order") {
      const std::string w = p.word();
      if (w != "True" && w != "False") fail(path, "malformed .npy header: fortran_order is '" + w + "'");
      h.fortran_order = (w == "True");
      have_order = true;
    } else if (key == "shape") {
      p.expect('(');
      while (!p.eat(')')) {
        h.shape.push_back(p.integer());
        if (!p.eat(',')) { p.expect(')'); break; }
      }
      have_shape = true;
    } else {
      fail(path, "malformed .npy header: unexpected key '" + key + "'");
    }
    if (!p.eat(',')) { p.expect('}'); break; }
  }
  if (!have_descr || !have_order || !have_shape)
    fail(path, "malformed .npy header: needs 'descr', 'fortran_order' and 'shape'");
  return h;
}

std::uint64_t file_size_of(std::ifstream& in) {
  in.seekg(0, std::ios::end);
  const auto size = static_cast<std::uint64_t>(in.tellg());
  in.seekg(0, std::ios::beg);
  return size;
}

}  // namespace

NpyHeader read_npy_header(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(path, "cannot open .npy file");
  return parse_header(in, path, file_size_of(in));
}

template <class T>
Array2D<T> read_npy(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(path, "cannot open .npy file");
  const std::uint64_t size = file_size_of(in);
  const NpyHeader h = parse_header(in, path, size);
  if (h.descr != descr_of<T>())
    fail(path, "dtype is '" + h.descr + "', expected '" + descr_of<T>() + "'");
  if (h.fortran_order) fail(path, "Fortran-order array; expected C order (numpy.ascontiguousarray before saving)");
  if (h.shape.empty() || h.shape.size() > 2)
    fail(path, "array has " + std::to_string(h.shape.size()) + " dimensions, expected 1 or 2");
  Array2D<T> a;
  a.rows = h.shape[0];
  a.cols = h.shape.size() == 2 ? h.shape[1] : 1;
  const std::string shape = "(" + std::to_string(a.rows) + ", " + std::to_string(a.cols) + ")";
  for (const std::int64_t dim : {a.rows, a.cols})
    if (dim > limits::kMaxNpyDim)
      fail(path, "shape " + shape + ": dimension " + std::to_string(dim) + " exceeds the limit of " +
                     std::to_string(limits::kMaxNpyDim));
  // Every product is checked: a wrapped byte count could otherwise match a short file and the
  // allocation below would be far smaller (or larger) than what is read into it.
  const std::uint64_t data_bytes = size - h.data_offset;  // parse_header checked data_offset <= size
  std::uint64_t count = 0, bytes = 0;
  if (__builtin_mul_overflow(static_cast<std::uint64_t>(a.rows), static_cast<std::uint64_t>(a.cols), &count) ||
      __builtin_mul_overflow(count, sizeof(T), &bytes))
    fail(path, "shape " + shape + " of '" + h.descr + "' needs more than 2^64 bytes; the file has " +
                   std::to_string(data_bytes) + " bytes of data (corrupt header)");
  if (bytes != data_bytes)
    fail(path, "data is " + std::to_string(data_bytes) + " bytes, the shape " + shape + " needs " +
                   std::to_string(bytes) + (bytes > data_bytes ? " (truncated)" : " (trailing bytes)"));
  a.data.resize(static_cast<std::size_t>(count));
  if (bytes && !in.read(reinterpret_cast<char*>(a.data.data()), static_cast<std::streamsize>(bytes)))
    fail(path, "truncated .npy data");
  return a;
}

namespace {
// The header (shape text such as "(3, 4)" or "(3,)") and the bytes, through the durable writer:
// temporary + fsync + rename, so a full disk or a kill never leaves a truncated .npy under its real name
// (and the fault hooks count it).
void write_npy_bytes(const std::string& path, const char* descr, const std::string& shape, const void* data,
                     std::uint64_t bytes) {
  std::string dict = std::string("{'descr': '") + descr + "', 'fortran_order': False, 'shape': " + shape + ", }";
  // Pad with spaces so the data starts on a 64-byte boundary, newline-terminated (numpy's convention).
  const std::size_t unpadded = 10 + dict.size() + 1;
  dict.append((64 - unpadded % 64) % 64, ' ');
  dict.push_back('\n');
  const char head[10] = {'\x93', 'N', 'U', 'M', 'P', 'Y', 1, 0, static_cast<char>(dict.size() & 0xff),
                         static_cast<char>(dict.size() >> 8)};
  write_file_atomic(path, {std::string_view(head, 10), dict,
                           std::string_view(static_cast<const char*>(data), static_cast<std::size_t>(bytes))});
}
}  // namespace

template <class T>
void write_npy(const std::string& path, const T* data, std::int64_t rows, std::int64_t cols) {
  if (rows < 0 || cols < 0) fail(path, "negative shape");
  std::uint64_t n = 0;
  if (__builtin_mul_overflow(static_cast<std::uint64_t>(rows), static_cast<std::uint64_t>(cols), &n) ||
      __builtin_mul_overflow(n, static_cast<std::uint64_t>(sizeof(T)), &n))
    fail(path, "shape (" + std::to_string(rows) + ", " + std::to_string(cols) + ") overflows");
  write_npy_bytes(path, descr_of<T>(), "(" + std::to_string(rows) + ", " + std::to_string(cols) + ")", data, n);
}

template <class T>
void write_npy_1d(const std::string& path, const std::vector<T>& v) {
  write_npy_bytes(path, descr_of<T>(), "(" + std::to_string(v.size()) + ",)", v.data(), v.size() * sizeof(T));
}

template Array2D<float> read_npy<float>(const std::string&);
template Array2D<std::int32_t> read_npy<std::int32_t>(const std::string&);
template Array2D<std::int64_t> read_npy<std::int64_t>(const std::string&);
template void write_npy<float>(const std::string&, const float*, std::int64_t, std::int64_t);
template void write_npy<std::int32_t>(const std::string&, const std::int32_t*, std::int64_t, std::int64_t);
template void write_npy<std::int64_t>(const std::string&, const std::int64_t*, std::int64_t, std::int64_t);
template void write_npy_1d<std::int64_t>(const std::string&, const std::vector<std::int64_t>&);

}  // namespace posebench::data
