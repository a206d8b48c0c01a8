// The velocity-state filter: small cases computed directly from the
// equations in seq_filter.h, mass conservation, traverse isolation, the
// gate, smoothing and a speed change SeqMatch cannot follow.
#include "deltamap/index/seq_filter.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numeric>

#include "../../testing/test_util.h"
#include "deltamap/index/nn_index.h"

namespace deltamap::index {
namespace {

FilterOptions Plain() {
  FilterOptions o;
  o.velocities = {1.0};
  o.rho = 0.0;
  o.lambda = 1.0;
  o.epsilon = 0.1;
  o.proposal = false;
  o.lag = 0;
  o.confidence_window = 0;
  return o;
}

std::vector<double> Emit(const std::vector<float>& d, double lambda) {
  double m = 0, m2 = 0;
  for (float x : d) m += x, m2 += static_cast<double>(x) * x;
  m /= static_cast<double>(d.size());
  const double sd = std::sqrt(m2 / static_cast<double>(d.size()) - m * m);
  std::vector<double> e;
  for (float x : d) e.push_back(std::exp(-lambda * (x - m) / sd));
  return e;
}

void NormaliseInPlace(std::vector<double>* x) {
  const double s = std::accumulate(x->begin(), x->end(), 0.0);
  for (double& v : *x) v /= s;
}

// One velocity (1), no velocity mixing, uniform relocalisation: two steps
// worked through the equations by hand.
TEST(SequenceFilterTest, TwoStepsMatchTheEquations) {
  const FilterOptions o = Plain();
  SequenceFilter f(4, o, {}, 0.0);
  const std::vector<float> d0 = {0.1f, 0.5f, 0.5f, 0.9f}, d1 = {0.9f, 0.2f, 0.6f, 0.7f};
  // Step 0: uniform prior times the emission.
  std::vector<double> a = Emit(d0, 1.0);
  NormaliseInPlace(&a);
  FilterStep s0 = f.Push(d0, 1.0);
  std::vector<double> got = f.Marginal();
  for (size_t i = 0; i < 4; ++i) EXPECT_NEAR(got[i], a[i], 1e-12) << i;
  EXPECT_EQ(s0.now.ref, 0);
  EXPECT_NEAR(s0.now.confidence, a[0], 1e-12);
  // Step 1: shift by one (row 3's mass runs off the end), renormalise, mix
  // in epsilon uniform, times the emission.
  std::vector<double> b = {0.0, a[0], a[1], a[2]};
  NormaliseInPlace(&b);
  for (double& v : b) v = 0.9 * v + 0.1 / 4;
  const std::vector<double> e1 = Emit(d1, 1.0);
  for (size_t i = 0; i < 4; ++i) b[i] *= e1[i];
  NormaliseInPlace(&b);
  FilterStep s1 = f.Push(d1, 1.0);
  got = f.Marginal();
  for (size_t i = 0; i < 4; ++i) EXPECT_NEAR(got[i], b[i], 1e-12) << i;
  EXPECT_EQ(s1.now.ref, 1);
  EXPECT_EQ(s1.now.step, 1);
  EXPECT_TRUE(s1.now.informative);
  EXPECT_FALSE(s1.revised.has_value());
}

// A fractional velocity splits mass between two cells; velocity mixing
// moves rho to each neighbour and an end velocity keeps its missing share.
TEST(SequenceFilterTest, FractionalVelocitiesAndMixingConserveMass) {
  FilterOptions o = Plain();
  o.velocities = {0.5, 1.0};
  o.rho = 0.1;
  o.epsilon = 1e-9;
  o.lambda = 20.0;  // the first emission puts nearly all mass on row 0
  SequenceFilter f(6, o, {}, 1.0);
  const std::vector<float> peak = {0.0f, 1.0f, 1.0f, 1.0f, 1.0f, 1.0f};
  f.Push(peak, 2.0);  // mass concentrated at row 0
  const std::vector<float> flat(6, 0.5f);
  FilterStep s = f.Push(flat, 2.0);  // std 0: predict only
  EXPECT_FALSE(s.now.informative);
  const std::vector<double> p = f.Marginal();
  EXPECT_NEAR(std::accumulate(p.begin(), p.end(), 0.0), 1.0, 1e-12);
  // Velocity 0.5 keeps half at row 0 and moves half to row 1; velocity 1
  // moves all to row 1: row 1 holds more than row 0, rows >= 3 almost nothing.
  EXPECT_GT(p[1], p[0]);
  EXPECT_GT(p[0], 0.1);
  EXPECT_LT(p[3] + p[4] + p[5], 1e-3);
  EXPECT_NEAR(s.now.velocity, 0.75, 0.05);
}

TEST(SequenceFilterTest, MassStaysOneAndPositiveOverALongNoisyRun) {
  FilterOptions o;  // the defaults, with proposal and smoothing
  const size_t n = 300;
  SequenceFilter f(n, o, {0, 120}, 1.0);
  const Matrix noise = deltamap::testing::Gaussian(400, n, 3);
  std::vector<float> col(n);
  for (size_t t = 0; t < 400; ++t) {
    for (size_t i = 0; i < n; ++i) col[i] = 1.0f + 0.2f * noise.at(t, i);
    FilterStep s = f.Push(col, t % 7 == 0 ? 0.1 : 1.0);  // every 7th below the gate
    const std::vector<double> p = f.Marginal();
    ASSERT_NEAR(std::accumulate(p.begin(), p.end(), 0.0), 1.0, 1e-9) << t;
    for (double v : p) ASSERT_GT(v, 0.0);
    ASSERT_GE(s.now.confidence, 0.0);
    ASSERT_LE(s.now.confidence, 1.0);
    ASSERT_EQ(s.now.informative, t % 7 != 0) << t;
    if (s.revised) {
      ASSERT_EQ(s.revised->step, static_cast<int64_t>(t) - o.lag);
    }
  }
}

// Two traverses: mass at the last row of the first never moves into the
// second by prediction (only epsilon relocalisation reaches it). At velocity
// 0.5 half of row 9's mass would go to row 10 if it could; it is dropped.
TEST(SequenceFilterTest, MassNeverCrossesATraverseBoundary) {
  FilterOptions o = Plain();
  o.velocities = {0.5};
  o.epsilon = 1e-6;
  o.lambda = 50.0;  // the first emission puts nearly all mass on row 9
  SequenceFilter f(20, o, {0, 10}, 1.0);
  std::vector<float> d(20, 1.0f);
  d[9] = 0.0f;  // the last row of traverse 0
  f.Push(d, 2.0);
  const std::vector<float> flat(20, 1.0f);
  f.Push(flat, 0.0);  // gated: predict only
  const std::vector<double> p = f.Marginal();
  EXPECT_GT(p[9], 0.99);
  EXPECT_LT(p[10], 1e-4) << "mass leaked across the traverse boundary";
}

TEST(SequenceFilterTest, AStillQueryIsGatedAndNotInformative) {
  SequenceFilter f(50, FilterOptions{}, {}, 2.0);  // gate at 0.25 * 2 = 0.5
  std::vector<float> d(50, 0.8f);
  d[20] = 0.1f;
  EXPECT_TRUE(f.Push(d, 0.6).now.informative);
  EXPECT_FALSE(f.Push(d, 0.4).now.informative);
}

// A query driven at 1.25 reference frames per frame: the filter follows it.
TEST(SequenceFilterTest, FollowsASpeedChangeAndSmoothingDoesNotHurt) {
  const size_t n_ref = 600, dim = 32;
  Matrix ref = deltamap::testing::Gaussian(n_ref, dim, 11);
  NormalizeRows(&ref);
  const Matrix noise = deltamap::testing::Gaussian(400, dim, 12);
  Matrix qry(400, dim);
  std::vector<int64_t> truth;
  for (size_t t = 0; t < 400; ++t) {
    const size_t r = std::min(n_ref - 1, static_cast<size_t>(std::lround(static_cast<double>(t) * 1.25)));
    truth.push_back(static_cast<int64_t>(r));
    for (size_t c = 0; c < dim; ++c) qry.at(t, c) = ref.at(r, c) + 0.25f * noise.at(t, c);  // low single-frame SNR
  }
  NormalizeRows(&qry);
  Matrix dist;
  ASSERT_OK(CosineDistanceMatrix(ref.view(), qry.view(), &dist));
  std::vector<double> norms(400, 1.0);
  auto score = [&](const FilterOptions& o) {
    const auto est = FilterAll(dist, norms, o, {}, 1.0);
    int ok = 0;
    for (size_t t = 50; t < 400; ++t) ok += std::llabs(est[t].ref - truth[t]) <= 1;
    return ok / 350.0;
  };
  int single = 0;
  for (size_t t = 50; t < 400; ++t) {
    size_t best = 0;
    for (size_t i = 1; i < n_ref; ++i)
      if (dist.at(i, t) < dist.at(best, t)) best = i;
    single += std::llabs(static_cast<int64_t>(best) - truth[t]) <= 1;
  }
  FilterOptions lag0;
  lag0.lag = 0;
  const double filtered = score(lag0), smoothed = score(FilterOptions{});
  EXPECT_LT(single / 350.0, 0.8);  // the task is not trivial frame by frame
  EXPECT_GT(filtered, 0.95);
  EXPECT_GE(smoothed, filtered - 0.01);
}

TEST(SequenceFilterTest, FilterAllEqualsPushingColumnByColumn) {
  const Matrix d = deltamap::testing::Gaussian(40, 30, 5);
  Matrix dist(40, 30);
  for (size_t i = 0; i < 40; ++i)
    for (size_t j = 0; j < 30; ++j) dist.at(i, j) = 1.0f + 0.3f * d.at(i, j);
  std::vector<double> norms(30, 1.0);
  const FilterOptions o;
  const auto all = FilterAll(dist, norms, o, {0, 25}, 0.5);
  SequenceFilter f(40, o, {0, 25}, 0.5);
  std::vector<FilterEstimate> streamed(30);
  std::vector<float> col(40);
  for (size_t j = 0; j < 30; ++j) {
    for (size_t i = 0; i < 40; ++i) col[i] = dist.at(i, j);
    FilterStep s = f.Push(col, 1.0);
    streamed[j] = s.now;
    if (s.revised) streamed[static_cast<size_t>(s.revised->step)] = *s.revised;
  }
  for (size_t j = 0; j < 30; ++j) {
    EXPECT_EQ(all[j].ref, streamed[j].ref);
    EXPECT_EQ(all[j].confidence, streamed[j].confidence);
  }
}

TEST(SequenceFilterTest, InvalidOptionsAreRejected) {
  FilterOptions o;
  EXPECT_OK(ValidateFilterOptions(o));
  o.velocities = {1.0, 0.9};
  EXPECT_FALSE(ValidateFilterOptions(o).ok());
  o = FilterOptions{};
  o.epsilon = 0.0;
  EXPECT_FALSE(ValidateFilterOptions(o).ok());
  o = FilterOptions{};
  o.lag = -1;
  EXPECT_FALSE(ValidateFilterOptions(o).ok());
  o = FilterOptions{};
  o.rho = 0.6;
  EXPECT_FALSE(ValidateFilterOptions(o).ok());
}

}  // namespace
}  // namespace deltamap::index
