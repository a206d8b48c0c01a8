#include "deltamap/index/pca.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>

#include "../../testing/test_util.h"
#include "deltamap/base/bytes.h"

namespace deltamap::index {
namespace {

// Data = mean + sum_i s_i * z_i * u_i + small noise, with orthonormal u_i.
struct Planted {
  Matrix data;
  Matrix basis;  // k x d, orthonormal rows
  std::vector<float> mean;
};

Planted MakePlanted(size_t n, size_t d, size_t k, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> g;
  Planted p;
  p.basis = Matrix(k, d);
  for (size_t i = 0; i < k; ++i) {  // Gram-Schmidt on Gaussian rows
    for (size_t c = 0; c < d; ++c) p.basis.at(i, c) = g(rng);
    for (size_t j = 0; j < i; ++j) {
      double dot = 0;
      for (size_t c = 0; c < d; ++c) dot += p.basis.at(i, c) * p.basis.at(j, c);
      for (size_t c = 0; c < d; ++c) p.basis.at(i, c) -= static_cast<float>(dot) * p.basis.at(j, c);
    }
    double nn = 0;
    for (size_t c = 0; c < d; ++c) nn += p.basis.at(i, c) * p.basis.at(i, c);
    for (size_t c = 0; c < d; ++c) p.basis.at(i, c) /= static_cast<float>(std::sqrt(nn));
  }
  p.mean.resize(d);
  for (float& m : p.mean) m = 5.0f * g(rng);
  p.data = Matrix(n, d);
  for (size_t r = 0; r < n; ++r) {
    for (size_t c = 0; c < d; ++c) p.data.at(r, c) = p.mean[c] + 0.01f * g(rng);
    for (size_t i = 0; i < k; ++i) {
      const float z = static_cast<float>(10.0 / (1.0 + static_cast<double>(i))) * g(rng);
      for (size_t c = 0; c < d; ++c) p.data.at(r, c) += z * p.basis.at(i, c);
    }
  }
  return p;
}

// Largest principal angle cosine deficit: 1 - min singular value of U V^T, approximated
// by checking each planted vector's norm inside the fitted span.
double WorstCaptured(const Matrix& planted, const Matrix& fitted) {
  double worst = 1.0;
  for (size_t i = 0; i < planted.rows(); ++i) {
    double captured = 0;
    for (size_t j = 0; j < fitted.rows(); ++j) {
      double dot = 0;
      for (size_t c = 0; c < planted.dim(); ++c) dot += planted.at(i, c) * fitted.at(j, c);
      captured += dot * dot;
    }
    worst = std::min(worst, captured);
  }
  return worst;
}

class PcaMethodTest : public ::testing::TestWithParam<PcaOptions::Method> {};

TEST_P(PcaMethodTest, RecoversPlantedSubspace) {
  const Planted p = MakePlanted(3000, 200, 8, 42);
  PcaOptions o;
  o.components = 8;
  o.method = GetParam();
  auto pca = Pca::Fit(p.data, o);
  ASSERT_OK(pca.status());
  EXPECT_EQ(pca->components(), 8u);
  EXPECT_GT(WorstCaptured(p.basis, pca->basis()), 0.999);
  EXPECT_GT(pca->explained_variance_ratio(), 0.99);
  for (size_t c = 0; c < 200; ++c) EXPECT_NEAR(pca->mean()[c], p.mean[c], 0.5);
  // Variances descend and the rows are orthonormal.
  for (size_t i = 1; i < 8; ++i) EXPECT_GE(pca->explained_variance()[i - 1], pca->explained_variance()[i]);
  for (size_t i = 0; i < 8; ++i) {
    for (size_t j = 0; j < 8; ++j) {
      double dot = 0;
      for (size_t c = 0; c < 200; ++c) dot += pca->basis().at(i, c) * pca->basis().at(j, c);
      EXPECT_NEAR(dot, i == j ? 1.0 : 0.0, 1e-4);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Methods, PcaMethodTest,
                         ::testing::Values(PcaOptions::Method::kExact, PcaOptions::Method::kRandomized));

TEST(PcaTest, ProjectCentresWithReferenceMean) {
  const Planted p = MakePlanted(500, 40, 4, 7);
  PcaOptions o;
  o.components = 4;
  auto pca = Pca::Fit(p.data, o);
  ASSERT_OK(pca.status());
  Matrix q = deltamap::testing::Gaussian(10, 40, 9);
  Matrix out;
  ASSERT_OK(pca->Project(q, &out));
  for (size_t r = 0; r < 10; ++r) {
    for (size_t i = 0; i < 4; ++i) {
      double want = 0;
      for (size_t c = 0; c < 40; ++c) want += (q.at(r, c) - pca->mean()[c]) * pca->basis().at(i, c);
      EXPECT_NEAR(out.at(r, i), want, 1e-3);
    }
  }
  Matrix bad(2, 39);
  EXPECT_EQ(pca->Project(bad, &out).code(), StatusCode::kInvalidArgument);
}

TEST(PcaTest, DeterministicSignsAndSerializationRoundTrip) {
  const Planted p = MakePlanted(800, 64, 5, 3);
  PcaOptions o;
  o.components = 5;
  auto a = Pca::Fit(p.data, o);
  ASSERT_OK(a.status());
  for (size_t i = 0; i < 5; ++i) {
    float best = 0;
    for (size_t c = 0; c < 64; ++c) {
      if (std::fabs(a->basis().at(i, c)) > std::fabs(best)) best = a->basis().at(i, c);
    }
    EXPECT_GT(best, 0.0f);
  }
  const std::string bytes = a->Serialize();
  auto b = Pca::Deserialize(bytes);
  ASSERT_OK(b.status());
  EXPECT_EQ(b->components(), 5u);
  EXPECT_EQ(b->basis().storage(), a->basis().storage());
  EXPECT_EQ(b->mean(), a->mean());
  EXPECT_DOUBLE_EQ(b->explained_variance_ratio(), a->explained_variance_ratio());
  EXPECT_EQ(b->projected_mean(), a->projected_mean());
}

// A blob of an older format version made from a current one: `len` bytes
// at `at` removed, the version field set, the CRC-32 recomputed.
std::string OlderBlob(const std::string& blob, uint32_t version, size_t at, size_t len) {
  std::string old = blob.substr(0, at) + blob.substr(at + len, blob.size() - at - len - 4);
  std::memcpy(&old[8], &version, 4);
  const uint32_t crc = Crc32(old.data(), old.size());
  old.append(reinterpret_cast<const char*>(&crc), 4);
  return old;
}

TEST(PcaTest, AnUncentredPcaProjectsWithoutTheMeanAndKeepsThatThroughSerialization) {
  const Planted p = MakePlanted(400, 32, 4, 11);
  PcaOptions o;
  o.components = 4;
  auto centred = Pca::Fit(p.data, o);
  o.centre = false;
  auto plain = Pca::Fit(p.data, o);
  ASSERT_OK(centred.status());
  ASSERT_OK(plain.status());
  EXPECT_TRUE(centred->centres());
  EXPECT_FALSE(plain->centres());
  EXPECT_EQ(plain->basis().storage(), centred->basis().storage());  // same axes, fitted about the mean
  EXPECT_EQ(plain->mean(), centred->mean());
  EXPECT_EQ(plain->projected_mean(), std::vector<float>(4, 0.0f));
  const Matrix q = deltamap::testing::Gaussian(6, 32, 2);
  Matrix a, b;
  ASSERT_OK(plain->Project(q, &a));
  ASSERT_OK(plain->ProjectNoCentre(q, &b));
  EXPECT_EQ(a.storage(), b.storage());
  auto back = Pca::Deserialize(plain->Serialize());
  ASSERT_OK(back.status());
  EXPECT_FALSE(back->centres());
  ASSERT_OK(back->Project(q, &b));
  EXPECT_EQ(a.storage(), b.storage());
}

// Maps stored before the centring flag hold version-1 blobs: they load, and
// keep centring, so their stored vectors and new queries stay in one space.
TEST(PcaTest, AVersionOneBlobLoadsAsCentred) {
  const Planted p = MakePlanted(300, 16, 3, 5);
  PcaOptions o;
  o.components = 3;
  auto a = Pca::Fit(p.data, o);
  ASSERT_OK(a.status());
  std::string v2 = a->Serialize();
  // Version 1 = version 3 without the flag byte and the whitening double
  // after the header (magic 8, version 4, dim 8, k 8, rows 8, total variance 8).
  constexpr size_t kFlagAt = 8 + 4 + 8 + 8 + 8 + 8;
  ASSERT_EQ(v2[kFlagAt], 1);
  auto b = Pca::Deserialize(OlderBlob(v2, 1, kFlagAt, 9));
  ASSERT_OK(b.status());
  EXPECT_TRUE(b->centres());
  EXPECT_EQ(b->projected_mean(), a->projected_mean());
  EXPECT_EQ(b->basis().storage(), a->basis().storage());
  v2[kFlagAt] = 2;  // neither 0 nor 1
  const uint32_t crc2 = Crc32(v2.data(), v2.size() - 4);
  std::memcpy(&v2[v2.size() - 4], &crc2, 4);
  EXPECT_EQ(Pca::Deserialize(v2).status().code(), StatusCode::kCorruption);
}

// Shrinkage whitening: on the fitted data, component j's variance becomes
// ev_j / (ev_j + a mean(ev)); the factor survives serialization; a version-2
// blob (before whitening existed) loads unwhitened.
TEST(PcaTest, WhiteningScalesEachComponentAndSurvivesSerialization) {
  const Planted p = MakePlanted(600, 24, 4, 17);
  PcaOptions o;
  o.components = 4;
  o.whiten = 3.0;
  auto w = Pca::Fit(p.data, o);
  ASSERT_OK(w.status());
  EXPECT_DOUBLE_EQ(w->whitening(), 3.0);
  Matrix out;
  ASSERT_OK(w->Project(p.data, &out));
  const double floor = 3.0 * w->total_variance() / 24.0;
  for (size_t j = 0; j < 4; ++j) {
    double s = 0, s2 = 0;
    for (size_t r = 0; r < out.rows(); ++r) s += out.at(r, j), s2 += static_cast<double>(out.at(r, j)) * out.at(r, j);
    const double var = s2 / out.rows() - (s / out.rows()) * (s / out.rows());
    const double ev = w->explained_variance()[j];
    EXPECT_NEAR(var, ev / (ev + floor), 0.02 * ev / (ev + floor)) << "component " << j;
  }
  const std::string v3 = w->Serialize();
  auto back = Pca::Deserialize(v3);
  ASSERT_OK(back.status());
  EXPECT_DOUBLE_EQ(back->whitening(), 3.0);
  Matrix again;
  ASSERT_OK(back->Project(p.data, &again));
  EXPECT_EQ(again.storage(), out.storage());
  // Version 2: no whitening double.
  constexpr size_t kAfterFlag = 8 + 4 + 8 + 8 + 8 + 8 + 1;
  auto old = Pca::Deserialize(OlderBlob(v3, 2, kAfterFlag, 8));
  ASSERT_OK(old.status());
  EXPECT_DOUBLE_EQ(old->whitening(), 0.0);
  EXPECT_EQ(old->basis().storage(), w->basis().storage());
  o.whiten = -1;
  EXPECT_EQ(Pca::Fit(p.data, o).status().code(), StatusCode::kInvalidArgument);
}

TEST(PcaTest, DamagedBytesAreCorruptionNotCrash) {
  const Planted p = MakePlanted(300, 16, 3, 5);
  PcaOptions o;
  o.components = 3;
  auto a = Pca::Fit(p.data, o);
  ASSERT_OK(a.status());
  const std::string bytes = a->Serialize();
  for (size_t cut : {size_t{0}, size_t{5}, bytes.size() / 2, bytes.size() - 1}) {
    auto r = Pca::Deserialize(std::string_view(bytes).substr(0, cut));
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), StatusCode::kCorruption);
  }
  for (size_t pos : {size_t{3}, size_t{20}, bytes.size() / 2}) {
    std::string flipped = bytes;
    flipped[pos] ^= 0x10;
    EXPECT_EQ(Pca::Deserialize(flipped).status().code(), StatusCode::kCorruption);
  }
}

TEST(PcaTest, RejectsBadComponentCounts) {
  Matrix x = deltamap::testing::Gaussian(10, 4, 1);
  PcaOptions o;
  o.components = 5;  // > min(N, D)
  EXPECT_EQ(Pca::Fit(x, o).status().code(), StatusCode::kInvalidArgument);
  o.components = 0;
  EXPECT_EQ(Pca::Fit(x, o).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace deltamap::index
