// The sparse filter against the dense one: the same answers on a route with
// a speed change, a bounded support, and the gate.
#include "deltamap/index/sparse_filter.h"

#include <gtest/gtest.h>

#include <cmath>

#include "../../testing/test_util.h"
#include "deltamap/index/nn_index.h"

namespace deltamap::index {
namespace {

struct Route {
  Matrix ref, qry, dist;
  std::vector<int64_t> truth;
  Neighbors nn;
};

Route MakeRoute() {
  Route r;
  const size_t n_ref = 3000, dim = 32, n_q = 1500;
  r.ref = deltamap::testing::Gaussian(n_ref, dim, 11);
  NormalizeRows(&r.ref);
  const Matrix noise = deltamap::testing::Gaussian(n_q, dim, 12);
  r.qry = Matrix(n_q, dim);
  double pos = 0;
  for (size_t t = 0; t < n_q; ++t) {
    pos += t < 700 ? 1.0 : 1.3;  // the speed changes half way
    const size_t row = std::min(n_ref - 1, static_cast<size_t>(std::lround(pos)));
    r.truth.push_back(static_cast<int64_t>(row));
    for (size_t c = 0; c < dim; ++c) r.qry.at(t, c) = r.ref.at(row, c) + 0.25f * noise.at(t, c);
  }
  NormalizeRows(&r.qry);
  EXPECT_OK(CosineDistanceMatrix(r.ref.view(), r.qry.view(), &r.dist));
  auto idx = BuildIndex(Matrix::FromView(r.ref.view()), IndexOptions{});
  EXPECT_OK(idx.status());
  EXPECT_OK((*idx)->Search(r.qry.view(), 10, &r.nn));
  return r;
}

TEST(SparseFilterTest, AgreesWithTheDenseFilterAndKeepsASmallSupport) {
  const Route r = MakeRoute();
  FilterOptions fo;
  fo.lag = 0;
  const std::vector<double> norms(r.qry.rows(), 1.0);
  const auto dense = FilterAll(r.dist, norms, fo, {}, 1.0);
  SparseFilterOptions so;
  so.filter = fo;
  SparseSequenceFilter f(r.ref.view(), so, {}, 1.0);
  size_t agree = 0, ok = 0, max_support = 0;
  for (size_t t = 0; t < r.qry.rows(); ++t) {
    const FilterEstimate e = f.Push(r.qry.row(t), 1.0, std::span<const int64_t>(&r.nn.ids[t * 10], 10));
    agree += std::llabs(e.ref - dense[t].ref) <= 1;
    ok += std::llabs(e.ref - r.truth[t]) <= 1;
    max_support = std::max(max_support, f.support_rows());
    ASSERT_GE(e.confidence, 0.0);
    ASSERT_LE(e.confidence, 1.0);
    ASSERT_LE(f.bands(), static_cast<size_t>(so.max_bands));
  }
  EXPECT_GE(agree, r.qry.rows() * 99 / 100) << agree;
  EXPECT_GE(ok, r.qry.rows() * 95 / 100) << ok;
  // At most max_bands bands of at most max_band_rows rows.
  EXPECT_LE(max_support, static_cast<size_t>(so.max_bands) * static_cast<size_t>(so.max_band_rows)) << max_support;
}

// A session seeds the sparse filter only every 10th frame while it is
// localised. After a jump far outside the support, the stale band keeps its
// mass (no row in it explains the queries any more, so nothing moves it);
// the true place must win as soon as a search seeds it, and the stale
// bands and unconfirmed seeds must die off between searches.
TEST(SparseFilterTest, AfterAJumpTheSeededTruthWinsAtOnceAndStaleBandsDieOff) {
  const size_t n_ref = 3000, dim = 128, n_q = 600, jump_at = 300;  // 128-D as a default map
  Matrix ref = deltamap::testing::Gaussian(n_ref, dim, 21);
  NormalizeRows(&ref);
  const Matrix noise = deltamap::testing::Gaussian(n_q, dim, 22);
  Matrix qry(n_q, dim);
  std::vector<int64_t> truth;
  for (size_t t = 0; t < n_q; ++t) {
    const size_t row = t < jump_at ? 100 + t : 1700 + t;  // 1,600 rows ahead after the jump
    truth.push_back(static_cast<int64_t>(row));
    for (size_t c = 0; c < dim; ++c) qry.at(t, c) = ref.at(row, c) + 0.25f * noise.at(t, c);
  }
  NormalizeRows(&qry);
  auto idx = BuildIndex(Matrix::FromView(ref.view()), IndexOptions{});
  ASSERT_OK(idx.status());
  Neighbors nn;
  ASSERT_OK((*idx)->Search(qry.view(), 10, &nn));
  SparseFilterOptions so;
  so.filter.lag = 0;
  SparseSequenceFilter f(ref.view(), so, {}, 1.0);
  int64_t recovered = -1;
  size_t bands_after_search = 0, counted = 0;
  for (size_t t = 0; t < n_q; ++t) {
    const bool search = t % 10 == 0 || t == 1;
    const auto seeds = search ? std::span<const int64_t>(&nn.ids[t * 10], 10) : std::span<const int64_t>();
    const FilterEstimate e = f.Push(qry.row(t), 1.0, seeds);
    if (t >= jump_at && recovered < 0 && std::llabs(e.ref - truth[t]) <= 1)
      recovered = static_cast<int64_t>(t - jump_at);
    if (t >= 50 && t % 10 == 5 && (t < jump_at || t > jump_at + 30)) {  // five frames after a search
      bands_after_search += f.bands();
      ++counted;
    }
  }
  // The first search after the jump is at jump_at (t % 10 == 0); the true
  // band needs a few frames of its own evidence beyond the replayed ones.
  EXPECT_GE(recovered, 0);
  EXPECT_LE(recovered, 12) << recovered;
  // Between searches the posterior is back on the tracked band alone.
  EXPECT_LE(static_cast<double>(bands_after_search) / static_cast<double>(counted), 1.5)
      << bands_after_search << " bands over " << counted << " frames";
}

// A band opened by a seed replays the last `replay` queries: at the step
// it opens it already carries the evidence of the frames before, so a seed
// on the true track outweighs a stale band at once; without replay it
// starts with eps only.
TEST(SparseFilterTest, ANewBandArrivesWithTheEvidenceOfTheReplayedFrames) {
  Matrix ref = deltamap::testing::Gaussian(2000, 128, 31);
  NormalizeRows(&ref);
  auto run = [&](int replay) {
    SparseFilterOptions so;
    so.filter.lag = 0;
    so.replay = replay;
    SparseSequenceFilter f(ref.view(), so, {}, 1.0);
    const std::vector<int64_t> stale = {200}, truth = {1500};
    f.Push(ref.row(200), 1.0, stale);  // localised at 200 ...
    for (int t = 1; t < 5; ++t) f.Push(ref.row(200 + t), 1.0, {});
    for (int t = 0; t < 10; ++t) f.Push(ref.row(1490 + t), 1.0, {});  // ... then driven from 1490 unseeded
    return f.Push(ref.row(1500), 1.0, truth);                         // and 1500 seeded
  };
  const FilterEstimate with = run(10), without = run(0);
  EXPECT_LE(std::llabs(with.ref - 1500), 1) << with.ref;
  EXPECT_GT(with.confidence, 0.9);
  EXPECT_GT(std::llabs(without.ref - 1500), 5)
      << "without replay the seed starts with eps and the stale band keeps the answer";
}

TEST(SparseFilterTest, AStillQueryIsGatedAndAMapWithoutSeedsHasNoAnswer) {
  Matrix ref = deltamap::testing::Gaussian(200, 8, 3);
  NormalizeRows(&ref);
  SparseSequenceFilter f(ref.view(), SparseFilterOptions{}, {}, 2.0);  // gate 0.5
  const std::vector<int64_t> none;
  EXPECT_EQ(f.Push(ref.row(5), 1.0, none).ref, -1);  // nothing to start from yet
  const std::vector<int64_t> seeds = {5, 120};
  EXPECT_TRUE(f.Push(ref.row(5), 1.0, seeds).informative);
  EXPECT_FALSE(f.Push(ref.row(6), 0.1, none).informative);
  SparseFilterOptions bad;
  bad.band_half_width = 0;
  EXPECT_FALSE(ValidateSparseFilterOptions(bad).ok());
}

}  // namespace
}  // namespace deltamap::index
