// npy round trips (the three dtypes) and every malformed-file class, each naming the file.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "datasets_tools/npy.h"

using namespace posebench::data;
namespace fs = std::filesystem;

namespace {
std::string tmp(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("posebench_test_npy_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  return (dir / name).string();
}
void write_raw(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary) << bytes;
}
std::string npy_bytes(const std::string& dict, const std::string& data) {
  std::string h = "\x93NUMPY";
  h += '\x01';
  h += '\x00';
  h += static_cast<char>(dict.size() & 0xff);
  h += static_cast<char>(dict.size() >> 8);
  return h + dict + data;
}
template <class F>
std::string error_of(F&& f) {
  try { f(); } catch (const DataError& e) { return e.what(); }
  return "(no error)";
}
}  // namespace

TEST(Npy, RoundTripFloat32) {
  Array2D<float> a(3, 4);
  for (int i = 0; i < 12; ++i) a.data[i] = 0.5f * i - 2.f;
  const auto p = tmp("f.npy");
  write_npy(p, a);
  const auto b = read_npy<float>(p);
  EXPECT_EQ(b.rows, 3);
  EXPECT_EQ(b.cols, 4);
  EXPECT_EQ(b.data, a.data);
  // numpy pads the header so the data starts at a multiple of 64 bytes.
  EXPECT_EQ(read_npy_header(p).data_offset % 64, 0u);
}

TEST(Npy, RoundTripInt32AndInt64) {
  Array2D<std::int32_t> a(2, 2);
  a.data = {1, -2, 2147483647, -7};
  Array2D<std::int64_t> b(1, 3);
  b.data = {-1, 1LL << 40, 5};
  write_npy(tmp("i4.npy"), a);
  write_npy(tmp("i8.npy"), b);
  EXPECT_EQ(read_npy<std::int32_t>(tmp("i4.npy")).data, a.data);
  EXPECT_EQ(read_npy<std::int64_t>(tmp("i8.npy")).data, b.data);
}

TEST(Npy, EmptyArrayRoundTrips) {
  Array2D<float> a(0, 48);
  write_npy(tmp("empty.npy"), a);
  const auto b = read_npy<float>(tmp("empty.npy"));
  EXPECT_EQ(b.rows, 0);
  EXPECT_EQ(b.cols, 48);
}

TEST(Npy, OneDimensionalReadsAsColumn) {
  const std::string data(12, '\0');
  write_raw(tmp("1d.npy"), npy_bytes("{'descr': '<i4', 'fortran_order': False, 'shape': (3,), }\n", data));
  const auto a = read_npy<std::int32_t>(tmp("1d.npy"));
  EXPECT_EQ(a.rows, 3);
  EXPECT_EQ(a.cols, 1);
}

TEST(Npy, OneDimensionalWriteIsNumpysLayout) {
  write_npy_1d<std::int64_t>(tmp("starts.npy"), {0, 7, 14});
  std::ifstream f(tmp("starts.npy"), std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  // numpy's own header for np.array([0, 7, 14], dtype='<i8'): magic, version 1.0, 118 header bytes.
  ASSERT_EQ(bytes.size(), 128u + 24u);
  EXPECT_EQ(bytes.substr(0, 8), std::string("\x93NUMPY\x01\x00", 8));
  EXPECT_EQ(bytes.substr(10, 64).find("{'descr': '<i8', 'fortran_order': False, 'shape': (3,), }"), 0u);
  EXPECT_EQ(bytes[127], '\n');
  const auto a = read_npy<std::int64_t>(tmp("starts.npy"));
  ASSERT_EQ(a.rows, 3);
  EXPECT_EQ(a.cols, 1);
  EXPECT_EQ(a.data, (std::vector<std::int64_t>{0, 7, 14}));
}

TEST(Npy, WrongDtypeNamesBothAndTheFile) {
  Array2D<float> a(2, 2);
  write_npy(tmp("dtype.npy"), a);
  const std::string e = error_of([&] { read_npy<std::int64_t>(tmp("dtype.npy")); });
  EXPECT_NE(e.find("dtype.npy"), std::string::npos) << e;
  EXPECT_NE(e.find("<f4"), std::string::npos) << e;
  EXPECT_NE(e.find("<i8"), std::string::npos) << e;
}

TEST(Npy, FortranOrderIsRejected) {
  write_raw(tmp("fortran.npy"),
            npy_bytes("{'descr': '<f4', 'fortran_order': True, 'shape': (2, 2), }\n", std::string(16, '\0')));
  EXPECT_NE(error_of([&] { read_npy<float>(tmp("fortran.npy")); }).find("Fortran"), std::string::npos);
}

TEST(Npy, TruncatedDataIsRejected) {
  write_raw(tmp("short.npy"),
            npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 2), }\n", std::string(15, '\0')));
  const std::string e = error_of([&] { read_npy<float>(tmp("short.npy")); });
  EXPECT_NE(e.find("truncated"), std::string::npos) << e;
  EXPECT_NE(e.find("short.npy"), std::string::npos) << e;
}

TEST(Npy, TrailingBytesAreRejected) {
  write_raw(tmp("long.npy"),
            npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (1, 1), }\n", std::string(8, '\0')));
  EXPECT_NE(error_of([&] { read_npy<float>(tmp("long.npy")); }).find("trailing"), std::string::npos);
}

