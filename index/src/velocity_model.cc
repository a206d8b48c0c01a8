#include "velocity_model.h"

#include <algorithm>
#include <array>

namespace deltamap::index::velocity {

std::vector<Segment> MakeSegments(size_t rows, std::span<const int64_t> starts) {
  const int64_t n = static_cast<int64_t>(rows);
  std::vector<int64_t> s{0};
  for (int64_t x : starts) {
    const int64_t c = std::clamp<int64_t>(x, 0, n);
    if (c > s.back()) s.push_back(c);
  }
  std::vector<Segment> out;
  for (size_t i = 0; i < s.size(); ++i) out.emplace_back(s[i], i + 1 < s.size() ? s[i + 1] : n);
  return out;
}

Segment SegmentOf(std::span<const Segment> segs, int64_t row) {
  auto it = std::upper_bound(segs.begin(), segs.end(), row, [](int64_t r, const Segment& s) { return r < s.first; });
  return *(it - 1);
}

void Shift(const double* src, size_t src_len, double v, double* dst, size_t dst_len) {
  const int64_t n = static_cast<int64_t>(std::floor(v)), len = static_cast<int64_t>(src_len);
  const double f = v - static_cast<double>(n);
  for (int64_t i = 0; i < static_cast<int64_t>(dst_len); ++i) {
    const int64_t s = i - n;
    double x = 0.0;
    if (s >= 0 && s < len) x += (1.0 - f) * src[s];
    if (s - 1 >= 0 && s - 1 < len) x += f * src[s - 1];
    dst[i] = x;
  }
}

void ShiftBack(const double* src, size_t len, double v, double* dst) {
  const int64_t n = static_cast<int64_t>(std::floor(v)), end = static_cast<int64_t>(len);
  const double f = v - static_cast<double>(n);
  for (int64_t i = 0; i < end; ++i) {
    double x = 0.0;
    if (i + n < end) x += (1.0 - f) * src[i + n];
    if (i + n + 1 < end) x += f * src[i + n + 1];
    dst[i] = x;
  }
}

void MixVelocities(const double* in, size_t K, size_t w, double rho, double* out) {
  std::fill(out, out + K * w, 0.0);
  for (size_t k = 0; k < K; ++k) {
    const double* src = in + k * w;
    const double keep = 1.0 - 2.0 * rho + (k == 0 ? rho : 0.0) + (k + 1 == K ? rho : 0.0);
    double* self = out + k * w;
    for (size_t i = 0; i < w; ++i) self[i] += keep * src[i];
    if (k > 0) {
      double* lo = out + (k - 1) * w;
      for (size_t i = 0; i < w; ++i) lo[i] += rho * src[i];
    }
    if (k + 1 < K) {
      double* hi = out + (k + 1) * w;
      for (size_t i = 0; i < w; ++i) hi[i] += rho * src[i];
    }
  }
}

namespace {

// The marginal of a band into p (its width), and each velocity's mass added
// to mass[k].
void MarginalOf(const Band& b, size_t K, double* p, double* mass) {
  std::fill(p, p + b.width, 0.0);
  for (size_t k = 0; k < K; ++k) {
    const double* a = b.a + k * b.stride;
    double m = 0.0;
    for (size_t i = 0; i < b.width; ++i) {
      p[i] += a[i];
      m += a[i];
    }
    mass[k] += m;
  }
}

}  // namespace

FilterEstimate EstimateOf(std::span<const Band> bands, const std::vector<double>& velocities, std::span<const Segment> segs,
                          int window, int64_t step, bool informative, std::vector<double>* marginal) {
  FilterEstimate e;
  e.step = step;
  e.informative = informative;
  const size_t K = velocities.size();
  size_t rows = 0;
  for (const Band& b : bands) rows += b.width;
  marginal->resize(rows);
  std::array<double, kMaxVelocities> mass{};  // ValidateFilterOptions: K <= 64
  double best = -1.0;
  size_t at = 0;
  for (const Band& b : bands) {
    double* p = marginal->data() + at;
    MarginalOf(b, K, p, mass.data());
    for (size_t i = 0; i < b.width; ++i) {
      if (p[i] > best) best = p[i], e.ref = b.lo + static_cast<int64_t>(i);
    }
    at += b.width;
  }
  double total = 0.0, vel = 0.0;
  for (size_t k = 0; k < K; ++k) {
    vel += velocities[k] * mass[k];
    total += mass[k];
  }
  if (!(total > 0.0) || e.ref < 0) {
    e.ref = -1;
    return e;
  }
  e.velocity = vel / total;
  const auto [sb, se] = SegmentOf(segs, e.ref);
  const int64_t lo = std::max(sb, e.ref - window), hi = std::min(se - 1, e.ref + window);
  double near = 0.0;
  at = 0;
  for (const Band& b : bands) {
    const int64_t blo = std::max(lo, b.lo), bhi = std::min(hi, b.lo + static_cast<int64_t>(b.width) - 1);
    for (int64_t r = blo; r <= bhi; ++r) near += (*marginal)[at + static_cast<size_t>(r - b.lo)];
    at += b.width;
  }
  e.confidence = std::clamp(near / total, 0.0, 1.0);
  return e;
}

}  // namespace deltamap::index::velocity
