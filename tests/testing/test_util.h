// Shared test helpers (header-only).
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "deltamap/base/status.h"
#include "deltamap/index/matrix.h"
#include "status_macros.h"

namespace deltamap::testing {

inline index::Matrix Column(const std::vector<float>& v) {
  index::Matrix m(v.size(), 1);
  for (size_t i = 0; i < v.size(); ++i) m.at(i, 0) = v[i];
  return m;
}

inline index::Matrix Gaussian(size_t rows, size_t dim, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> g;
  index::Matrix m(rows, dim);
  for (float& x : m.storage()) x = g(rng);
  return m;
}

}  // namespace deltamap::testing