TEST(Npy, MalformedHeadersAreRejected) {
  write_raw(tmp("magic.npy"), "NOTNUMPYATALL");
  EXPECT_NE(error_of([&] { read_npy<float>(tmp("magic.npy")); }).find("magic"), std::string::npos);
  write_raw(tmp("tiny.npy"), "\x93NU");
  EXPECT_NE(error_of([&] { read_npy<float>(tmp("tiny.npy")); }).find("truncated"), std::string::npos);
  // header length beyond the end of the file
  std::string h = npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (1, 1), }\n", "");
  h[8] = '\xff';
  write_raw(tmp("hlen.npy"), h);
  EXPECT_NE(error_of([&] { read_npy<float>(tmp("hlen.npy")); }).find("truncated .npy header"), std::string::npos);
  write_raw(tmp("dict.npy"), npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (1, x), }\n", "    "));
  EXPECT_NE(error_of([&] { read_npy<float>(tmp("dict.npy")); }).find("malformed"), std::string::npos);
  write_raw(tmp("nokey.npy"), npy_bytes("{'descr': '<f4', 'shape': (1, 1), }\n", "    "));
  EXPECT_NE(error_of([&] { read_npy<float>(tmp("nokey.npy")); }).find("fortran_order"), std::string::npos);
  write_raw(tmp("3d.npy"), npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (1, 1, 1), }\n", "    "));
  EXPECT_NE(error_of([&] { read_npy<float>(tmp("3d.npy")); }).find("3 dimensions"), std::string::npos);
}

// A corrupt header must not wrap rows*cols*itemsize: (32768, 562949953421313) * 4 bytes wraps to 2^17
// and used to be "accepted" with 128 KB of data, then segfaulted in the reader's copy.
TEST(NpyLimits, WrappingShapeIsRejectedBeforeAllocating) {
  write_raw(tmp("wrap.npy"), npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (32768, 562949953421313), }\n",
                                       std::string(128 * 1024, '\0')));
  const std::string e = error_of([&] { read_npy<float>(tmp("wrap.npy")); });
  EXPECT_NE(e.find("wrap.npy: shape (32768, 562949953421313): dimension 562949953421313 exceeds the limit of 2147483647"),
            std::string::npos) << e;
}

TEST(NpyLimits, ZeroByteDataClaimingHugeShapeIsRejected) {
  // 2^32 x 2^32 x 4 bytes is 2^66: wraps to 0 and matched an empty data segment.
  write_raw(tmp("zero.npy"), npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (4294967296, 4294967296), }\n", ""));
  const std::string e = error_of([&] { read_npy<float>(tmp("zero.npy")); });
  EXPECT_NE(e.find("zero.npy: shape (4294967296, 4294967296): dimension 4294967296 exceeds the limit"), std::string::npos) << e;
}

TEST(NpyLimits, ProductOverflowWithinTheDimensionCapIsRejected) {
  // Each dimension is within the cap, but (2^31-1)^2 * 8 bytes does not fit in 64 bits.
  write_raw(tmp("ovf.npy"), npy_bytes("{'descr': '<i8', 'fortran_order': False, 'shape': (2147483647, 2147483647), }\n",
                                      std::string(64, '\0')));
  const std::string e = error_of([&] { read_npy<std::int64_t>(tmp("ovf.npy")); });
  EXPECT_NE(e.find("ovf.npy: shape (2147483647, 2147483647) of '<i8' needs more than 2^64 bytes; the file has 64 bytes "
                   "of data (corrupt header)"), std::string::npos) << e;
}

TEST(NpyLimits, HugeShapeWithoutOverflowIsComparedWithTheFileSize) {
  // (2^31-1)^2 * 4 fits in 64 bits: it must be refused by the size check, not allocated.
  write_raw(tmp("big.npy"), npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (2147483647, 2147483647), }\n",
                                      std::string(16, '\0')));
  const std::string e = error_of([&] { read_npy<float>(tmp("big.npy")); });
  EXPECT_NE(e.find("big.npy: data is 16 bytes, the shape (2147483647, 2147483647) needs 18446744056529682436 (truncated)"),
            std::string::npos) << e;
  // 1-D: the same check on (n,).
  write_raw(tmp("big1d.npy"), npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (1000000000,), }\n", "    "));
  const std::string e1 = error_of([&] { read_npy<float>(tmp("big1d.npy")); });
  EXPECT_NE(e1.find("big1d.npy: data is 4 bytes, the shape (1000000000, 1) needs 4000000000 (truncated)"),
            std::string::npos) << e1;
}

TEST(NpyLimits, OverlongDimensionTextIsRejected) {
  write_raw(tmp("digits.npy"), npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (1234567890123456789, 1), }\n", ""));
  const std::string e = error_of([&] { read_npy<float>(tmp("digits.npy")); });
  EXPECT_NE(e.find("digits.npy: malformed .npy header: dimension too large"), std::string::npos) << e;
}

TEST(Npy, MissingFileNamesIt) {
  const std::string e = error_of([&] { read_npy<float>("/nonexistent/x.npy"); });
  EXPECT_NE(e.find("/nonexistent/x.npy"), std::string::npos) << e;
}

namespace {
struct ScratchCleanup {
  ~ScratchCleanup() {
    std::error_code ec;
    fs::remove_all(fs::temp_directory_path() / ("posebench_test_npy_" + std::to_string(::getpid())), ec);
  }
} scratch_cleanup;
}  // namespace
