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
