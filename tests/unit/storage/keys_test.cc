// The key layout: every example printed in docs/storage_format.md is what
// storage/keys.h builds, byte for byte, and every key parses back.
#include "deltamap/storage/keys.h"

#include <gtest/gtest.h>

#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <string>

namespace deltamap::storage {
namespace {

std::string Hex(std::string_view s) {
  static const char* d = "0123456789abcdef";
  std::string out;
  for (unsigned char c : s) {
    out.push_back(d[c >> 4]);
    out.push_back(d[c & 15]);
  }
  return out;
}

BlobKind KindOf(const std::string& s) {
  if (s == "P") return BlobKind::kPca;
  if (s == "I") return BlobKind::kIndex;
  if (s == "X") return BlobKind::kPositions;
  if (s == "F") return BlobKind::kFrameIds;
  ADD_FAILURE() << "unknown blob kind " << s;
  return BlobKind::kPca;
}

// "Name(a, b, c)" -> the key it names, built by keys.h.
std::string Build(const std::string& call) {
  const size_t open = call.find('('), close = call.rfind(')');
  const std::string name = call.substr(0, open);
  std::vector<std::string> args;
  std::stringstream in(call.substr(open + 1, close - open - 1));
  for (std::string a; std::getline(in, a, ',');) {
    a.erase(0, a.find_first_not_of(' '));
    if (!a.empty() && a.front() == '"') a = a.substr(1, a.size() - 2);
    args.push_back(a);
  }
  auto u32 = [&](size_t i) { return static_cast<uint32_t>(std::stoul(args.at(i))); };
  auto u64 = [&](size_t i) { return static_cast<uint64_t>(std::stoull(args.at(i))); };
  if (name == "MapRecord") return keys::MapRecord(args.at(0));
  if (name == "Counter") return keys::Counter(args.at(0));
  if (name == "Manifest") return keys::Manifest(u32(0), args.at(1), u64(2));
  if (name == "Vector") return keys::Vector(u32(0), u32(1), u64(2));
  if (name == "Blob") return keys::Blob(u32(0), KindOf(args.at(1)), u32(2));
  ADD_FAILURE() << "unknown key builder in the doc: " << name;
  return "";
}

TEST(KeysTest, TheDocumentedExamplesAreWhatTheCodecBuilds) {
  std::ifstream doc(DELTAMAP_STORAGE_FORMAT);
  ASSERT_TRUE(doc) << "cannot read " << DELTAMAP_STORAGE_FORMAT;
  std::string line;
  while (std::getline(doc, line) && line != "<!-- key-examples -->") {
  }
  ASSERT_TRUE(std::getline(doc, line) && line == "```text") << "no key-examples block in storage_format.md";
  int checked = 0;
  while (std::getline(doc, line) && line != "```") {
    const size_t split = line.find(")") + 1;
    std::string hex = line.substr(split);
    hex.erase(std::remove(hex.begin(), hex.end(), ' '), hex.end());
    EXPECT_EQ(Hex(Build(line.substr(0, split))), hex) << line;
    ++checked;
  }
  EXPECT_GE(checked, 8);  // 8 since format 2 dropped the staging chunk key
}

TEST(KeysTest, KeysParseBack) {
  const auto m = keys::ParseManifest(keys::Manifest(7, "winter-2", 123456789012ull));
  ASSERT_TRUE(m);
  EXPECT_EQ(m->map, 7u);
  EXPECT_EQ(m->traverse, "winter-2");
  EXPECT_EQ(m->offset, 123456789012ull);
  EXPECT_FALSE(keys::ParseManifest(keys::Manifest(7, "t", 1) + "x"));
  EXPECT_FALSE(keys::ParseManifest(keys::MapRecord("t")));
  const auto v = keys::ParseVector(keys::Vector(9, 4, 1ull << 40));
  ASSERT_TRUE(v);
  EXPECT_EQ(v->map, 9u);
  EXPECT_EQ(v->traverse, 4u);
  EXPECT_EQ(v->row, 1ull << 40);
  EXPECT_FALSE(keys::ParseVector("short"));
  EXPECT_EQ(keys::ParseMapRecord(keys::MapRecord("summer")).value_or(""), "summer");
  EXPECT_FALSE(keys::ParseMapRecord(keys::Counter("x")));
}

TEST(KeysTest, RangesHoldExactlyTheirKeys) {
  const std::string rec = keys::MapRecord("zz");
  EXPECT_TRUE(rec >= keys::MapRecordBegin() && rec < keys::MapRecordEnd());
  EXPECT_FALSE(keys::Counter("zz") >= keys::MapRecordBegin() && keys::Counter("zz") < keys::MapRecordEnd());
  const std::string man = keys::Manifest(1, "t", 5);
  EXPECT_TRUE(man >= keys::ManifestBegin() && man < keys::ManifestEnd());
  const std::string p = keys::VectorsOfTraverse(1, 2);
  EXPECT_TRUE(keys::Vector(1, 2, UINT64_MAX) < keys::PrefixEnd(p));
  EXPECT_FALSE(keys::Vector(1, 3, 0) < keys::PrefixEnd(p));
  // Rows iterate in numeric order.
  EXPECT_LT(keys::Vector(1, 2, 255), keys::Vector(1, 2, 256));
  EXPECT_EQ(keys::PrefixEnd(std::string("a\xff\xff")), "b");
  EXPECT_EQ(keys::PrefixEnd(std::string("\xff")), "");
}

TEST(KeysTest, BigEndianRoundTrips) {
  std::string s;
  AppendBe32(&s, 0x01020304u);
  AppendBe64(&s, 0x05060708090a0b0cull);
  EXPECT_EQ(Hex(s), "0102030405060708090a0b0c");
  EXPECT_EQ(ReadBe32(s.data()), 0x01020304u);
  EXPECT_EQ(ReadBe64(s.data() + 4), 0x05060708090a0b0cull);
}

}  // namespace
}  // namespace deltamap::storage
