// The pure pieces of a commit and of staging, tested alone.
#include <gtest/gtest.h>

#include "../../testing/status_macros.h"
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

TEST(StagingTest, ChunkCodecDetectsDamage) {
  index::Matrix f(3, 4);
  for (size_t i = 0; i < 12; ++i) f.data()[i] = static_cast<float>(i) * 0.5f;
  uint64_t hash = 0;
  const std::string v = EncodeChunk(f.view(), &hash);
  index::Matrix back;
  ASSERT_OK(DecodeChunk(v, 4, &back));
  EXPECT_EQ(back.rows(), 3u);
  EXPECT_EQ(back.at(2, 3), 5.5f);
  std::string flipped = v;
  flipped.back() ^= 1;
  EXPECT_EQ(DecodeChunk(flipped, 4, &back).code(), StatusCode::kCorruption);
  EXPECT_EQ(DecodeChunk(v, 5, &back).code(), StatusCode::kCorruption);
  EXPECT_EQ(DecodeChunk(v.substr(0, 10), 4, &back).code(), StatusCode::kCorruption);
  const auto meta = DecodeManifestValue(EncodeManifestValue({3, hash}));
  ASSERT_TRUE(meta);
  EXPECT_EQ(meta->rows, 3u);
  EXPECT_EQ(meta->hash, hash);
  EXPECT_FALSE(DecodeManifestValue("short"));
}

}  // namespace
}  // namespace deltamap::api
