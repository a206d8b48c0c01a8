// Stored vectors are written in records of whole rows (traverse_build.h,
// VectorRecordRows); stores written one row per record load unchanged, and a
// record that does not tile its traverse fails only its map.
#include <gtest/gtest.h>

#include <cstring>

#include "deltamap/api/map_store.h"
#include "deltamap/storage/keys.h"
#include "deltamap/storage/kv_store.h"
#include "store_test_util.h"
#include "traverse_build.h"

namespace deltamap::api {
namespace {

using storage::Cf;
using storage::KvStore;
namespace keys = storage::keys;
using testing::OpenStore;
using testing::Pair;
using testing::SmallConfig;
using testing::TempDir;
using testing::Upload;

std::unique_ptr<KvStore> OpenMapDb(const std::string& root, uint32_t id) {
  storage::StoreOptions so;
  so.path = testing::MapDbPath(root, id);
  auto kv = KvStore::Open(so);
  EXPECT_TRUE(kv.ok()) << kv.status().ToString();
  return kv.ok() ? std::move(kv).value() : nullptr;
}

// (first row, rows) of every vector record of the map, in key order.
std::vector<std::pair<uint64_t, uint64_t>> Records(const KvStore& kv, uint32_t id, size_t k) {
  std::vector<std::pair<uint64_t, uint64_t>> out;
  const std::string p = keys::VectorsOfMap(id);
  EXPECT_TRUE(kv.Scan(Cf::kVectors, p, keys::PrefixEnd(p), [&](std::string_view key, std::string_view v) {
                  out.emplace_back(keys::ParseVector(key)->row, v.size() / (k * 4));
                  return true;
                }).ok());
  return out;
}

struct Built {
  uint32_t id = 0;
  size_t k = 0;
  index::Matrix vectors;  // as the index held them
};

Built BuildMap(const std::string& dir, size_t frames) {
  auto s = OpenStore(dir);
  EXPECT_OK(s->CreateMap("m", SmallConfig(32), nullptr));
  EXPECT_OK(Upload(*s, "m", "ref", Pair(frames, 32, 5).reference, 1000));
  auto snap = s->Snapshot("m");
  return {snap->id, snap->stored_dim, index::Matrix::FromView(snap->index->vectors())};
}

void ExpectSameVectors(MapStore& s, const index::Matrix& want) {
  auto snap = s.Snapshot("m");
  ASSERT_TRUE(snap);
  const index::MatrixView got = snap->index->vectors();
  ASSERT_EQ(got.rows(), want.rows());
  ASSERT_EQ(got.dim(), want.dim());
  EXPECT_EQ(std::memcmp(got.data(), want.data(), want.rows() * want.dim() * 4), 0);
}

TEST(VectorRecordsTest, ATraverseIsStoredInBlocksOfWholeRowsAndLoadsBitForBit) {
  TempDir d;
  const Built b = BuildMap(d.path(), 9000);
  ASSERT_EQ(b.k, 16u);
  const uint64_t block = VectorRecordRows(b.k);
  ASSERT_EQ(block, 4096u);
  const uint64_t rows = b.vectors.rows();
  ASSERT_EQ(rows, 9000u - 7u);  // L = 8
  {
    auto kv = OpenMapDb(d.path(), b.id);
    const std::vector<std::pair<uint64_t, uint64_t>> want = {{0, block}, {block, block}, {2 * block, rows - 2 * block}};
    EXPECT_EQ(Records(*kv, b.id, b.k), want);
  }
  std::vector<std::string> events;
  auto s = OpenStore(d.path(), &events);
  ExpectSameVectors(*s, b.vectors);
  EXPECT_TRUE(events.empty()) << events[0];  // the index blob matched: no rebuild
}

TEST(VectorRecordsTest, AStoreWrittenOneRowPerRecordLoadsUnchanged) {
  TempDir d;
  const Built b = BuildMap(d.path(), 3000);
  {
    auto kv = OpenMapDb(d.path(), b.id);
    KvStore::Batch batch;
    const std::string p = keys::VectorsOfMap(b.id);
    batch.DeleteRange(Cf::kVectors, p, keys::PrefixEnd(p));
    for (uint64_t r = 0; r < b.vectors.rows(); ++r) {
      batch.Put(Cf::kVectors, keys::Vector(b.id, 0, r),
                std::string(reinterpret_cast<const char*>(b.vectors.row(r)), b.k * 4));
    }
    ASSERT_OK(kv->Write(batch, true));
    ASSERT_EQ(Records(*kv, b.id, b.k).size(), b.vectors.rows());
  }
  std::vector<std::string> events;
  auto s = OpenStore(d.path(), &events);
  ExpectSameVectors(*s, b.vectors);
  EXPECT_TRUE(events.empty()) << events[0];
}

// Each damage makes the map failed with a message naming the record.
TEST(VectorRecordsTest, RecordsThatDoNotTileTheTraverseFailTheMap) {
  struct Case {
    const char* what;
    uint64_t row;        // key of the record written over the stored ones
    int64_t rows_delta;  // its length against the rows left from `row`
    const char* message;
  };
  const Case cases[] = {
      {"runs past the traverse", 4096, +1, "vector record 4096 has"},
      {"not whole rows", 4096, 0, "not a whole number of rows"},
      {"a gap", 4100, 0, "vector record 4100 is out of place (the next row is 4096)"},
  };
  for (const Case& c : cases) {
    TempDir d;
    const Built b = BuildMap(d.path(), 6000);
    {
      auto kv = OpenMapDb(d.path(), b.id);
      KvStore::Batch batch;
      const std::string p = keys::VectorsOfTraverse(b.id, 0);
      batch.DeleteRange(Cf::kVectors, keys::Vector(b.id, 0, 4096), keys::PrefixEnd(p));
      const uint64_t rows = b.vectors.rows() - c.row + static_cast<uint64_t>(c.rows_delta);
      std::string value(rows * b.k * 4, '\0');
      if (std::string(c.what) == "not whole rows") value.pop_back();
      batch.Put(Cf::kVectors, keys::Vector(b.id, 0, c.row), value);
      ASSERT_OK(kv->Write(batch, true));
    }
    auto s = OpenStore(d.path());
    auto st = s->GetStatus("m");
    ASSERT_OK(st.status());
    EXPECT_EQ(st->state, MapState::kFailed) << c.what;
    EXPECT_NE(st->message.find(c.message), std::string::npos) << c.what << ": " << st->message;
  }
}

}  // namespace
}  // namespace deltamap::api
