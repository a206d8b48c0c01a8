// SgemmNT's blocked parallel path (index/src/gemm.cc): products large enough
// to be cut into blocks, split by rows (A the taller) and by columns (B the
// taller), with an output stride wider than the product, against dot
// products in double; the same bits on every call; the padding untouched.
#include "gemm.h"

#include <gtest/gtest.h>
#include <omp.h>

#include <cmath>
#include <random>

#include "deltamap/index/matrix.h"

namespace deltamap::index {
namespace {

Matrix Random(size_t rows, size_t dim, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> g;
  Matrix m(rows, dim);
  for (size_t i = 0; i < rows * dim; ++i) m.data()[i] = g(rng);
  return m;
}

void ExpectProduct(size_t m, size_t n, size_t k) {
  const Matrix a = Random(m, k, 1), b = Random(n, k, 2);
  const size_t ldc = n + 3;  // a wider output row: the 3 extra floats must stay as they are
  std::vector<float> c(m * ldc, -7.0f), again(m * ldc, -7.0f);
  SgemmNT(a.view(), b.view(), c.data(), ldc);
  SgemmNT(a.view(), b.view(), again.data(), ldc);
  EXPECT_EQ(c, again) << "two calls gave different bits";
  size_t bad = 0;
  for (size_t i = 0; i < m; ++i) {
    for (size_t j = 0; j < n; ++j) {
      double want = 0;
      for (size_t t = 0; t < k; ++t) want += double(a.data()[i * k + t]) * double(b.data()[j * k + t]);
      bad += std::abs(c[i * ldc + j] - want) > 1e-3 * (1.0 + std::abs(want));
    }
    for (size_t j = n; j < ldc; ++j) bad += c[i * ldc + j] != -7.0f;
  }
  EXPECT_EQ(bad, 0u) << m << " x " << n << " x " << k;
}

TEST(GemmTest, BlockedProductsByRowsAndByColumnsEqualTheDotProducts) {
  const int threads = omp_get_max_threads();
  omp_set_num_threads(3);        // blocks, whatever the machine
  ExpectProduct(997, 401, 256);  // by rows: 102M multiply-adds, a ragged last block
  ExpectProduct(401, 997, 256);  // by columns
  ExpectProduct(50, 40, 64);     // below the threshold: one call
  omp_set_num_threads(threads);
}

}  // namespace
}  // namespace deltamap::index
