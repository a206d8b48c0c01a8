// The pure pieces of a commit and of staging, tested alone.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "../../testing/status_macros.h"
#include "../../testing/temp_dir.h"
#include "staging.h"
#include "traverse_build.h"

namespace deltamap::api {
namespace {

Manifest Chunks(size_t n, uint64_t rows) {
  Manifest m;
  for (size_t i = 0; i < n; ++i) m[i * rows] = {rows, i};
  return m;
}

TEST(PcaSampleTest, SmallTraversesAreSampledWhole) {
  const Manifest m = Chunks(10, 100);
  const auto pick = ChoosePcaSampleChunks(m, 997, 32768);
  ASSERT_EQ(pick.size(), 10u);
  for (size_t i = 0; i < pick.size(); ++i) EXPECT_EQ(pick[i], i * 100);
}

TEST(PcaSampleTest, LargeTraversesGetEvenlySpreadWholeChunks) {
  const Manifest m = Chunks(1000, 1000);  // 1M frames
  const auto pick = ChoosePcaSampleChunks(m, 999997, 32768);
  ASSERT_EQ(pick.size(), 33u);  // ceil(32768 / ~1000 descriptors per chunk)
  EXPECT_EQ(pick.front(), 0u);
  for (size_t i = 1; i < pick.size(); ++i) {
    EXPECT_GT(pick[i], pick[i - 1]);
    const uint64_t gap = pick[i] - pick[i - 1];
    EXPECT_GE(gap, 30000u);  // evenly spread: 1000 chunks / 33 = every ~30 chunks
    EXPECT_LE(gap, 31000u);
  }
  EXPECT_GT(pick.back(), 960000u);  // reaches the end of the traverse
}

TEST(PcaSampleTest, ThinningKeepsEvenlySpacedRowsInOrder) {
  index::Matrix s(10, 1);
  for (size_t i = 0; i < 10; ++i) s.at(i, 0) = static_cast<float>(i);
  EXPECT_EQ(ThinSample(&s, 10, 20), 10u);  // nothing to thin
  EXPECT_EQ(ThinSample(&s, 10, 4), 4u);
  EXPECT_EQ(s.at(0, 0), 0.0f);
  EXPECT_EQ(s.at(1, 0), 2.0f);
  EXPECT_EQ(s.at(2, 0), 5.0f);
  EXPECT_EQ(s.at(3, 0), 7.0f);
}

TEST(StagingTest, ChunksFitUnlessTheyOverlapOrDiffer) {
  Manifest m;
  m[0] = {100, 11};
  m[200] = {100, 22};
  bool dup = false;
  ASSERT_OK(CheckChunkFits(m, 100, 100, 33, &dup));  // fills the gap exactly
  EXPECT_FALSE(dup);
  ASSERT_OK(CheckChunkFits(m, 200, 100, 22, &dup));  // the same chunk again
  EXPECT_TRUE(dup);
  EXPECT_EQ(CheckChunkFits(m, 200, 100, 23, &dup).code(), StatusCode::kFailedPrecondition);  // different bytes
  EXPECT_EQ(CheckChunkFits(m, 200, 50, 22, &dup).code(), StatusCode::kFailedPrecondition);   // different length
  EXPECT_EQ(CheckChunkFits(m, 150, 100, 1, &dup).code(), StatusCode::kFailedPrecondition);   // overlaps 200
  EXPECT_EQ(CheckChunkFits(m, 50, 10, 1, &dup).code(), StatusCode::kFailedPrecondition);     // inside 0..100
  ASSERT_OK(CheckChunkFits(m, 300, 1, 1, &dup));
  EXPECT_EQ(Contiguous(m), 100u);
  EXPECT_EQ(StagedRows(m), 200u);
}

TEST(StagingTest, StagingFilesReadBackAndDetectDamage) {
  ::deltamap::testing::TempDir d;
  const std::string path = StagingPath(d.path(), "t");
  index::Matrix a(3, 4), b(2, 4);
  for (size_t i = 0; i < 12; ++i) a.data()[i] = static_cast<float>(i) * 0.5f;
  for (size_t i = 0; i < 8; ++i) b.data()[i] = -static_cast<float>(i);
  auto pa = AppendChunk(path, a.view());
  auto pb = AppendChunk(path, b.view());
  ASSERT_OK(pa.status());
  ASSERT_OK(pb.status());
  EXPECT_EQ(*pa, 0u);
  EXPECT_GE(*pb, 48u);  // after a's 48 bytes (a whole block later with O_DIRECT)
  // Staged out of order: b holds frames [0, 2), a frames [2, 5).
  Manifest m{{0, {2, ChunkHash(b.view()), *pb}}, {2, {3, ChunkHash(a.view()), *pa}}};
  std::vector<float> seen;
  const ChunkReader reader(path, 4, m);
  ASSERT_OK(reader.ForEach([&](uint64_t, const index::Matrix& c) {
    seen.insert(seen.end(), c.data(), c.data() + c.rows() * 4);
    return Status::Ok();
  }));
  ASSERT_EQ(seen.size(), 20u);
  EXPECT_EQ(seen[1], -1.0f);
  EXPECT_EQ(seen[19], 5.5f);
  // A flipped byte, a truncated file, a missing file: kCorruption, never a crash.
  {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(*pb) + 2);
    f.put('\x7f');
  }
  EXPECT_EQ(reader.ForEach([](uint64_t, const index::Matrix&) { return Status::Ok(); }).code(),
            StatusCode::kCorruption);
  std::filesystem::resize_file(path, *pb + 30);
  EXPECT_EQ(reader.ForEach([](uint64_t, const index::Matrix&) { return Status::Ok(); }).code(),
            StatusCode::kCorruption);
  RemoveStagingFile(path);
  EXPECT_EQ(reader.ForEach([](uint64_t, const index::Matrix&) { return Status::Ok(); }).code(),
            StatusCode::kCorruption);
  // Manifest values round-trip.
  const auto meta = DecodeManifestValue(EncodeManifestValue({3, 42, 1u << 31}));
  ASSERT_TRUE(meta);
  EXPECT_EQ(meta->rows, 3u);
  EXPECT_EQ(meta->hash, 42u);
  EXPECT_EQ(meta->pos, 1u << 31);
  EXPECT_FALSE(DecodeManifestValue("short"));
}

TEST(StagingTest, OrphanStagingFilesAreRemoved) {
  ::deltamap::testing::TempDir d;
  index::Matrix a(2, 4);
  ASSERT_OK(AppendChunk(StagingPath(d.path(), "live"), a.view()).status());
  ASSERT_OK(AppendChunk(StagingPath(d.path(), "done"), a.view()).status());
  std::map<std::string, Manifest> staging{{"live", {{0, {2, ChunkHash(a.view()), 0}}}}};
  EXPECT_EQ(RemoveOrphanStagingFiles(d.path(), staging), 1u);
  EXPECT_TRUE(std::filesystem::exists(StagingPath(d.path(), "live")));
  EXPECT_FALSE(std::filesystem::exists(StagingPath(d.path(), "done")));
}

}  // namespace
}  // namespace deltamap::api
