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

class MapSpaceTest : public ::testing::TestWithParam<std::tuple<DescriptorOp, bool, bool>> {};

TEST_P(MapSpaceTest, StreamEqualsBatch) {
  const auto [op, with_pca, centre] = GetParam();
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
    po.centre = centre;
    po.whiten = centre ? 0.0 : 3.0;  // the uncentred cases also whiten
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
      auto projected = stream.Project(frames.view().Slice(off, n), proj, &scratch);
      ASSERT_OK(projected.status());
      const MatrixView p = *projected;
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
                                            ::testing::Bool(), ::testing::Bool()));

// A route with a stop on each side: the frames of a standing vehicle repeat
// (plus sensor noise), so its deltas are near zero and carry no place. In a
// delta map's space they must stay as unrelated as noise is; with a PCA that
// centred by the reference's mean delta they all became -mean W^T and matched
// each other at distance ~0 (the Nordland causal loss).
TEST(MapSpaceCentringTest, StillFramesOfTwoTraversesDoNotMatchEachOther) {
  EXPECT_FALSE(CentresPca(DescriptorOp::kDelta));
  EXPECT_TRUE(CentresPca(DescriptorOp::kSmooth));
  EXPECT_TRUE(CentresPca(DescriptorOp::kRaw));
  auto route = [](uint64_t seed, size_t stop_at) {
    Matrix f = deltamap::testing::Gaussian(400, 32, seed);
    const Matrix noise = deltamap::testing::Gaussian(400, 32, seed + 100);
    for (size_t r = 1; r < f.rows(); ++r) {
      const bool still = r >= stop_at && r < stop_at + 40;
      for (size_t c = 0; c < f.dim(); ++c)
        f.at(r, c) = still ? f.at(r - 1, c) + 1e-3f * noise.at(r, c) : f.at(r - 1, c) + 0.3f * f.at(r, c);
    }
    for (float& x : f.storage()) x += 2.0f;
    return f;
  };
  const Matrix ref = route(21, 100), qry = route(22, 250);
  DescriptorOptions d;
  d.length = 4;
  auto deltas = ComputeDescriptors(ref.view(), d);
  ASSERT_OK(deltas.status());
  PcaOptions po;
  po.components = 16;
  po.centre = CentresPca(DescriptorOp::kDelta);
  const auto pca = std::make_shared<const Pca>(std::move(Pca::Fit(deltas->vectors.view(), po)).value());
  const MapSpace space(DescriptorOp::kDelta, 4, 32, pca);
  auto a = space.Encode(ref.view()), b = space.Encode(qry.view());
  ASSERT_OK(a.status());
  ASSERT_OK(b.status());
  // Centres well inside each stop (rows are centres minus first_centre).
  double worst = 2.0;
  for (int64_t i = 110; i < 130; ++i) {
    for (int64_t j = 260; j < 280; ++j) {
      const float* x = a->vectors.row(static_cast<size_t>(i - a->first_centre));
      const float* y = b->vectors.row(static_cast<size_t>(j - b->first_centre));
      double dot = 0;
      for (size_t c = 0; c < space.dim(); ++c) dot += x[c] * y[c];
      worst = std::min(worst, 1.0 - dot);
    }
  }
  EXPECT_GT(worst, 0.2) << "a stopped frame of one traverse matches one of the other";
}

TEST(MapSpaceErrorsTest, WrongWidthAndShortTraversesAreUnprocessable) {
  const MapSpace space(DescriptorOp::kDelta, 4, 8, nullptr);
  EXPECT_EQ(space.Encode(deltamap::testing::Gaussian(10, 7, 1).view()).status().code(), StatusCode::kUnprocessable);
  EXPECT_EQ(space.Encode(deltamap::testing::Gaussian(3, 8, 1).view()).status().code(), StatusCode::kUnprocessable);
  // The streaming encoder says so too (it used to drop the projection's Status).
  MapSpace::Stream stream(space);
  Matrix scratch;
  EXPECT_EQ(stream.Project(deltamap::testing::Gaussian(10, 7, 1).view(), MapSpace::Stream::Projection::kRowStable,
                           &scratch)
                .status()
                .code(),
            StatusCode::kInvalidArgument);
  EXPECT_TRUE(stream.Project(deltamap::testing::Gaussian(10, 8, 1).view(), MapSpace::Stream::Projection::kRowStable,
                             &scratch)
                  .ok());
}

}  // namespace
}  // namespace deltamap::index
