// KvStore on a real RocksDB in a temp dir.
#include "deltamap/storage/kv_store.h"

#include <gtest/gtest.h>

#include <fstream>
#include <string>
#include <vector>

#include "../../testing/status_macros.h"
#include "../../testing/temp_dir.h"

namespace deltamap::storage {
namespace {

using deltamap::testing::TempDir;

std::unique_ptr<KvStore> OpenAt(const std::string& path) {
  StoreOptions o;
  o.path = path;
  auto s = KvStore::Open(o);
  EXPECT_TRUE(s.ok()) << s.status().ToString();
  return s.ok() ? std::move(s).value() : nullptr;
}

std::vector<std::string> Keys(const KvStore& kv, Cf cf, std::string_view begin, std::string_view end) {
  std::vector<std::string> out;
  EXPECT_OK(kv.Scan(cf, begin, end, [&](std::string_view k, std::string_view) {
    out.emplace_back(k);
    return true;
  }));
  return out;
}

TEST(KvStoreTest, BatchSpansColumnFamiliesAndSurvivesReopen) {
  TempDir d;
  {
    auto kv = OpenAt(d.path());
    ASSERT_TRUE(kv);
    KvStore::Batch b;
    b.Put(Cf::kMeta, "m", "meta-value");
    b.Put(Cf::kVectors, "v", "vector-value");
    b.Put(Cf::kBlobs, "b", std::string(10000, 'x'));  // above the blob threshold
    EXPECT_EQ(b.Count(), 3u);
    EXPECT_GE(b.ApproximateBytes(), 10000u);
    ASSERT_OK(kv->Write(b, /*sync=*/true));
    ASSERT_OK(kv->Close());
    ASSERT_OK(kv->Close());  // closing twice is harmless
  }
  auto kv = OpenAt(d.path());
  ASSERT_TRUE(kv);
  auto m = kv->Get(Cf::kMeta, "m");
  ASSERT_OK(m.status());
  ASSERT_TRUE(m->has_value());
  EXPECT_EQ(**m, "meta-value");
  auto blob = kv->Get(Cf::kBlobs, "b");
  ASSERT_TRUE(blob.ok() && blob->has_value());
  EXPECT_EQ((*blob)->size(), 10000u);
  // Keys live in their own column family only.
  auto wrong = kv->Get(Cf::kVectors, "m");
  ASSERT_OK(wrong.status());
  EXPECT_FALSE(wrong->has_value());
}

TEST(KvStoreTest, ScanVisitsARangeInByteOrderAndStopsWhenAsked) {
  TempDir d;
  auto kv = OpenAt(d.path());
  KvStore::Batch b;
  for (const char* k : {"a3", "a1", "b0", "a2", "a\xff"}) b.Put(Cf::kMeta, k, "v");
  ASSERT_OK(kv->Write(b, false));
  EXPECT_EQ(Keys(*kv, Cf::kMeta, "a", "b"), (std::vector<std::string>{"a1", "a2", "a3", "a\xff"}));
  EXPECT_EQ(Keys(*kv, Cf::kMeta, "", ""), (std::vector<std::string>{"a1", "a2", "a3", "a\xff", "b0"}));
  int seen = 0;
  ASSERT_OK(kv->Scan(Cf::kMeta, "", "", [&](std::string_view, std::string_view) { return ++seen < 2; }));
  EXPECT_EQ(seen, 2);
}

TEST(KvStoreTest, DeleteAndDeleteRange) {
  TempDir d;
  auto kv = OpenAt(d.path());
  KvStore::Batch b;
  for (const char* k : {"k1", "k2", "k3", "k4"}) b.Put(Cf::kStaging, k, "v");
  ASSERT_OK(kv->WriteNoWal(b));
  KvStore::Batch del;
  del.Delete(Cf::kStaging, "k1");
  del.DeleteRange(Cf::kStaging, "k2", "k4");  // [k2, k4)
  ASSERT_OK(kv->Write(del, false));
  EXPECT_EQ(Keys(*kv, Cf::kStaging, "", ""), (std::vector<std::string>{"k4"}));
}

TEST(KvStoreTest, GetIntoReusesTheBufferAndReportsMissingKeys) {
  TempDir d;
  auto kv = OpenAt(d.path());
  KvStore::Batch b;
  b.Put(Cf::kStaging, "chunk", std::string(4096, 'c'));
  ASSERT_OK(kv->Write(b, false));
  std::string buf;
  auto found = kv->GetInto(Cf::kStaging, "chunk", &buf);
  ASSERT_OK(found.status());
  EXPECT_TRUE(*found);
  EXPECT_EQ(buf, std::string(4096, 'c'));
  auto missing = kv->GetInto(Cf::kStaging, "nope", &buf);
  ASSERT_OK(missing.status());
  EXPECT_FALSE(*missing);
}

TEST(KvStoreTest, UnsyncedWritesSurviveAFlushAndReopen) {
  TempDir d;
  {
    auto kv = OpenAt(d.path());
    KvStore::Batch b;
    b.Put(Cf::kVectors, "v1", "x");
    b.Put(Cf::kMeta, "m1", "y");
    ASSERT_OK(kv->WriteNoWal(b));
    ASSERT_OK(kv->Flush());
  }
  auto kv = OpenAt(d.path());
  EXPECT_EQ(Keys(*kv, Cf::kVectors, "", "").size(), 1u);
  EXPECT_EQ(Keys(*kv, Cf::kMeta, "", "").size(), 1u);
}

TEST(KvStoreTest, ASecondOpenIsUnavailableNamingTheLock) {
  TempDir d;
  auto first = OpenAt(d.path());
  ASSERT_TRUE(first);
  StoreOptions o;
  o.path = d.path();
  auto second = KvStore::Open(o);
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.status().code(), StatusCode::kUnavailable) << second.status().ToString();
  EXPECT_NE(second.status().message().find("LOCK"), std::string::npos) << second.status().message();
  EXPECT_NE(second.status().message().find("another deltamapd"), std::string::npos) << second.status().message();
  ASSERT_OK(first->Close());
  EXPECT_TRUE(KvStore::Open(o).ok()) << "the lock is released by Close";
}

TEST(KvStoreTest, APathThatIsAFileIsAnErrorButNotTheLockError) {
  TempDir d;
  const std::string file = d.path("plain-file");
  std::ofstream(file) << "not a database";
  StoreOptions o;
  o.path = file;
  auto s = KvStore::Open(o);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().code(), StatusCode::kUnavailable) << s.status().ToString();
  EXPECT_EQ(s.status().message().find("another deltamapd"), std::string::npos);
}

TEST(KvStoreTest, CheckpointOpensAsAConsistentCopy) {
  TempDir d;
  auto kv = OpenAt(d.path());
  KvStore::Batch b;
  b.Put(Cf::kMeta, "before", "1");
  ASSERT_OK(kv->Write(b, true));
  ASSERT_OK(kv->Checkpoint(d.path("copy")));
  KvStore::Batch after;
  after.Put(Cf::kMeta, "after", "2");
  ASSERT_OK(kv->Write(after, true));
  auto copy = OpenAt(d.path("copy"));
  ASSERT_TRUE(copy);
  EXPECT_EQ(Keys(*copy, Cf::kMeta, "", ""), (std::vector<std::string>{"before"}));
  EXPECT_FALSE(kv->Checkpoint(d.path("copy")).ok()) << "a checkpoint never overwrites a directory";
}

}  // namespace
}  // namespace deltamap::storage
