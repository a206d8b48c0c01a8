#include "deltamap/index/synthetic.h"

#include <cmath>
#include <numbers>
#include <random>

namespace deltamap::index {
namespace {

// OU route on an integer grid 0..m-1, each row dim floats.
FloatBuffer MakeRoute(size_t m, size_t dim, double rho, std::mt19937_64& rng) {
  std::normal_distribution<float> g(0.0f, 1.0f);
  FloatBuffer p(m * dim);
  const float innov = static_cast<float>(std::sqrt(1.0 - rho * rho));
  for (size_t c = 0; c < dim; ++c) p[c] = g(rng);
  for (size_t i = 1; i < m; ++i) {
    for (size_t c = 0; c < dim; ++c) {
      p[i * dim + c] = static_cast<float>(rho) * p[(i - 1) * dim + c] + innov * g(rng);
    }
  }
  return p;
}

void RouteAt(const FloatBuffer& p, size_t m, size_t dim, double s, float* out) {
  if (s < 0) s = 0;
  if (s > static_cast<double>(m - 1)) s = static_cast<double>(m - 1);
  const size_t i0 = static_cast<size_t>(std::floor(s));
  const size_t i1 = std::min(i0 + 1, m - 1);
  const float w = static_cast<float>(s - static_cast<double>(i0));
  for (size_t c = 0; c < dim; ++c) out[c] = (1 - w) * p[i0 * dim + c] + w * p[i1 * dim + c];
}

}  // namespace

SyntheticPair MakeSyntheticPair(const SyntheticOptions& o) {
  std::mt19937_64 rng(o.seed);
  std::normal_distribution<float> g(0.0f, 1.0f);
  const size_t m = o.reference_frames, d = o.dim;
  FloatBuffer route = MakeRoute(m, d, o.correlation, rng);
  if (o.spectrum_decay != 0.0) {
    std::vector<float> sc(d);
    for (size_t k = 0; k < d; ++k)
      sc[k] = static_cast<float>(std::pow(1.0 + static_cast<double>(k), -o.spectrum_decay));
    for (size_t i = 0; i < m; ++i)
      for (size_t k = 0; k < d; ++k) route[i * d + k] *= sc[k];
  }
  std::vector<float> b(d), c(d), gain(d);
  for (size_t k = 0; k < d; ++k) {
    b[k] = static_cast<float>(o.appearance) * g(rng);
    c[k] = static_cast<float>(o.offset) * g(rng);
    gain[k] = 1.0f + static_cast<float>(o.gain_spread) * g(rng);
  }
  SyntheticPair out;
  out.reference = Matrix(m, d);
  for (size_t i = 0; i < m; ++i) {
    float* r = out.reference.row(i);
    for (size_t k = 0; k < d; ++k) r[k] = b[k] + route[i * d + k] + static_cast<float>(o.ref_noise) * g(rng);
    out.reference_xy.push_back(static_cast<double>(i) * o.frame_spacing_m);
    out.reference_xy.push_back(0.0);
  }
  // Query positions: speed varies sinusoidally between speed_min and speed_max.
  std::vector<double> pos;
  double s = 0.0;
  const double mid = 0.5 * (o.speed_min + o.speed_max), amp = 0.5 * (o.speed_max - o.speed_min);
  for (size_t j = 0; s <= static_cast<double>(m - 1); ++j) {
    pos.push_back(s);
    s += mid + amp * std::sin(2.0 * std::numbers::pi * static_cast<double>(j) / o.speed_period);
  }
  out.query = Matrix(pos.size(), d);
  std::vector<float> p(d);
  for (size_t j = 0; j < pos.size(); ++j) {
    RouteAt(route, m, d, pos[j], p.data());
    float* q = out.query.row(j);
    for (size_t k = 0; k < d; ++k) {
      q[k] = gain[k] * (b[k] + p[k]) + c[k] + static_cast<float>(o.query_noise) * g(rng);
    }
    out.ground_truth.push_back(static_cast<int64_t>(std::lround(pos[j])));
    out.query_xy.push_back(pos[j] * o.frame_spacing_m);
    out.query_xy.push_back(0.0);
  }
  return out;
}

Matrix MakeSyntheticTraverse(size_t n, size_t dim, double correlation, uint64_t seed) {
  std::mt19937_64 rng(seed);
  return Matrix(n, dim, MakeRoute(n, dim, correlation, rng));
}

}  // namespace deltamap::index
