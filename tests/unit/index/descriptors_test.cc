#include "deltamap/index/descriptors.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "../../testing/test_util.h"
#include "deltamap/index/pca.h"
#include "deltamap/index/synthetic.h"

namespace deltamap::index {
namespace {

using deltamap::testing::Column;

const std::vector<float> kSeries = {3, 1, 4, 1, 5, 9, 2, 6};

std::vector<float> Col(const Sequence& s) {
  std::vector<float> v;
  for (size_t i = 0; i < s.vectors.rows(); ++i) v.push_back(s.vectors.at(i, 0));
  return v;
}

DescriptorOptions Opts(DescriptorOp op, int L, DescriptorMode mode) {
  DescriptorOptions o;
  o.op = op;
  o.length = L;
  o.mode = mode;
  return o;
}

void ExpectNear(const std::vector<float>& got, const std::vector<float>& want) {
  ASSERT_EQ(got.size(), want.size());
  for (size_t i = 0; i < want.size(); ++i) EXPECT_NEAR(got[i], want[i], 1e-6) << "index " << i;
}

TEST(DeltaTest, ReferenceCompatL4MatchesPublishedVector) {
  auto s = ComputeDescriptors(Column(kSeries), Opts(DescriptorOp::kDelta, 4, DescriptorMode::kReferenceCompat));
  ASSERT_OK(s.status());
  EXPECT_EQ(s->first_centre, 0);
  ExpectNear(Col(*s), {2, 1, .5, .5, 4.5, 2.5, -3, -2.5});
}

TEST(SmoothTest, ReferenceCompatL4MatchesPublishedVector) {
  auto s = ComputeDescriptors(Column(kSeries), Opts(DescriptorOp::kSmooth, 4, DescriptorMode::kReferenceCompat));
  ASSERT_OK(s.status());
  ExpectNear(Col(*s), {1, 2, 2.25, 2.75, 4.75, 4.25, 5.5, 4.25});
}

TEST(DeltaTest, DefaultModeKeepsOnlyFullWindowsLabelledByCentre) {
  auto s = ComputeDescriptors(Column(kSeries), Opts(DescriptorOp::kDelta, 4, DescriptorMode::kDefault));
  ASSERT_OK(s.status());
  // Centres l .. N-l = 2 .. 6: the interior of the published output.
  EXPECT_EQ(s->first_centre, 2);
  ExpectNear(Col(*s), {.5, .5, 4.5, 2.5, -3});
  EXPECT_EQ(OutputCount(8, Opts(DescriptorOp::kDelta, 4, DescriptorMode::kDefault)), 5);
}

TEST(SmoothTest, DefaultModeKeepsOnlyFullWindows) {
  auto s = ComputeDescriptors(Column(kSeries), Opts(DescriptorOp::kSmooth, 4, DescriptorMode::kDefault));
  ASSERT_OK(s.status());
  EXPECT_EQ(s->first_centre, 2);
  ExpectNear(Col(*s), {2.25, 2.75, 4.75, 4.25, 5.5});
}

TEST(DeltaTest, OddLengthIsRejectedWithClearError) {
  for (auto mode : {DescriptorMode::kDefault, DescriptorMode::kReferenceCompat}) {
    auto s = ComputeDescriptors(Column(kSeries), Opts(DescriptorOp::kDelta, 5, mode));
    ASSERT_FALSE(s.ok());
    EXPECT_EQ(s.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(s.status().message().find("even"), std::string::npos) << s.status().message();
  }
  EXPECT_FALSE(ComputeDescriptors(Column(kSeries), Opts(DescriptorOp::kDelta, 0, DescriptorMode::kDefault)).ok());
}

TEST(DeltaTest, TraverseShorterThanFilterIsRejected) {
  auto s = ComputeDescriptors(Column({1, 2, 3}), Opts(DescriptorOp::kDelta, 4, DescriptorMode::kReferenceCompat));
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find("fewer than the filter length"), std::string::npos);
}

TEST(DeltaTest, NonFiniteFrameIsRejectedNamingTheFrame) {
  // The published code lets one NaN at frame 2 poison outputs 1..4; we refuse it at the door.
  std::vector<float> x = kSeries;
  x[2] = std::numeric_limits<float>::quiet_NaN();
  auto s = ComputeDescriptors(Column(x), Opts(DescriptorOp::kDelta, 4, DescriptorMode::kReferenceCompat));
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find("frame 2"), std::string::npos) << s.status().message();
  x[2] = std::numeric_limits<float>::infinity();
  EXPECT_FALSE(ComputeDescriptors(Column(x), Opts(DescriptorOp::kDelta, 4, DescriptorMode::kDefault)).ok());
}

TEST(DeltaTest, ReferenceCompatZeroSumFallbackReplacesRows2To6) {
  // [1,0] x5 then [0,1] x3 (docs/algorithms.md, "Worked examples").
  Matrix x(8, 2);
  for (size_t t = 0; t < 8; ++t) {
    x.at(t, 0) = t < 5 ? 1.0f : 0.0f;
    x.at(t, 1) = t < 5 ? 0.0f : 1.0f;
  }
  auto s = ComputeDescriptors(x, Opts(DescriptorOp::kDelta, 4, DescriptorMode::kReferenceCompat));
  ASSERT_OK(s.status());
  EXPECT_EQ(s->fallback_frames, 5);
  const float want[8][2] = {{1, 0}, {.5, 0}, {1, 0}, {1, 0}, {1, 0}, {0, 1}, {0, 1}, {0, -.5}};
  for (size_t t = 0; t < 8; ++t) {
    EXPECT_FLOAT_EQ(s->vectors.at(t, 0), want[t][0]) << "t=" << t;
    EXPECT_FLOAT_EQ(s->vectors.at(t, 1), want[t][1]) << "t=" << t;
  }
  // The default mode keeps the informative transition deltas and swaps nothing.
  auto d = ComputeDescriptors(x, Opts(DescriptorOp::kDelta, 4, DescriptorMode::kDefault));
  ASSERT_OK(d.status());
  EXPECT_EQ(d->fallback_frames, 0);
  EXPECT_FLOAT_EQ(d->vectors.at(2, 0), -0.5f);  // centre 4
  EXPECT_FLOAT_EQ(d->vectors.at(2, 1), 0.5f);
}

TEST(StreamingDeltaTest, PublishedCausalVector) {
  StreamingDelta sd(1, 4);
  std::vector<float> got;
  std::vector<int64_t> centres;
  for (float v : kSeries) {
    float out;
    auto c = sd.Push(&v, &out);
    if (c) {
      got.push_back(out);
      centres.push_back(*c);
    }
  }
  ExpectNear(got, {.5, .5, 4.5, 2.5, -3});
  EXPECT_EQ(centres, (std::vector<int64_t>{2, 3, 4, 5, 6}));
  EXPECT_EQ(sd.lag(), 1);
}

TEST(StreamingDeltaTest, EqualsBatchOverTenThousandFrames) {
  const size_t n = 12000, d = 48;
  for (int L : {2, 4, 16, 64}) {
    Matrix x = MakeSyntheticTraverse(n, d, 0.97, 11 + L);
    for (float& v : x.storage()) v = v * 3.0f + 100.0f;  // a large offset stresses running sums
    auto batch = ComputeDescriptors(x, Opts(DescriptorOp::kDelta, L, DescriptorMode::kDefault));
    ASSERT_OK(batch.status());
    StreamingDelta sd(d, L);
    std::vector<float> out(d);
    size_t compared = 0;
    double worst = 0.0;
    for (size_t t = 0; t < n; ++t) {
      auto c = sd.Push(x.row(t), out.data());
      if (!c) {
        EXPECT_LT(t, static_cast<size_t>(L - 1));
        continue;
      }
      ASSERT_EQ(*c, static_cast<int64_t>(t) - L / 2 + 1);
      const size_t row = static_cast<size_t>(*c - batch->first_centre);
      ASSERT_LT(row, batch->vectors.rows());
      double num = 0, den = 0;
      for (size_t j = 0; j < d; ++j) {
        const double e = out[j] - batch->vectors.at(row, j);
        num += e * e;
        den += static_cast<double>(batch->vectors.at(row, j)) * batch->vectors.at(row, j);
      }
      worst = std::max(worst, std::sqrt(num / std::max(den, 1e-30)));
      ++compared;
    }
    EXPECT_EQ(compared, batch->vectors.rows()) << "L=" << L;
    EXPECT_LT(worst, 1e-5) << "L=" << L;
  }
}

TEST(StreamingSmoothTest, EqualsBatchSmooth) {
  Matrix x = MakeSyntheticTraverse(500, 8, 0.9, 3);
  auto batch = ComputeDescriptors(x, Opts(DescriptorOp::kSmooth, 6, DescriptorMode::kDefault));
  ASSERT_OK(batch.status());
  StreamingSmooth ss(8, 6);
  std::vector<float> out(8);
  for (size_t t = 0; t < x.rows(); ++t) {
    auto c = ss.Push(x.row(t), out.data());
    if (!c) continue;
    const size_t row = static_cast<size_t>(*c - batch->first_centre);
    for (size_t j = 0; j < 8; ++j) EXPECT_NEAR(out[j], batch->vectors.at(row, j), 1e-5);
  }
}

TEST(StreamingDeltaTest, ReducedSpaceDeltaEqualsProjectedDelta) {
  // Linearity (§4): delta of (x W^T) equals (delta x) W^T, so with PCA fitted on
  // deltas, Project(delta) = delta(ProjectNoCentre(frames)) - projected_mean.
  const size_t n = 3000, d = 96;
  const int L = 8;
  Matrix x = MakeSyntheticTraverse(n, d, 0.95, 5);
  auto deltas = ComputeDescriptors(x, Opts(DescriptorOp::kDelta, L, DescriptorMode::kDefault));
  ASSERT_OK(deltas.status());
  PcaOptions po;
  po.components = 16;
  auto pca = Pca::Fit(deltas->vectors, po);
  ASSERT_OK(pca.status());
  Matrix want;
  ASSERT_OK(pca->Project(deltas->vectors, &want));
  Matrix frames_k;
  ASSERT_OK(pca->ProjectNoCentre(x, &frames_k));
  StreamingDelta sd(16, L);  // the session window: L x k floats
  std::vector<float> out(16);
  for (size_t t = 0; t < n; ++t) {
    auto c = sd.Push(frames_k.row(t), out.data());
    if (!c) continue;
    const size_t row = static_cast<size_t>(*c - deltas->first_centre);
    for (size_t i = 0; i < 16; ++i) {
      EXPECT_NEAR(out[i] - pca->projected_mean()[i], want.at(row, i), 1e-4) << "t=" << t << " i=" << i;
    }
  }
}

TEST(MultiDeltaTest, DistanceIsMinimumOverSpanPairs) {
  Matrix ref = MakeSyntheticTraverse(200, 16, 0.9, 1);
  Matrix qry = MakeSyntheticTraverse(180, 16, 0.9, 2);
  const std::vector<int> spans = {4, 8};
  auto mr = ComputeMultiDelta(ref, spans);
  auto mq = ComputeMultiDelta(qry, spans);
  ASSERT_OK(mr.status());
  ASSERT_OK(mq.status());
  auto dist = MultiDeltaDistances(*mr, 200, *mq, 180);
  ASSERT_OK(dist.status());
  // Check a frame pair by hand: frame 50 of ref against frame 60 of query.
  float want = std::numeric_limits<float>::infinity();
  for (const auto& a : mr->per_span) {
    for (const auto& b : mq->per_span) {
      const float* x = a.vectors.row(static_cast<size_t>(50 - a.first_centre));
      const float* y = b.vectors.row(static_cast<size_t>(60 - b.first_centre));
      double dot = 0;
      for (size_t j = 0; j < 16; ++j) dot += x[j] * y[j];
      want = std::min(want, static_cast<float>(1.0 - dot));
    }
  }
  EXPECT_NEAR(dist->at(50, 60), want, 1e-5);
  // Frame 2 has no full window for either span (l = 2 and 4): undefined for span 8 only.
  EXPECT_TRUE(std::isfinite(dist->at(2, 60)));
  EXPECT_TRUE(std::isinf(dist->at(1, 60)));
}

}  // namespace
}  // namespace deltamap::index
