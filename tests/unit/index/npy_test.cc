#include "deltamap/index/npy.h"

#include <gtest/gtest.h>

#include <cstring>

#include "../../testing/test_util.h"

namespace deltamap::index {
namespace {

// Builds a .npy by hand (format 1.0) with an arbitrary header dict and payload.
std::string Npy(const std::string& dict, const std::string& payload, int major = 1) {
  std::string h = dict;
  const size_t prefix = major == 1 ? 10 : 12;
  while ((prefix + h.size() + 1) % 64) h.push_back(' ');
  h.push_back('\n');
  std::string out("\x93NUMPY", 6);
  out.push_back(static_cast<char>(major));
  out.push_back(0);
  if (major == 1) {
    out.push_back(static_cast<char>(h.size() & 0xFF));
    out.push_back(static_cast<char>(h.size() >> 8));
  } else {
    for (int i = 0; i < 4; ++i) out.push_back(static_cast<char>((h.size() >> (8 * i)) & 0xFF));
  }
  return out + h + payload;
}

template <typename T>
std::string Bytes(const std::vector<T>& v) {
  return std::string(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
}

TEST(NpyTest, Float32RoundTripMatchesNumpyLayout) {
  Matrix m = deltamap::testing::Gaussian(3, 4, 1);
  const std::string b = EncodeNpy(m);
  EXPECT_EQ(b.size(), 176u);  // numpy: (3,4) <f4 is 128 header bytes + 48 data
  EXPECT_EQ(b.substr(0, 8), std::string("\x93NUMPY\x01\x00", 8));
  auto back = ParseNpyMatrix(b);
  ASSERT_OK(back.status());
  EXPECT_EQ(back->rows(), 3u);
  EXPECT_EQ(back->dim(), 4u);
  EXPECT_EQ(back->storage(), m.storage());
}

TEST(NpyTest, AcceptsU8F8F2AndVersion2) {
  auto u8 = ParseNpyMatrix(
      Npy("{'descr': '|u1', 'fortran_order': False, 'shape': (2, 3), }", std::string("\x01\x02\x03\xff\x00\x07", 6)));
  ASSERT_OK(u8.status());
  EXPECT_EQ(u8->at(1, 0), 255.0f);
  EXPECT_EQ(u8->at(1, 2), 7.0f);
  auto f8 =
      ParseNpyMatrix(Npy("{'shape': (1, 2), 'fortran_order': False, 'descr': '<f8'}", Bytes<double>({0.5, -2.25})));
  ASSERT_OK(f8.status());  // key order does not matter
  EXPECT_EQ(f8->at(0, 1), -2.25f);
  // half: 1.0 = 0x3C00, -2.0 = 0xC000, 0.5 = 0x3800
  auto f2 = ParseNpyMatrix(
      Npy("{'descr': '<f2', 'fortran_order': False, 'shape': (3, 1), }", Bytes<uint16_t>({0x3C00, 0xC000, 0x3800})));
  ASSERT_OK(f2.status());
  EXPECT_EQ(f2->at(0, 0), 1.0f);
  EXPECT_EQ(f2->at(1, 0), -2.0f);
  EXPECT_EQ(f2->at(2, 0), 0.5f);
  auto v2 = ParseNpyMatrix(Npy("{'descr': '<f4', 'fortran_order': False, 'shape': (1, 1), }", Bytes<float>({3.0f}), 2));
  ASSERT_OK(v2.status());
  EXPECT_EQ(v2->at(0, 0), 3.0f);
}

TEST(NpyTest, DoublesKeepPrecision) {
  const std::vector<double> v = {63.123456789, 10.987654321, 1e6 + 0.125, -3.0};
  uint64_t rows = 0;
  auto back = ParseNpyDoubles(EncodeNpyDoubles(v, 2, 2), 2, &rows);
  ASSERT_OK(back.status());
  EXPECT_EQ(rows, 2u);
  EXPECT_EQ(*back, v);
}

struct BadCase {
  const char* name;
  std::string bytes;
  const char* message;
};

TEST(NpyTest, MalformedInputsGiveClearErrors) {
  const std::string ok_dict = "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 2), }";
  const std::string payload = Bytes<float>({1, 2, 3, 4});
  std::string huge_header = Npy(ok_dict, payload);
  huge_header[8] = '\xff';
  huge_header[9] = '\xff';  // claims 65535 header bytes
  const std::vector<BadCase> cases = {
      {"empty", "", "empty body"},
      {"bad magic", "PK\x03\x04 not numpy at all", "bad magic"},
      {"oversized header", huge_header, "exceeds the limit"},
      {"object dtype", Npy("{'descr': '|O', 'fortran_order': False, 'shape': (2, 2), }", payload), "object dtype"},
      {"fortran order", Npy("{'descr': '<f4', 'fortran_order': True, 'shape': (2, 2), }", payload), "fortran_order"},
      {"rank 1", Npy("{'descr': '<f4', 'fortran_order': False, 'shape': (4,), }", payload), "wrong rank"},
      {"rank 3", Npy("{'descr': '<f4', 'fortran_order': False, 'shape': (1, 2, 2), }", payload), "wrong rank"},
      {"truncated data", Npy(ok_dict, payload.substr(0, 12)), "truncated data"},
      {"trailing data", Npy(ok_dict, payload + "xx"), "trailing data"},
      {"unsupported dtype", Npy("{'descr': '<i8', 'fortran_order': False, 'shape': (2, 2), }", payload),
       "not supported"},
      {"truncated header", Npy(ok_dict, payload).substr(0, 40), "truncated header"},
  };
  for (const auto& c : cases) {
    auto r = ParseNpyMatrix(c.bytes);
    ASSERT_FALSE(r.ok()) << c.name;
    EXPECT_NE(r.status().message().find(c.message), std::string::npos)
        << c.name << ": got '" << r.status().message() << "'";
  }
}

// Found by fuzz_npy: a (0, 64) float32 array copied zero bytes from a null
// buffer (undefined behaviour; UBSan stops here without the fix).
TEST(NpyTest, AnEmptyArrayParsesWithoutTouchingMemory) {
  for (const char* descr : {"<f4", "|u1", "<f8"}) {
    auto r =
        ParseNpyMatrix(Npy(std::string("{'descr': '") + descr + "', 'fortran_order': False, 'shape': (0, 64), }", ""));
    ASSERT_TRUE(r.ok()) << descr << ": " << r.status().ToString();
    EXPECT_EQ(r->rows(), 0u);
    EXPECT_EQ(r->dim(), 64u);
  }
}

TEST(NpyTest, DimensionExpectationIsEnforced) {
  NpyLimits lim;
  lim.expect_dim = 3;
  auto r = ParseNpyMatrix(EncodeNpy(Matrix(2, 4)), lim);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("expected 3 columns, got 4"), std::string::npos);
}

}  // namespace
}  // namespace deltamap::index
