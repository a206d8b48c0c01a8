// The map space: the streamed form (project, stream, subtract the projected
// mean) and the batch form (descriptors, centred projection) give the same
// vectors, with and without a PCA, for delta and smoothing.
#include "deltamap/index/map_space.h"

#include <gtest/gtest.h>

#include <cmath>

#include "../../testing/test_util.h"

namespace deltamap::index {
namespace {

float MaxAbsDiff(MatrixView a, MatrixView b) {
  float m = 0;
  for (size_t r = 0; r < a.rows(); ++r) {
    for (size_t c = 0; c < a.dim(); ++c) m = std::max(m, std::fabs(a.row(r)[c] - b.row(r)[c]));
  }
  return m;
}

class MapSpaceTest : public ::testing::TestWithParam<std::tuple<DescriptorOp, bool>> {};

TEST_P(MapSpaceTest, StreamEqualsBatch) {
  const auto [op, with_pca] = GetParam();
  // A random walk plus an offset: route-like, far from zero mean.
  Matrix frames = deltamap::testing::Gaussian(300, 24, 5);
  for (size_t r = 1; r < frames.rows(); ++r) {
    for (size_t c = 0; c < frames.dim(); ++c) frames.at(r, c) = frames.at(r - 1, c) + 0.3f * frames.at(r, c);
  }
  for (float& x : frames.storage()) x += 3.0f;
  std::shared_ptr<const Pca> pca;
  if (with_pca) {
    PcaOptions po;
    po.components = 8;
    pca = std::make_shared<const Pca>(std::move(Pca::Fit(frames.view(), po)).value());
  }
  const MapSpace space(op, 6, frames.dim(), pca);
  EXPECT_EQ(space.dim(), with_pca ? 8u : 24u);
  auto batch = space.Encode(frames.view());
  ASSERT_OK(batch.status());
  EXPECT_EQ(batch->first_centre, 3);
  for (auto proj : {MapSpace::Stream::Projection::kBatched, MapSpace::Stream::Projection::kRowStable}) {
    MapSpace::Stream stream(space);
    Matrix scratch, streamed(batch->vectors.rows(), space.dim());
    size_t produced = 0;
    for (size_t off = 0; off < frames.rows(); off += 37) {  // odd batches: the window crosses them
      const size_t n = std::min<size_t>(37, frames.rows() - off);
      const MatrixView p = stream.Project(frames.view().Slice(off, n), proj, &scratch);
      for (size_t r = 0; r < p.rows(); ++r) {
        if (stream.Next(p.row(r), streamed.row(produced))) {
          EXPECT_EQ(static_cast<int64_t>(off + r) - stream.lag(), batch->centre(produced));
          ++produced;
        }
      }
    }
    ASSERT_EQ(produced, batch->vectors.rows());
    EXPECT_LT(MaxAbsDiff(streamed.view(), batch->vectors.view()), 2e-5f);
    for (size_t r = 0; r < streamed.rows(); ++r) {
      double n2 = 0;
      for (size_t c = 0; c < streamed.dim(); ++c) n2 += streamed.at(r, c) * streamed.at(r, c);
      EXPECT_NEAR(n2, 1.0, 1e-5);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(OpsAndPca, MapSpaceTest,
                         ::testing::Combine(::testing::Values(DescriptorOp::kDelta, DescriptorOp::kSmooth),
                                            ::testing::Bool()));

TEST(MapSpaceErrorsTest, WrongWidthAndShortTraversesAreUnprocessable) {
  const MapSpace space(DescriptorOp::kDelta, 4, 8, nullptr);
  EXPECT_EQ(space.Encode(deltamap::testing::Gaussian(10, 7, 1).view()).status().code(), StatusCode::kUnprocessable);
  EXPECT_EQ(space.Encode(deltamap::testing::Gaussian(3, 8, 1).view()).status().code(), StatusCode::kUnprocessable);
}

}  // namespace
}  // namespace deltamap::index
