#include "deltamap/index/matrix.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <new>

#include <sys/mman.h>

namespace deltamap::index {

namespace internal {
namespace {
constexpr size_t kHuge = size_t{2} << 20;
constexpr size_t kLargeThreshold = size_t{4} << 20;
}  // namespace

void* AllocateLarge(size_t bytes) {
  if (bytes < kLargeThreshold) {
    void* p = std::malloc(bytes ? bytes : 1);
    if (!p) throw std::bad_alloc();
    return p;
  }
  const size_t rounded = (bytes + kHuge - 1) / kHuge * kHuge;
  void* p = std::aligned_alloc(kHuge, rounded);
  if (!p) throw std::bad_alloc();
#ifdef MADV_HUGEPAGE
  madvise(p, rounded, MADV_HUGEPAGE);  // advisory; failure is harmless
#endif
  return p;
}

void FreeLarge(void* p, size_t) { std::free(p); }
}  // namespace internal

Matrix Matrix::FromView(MatrixView v) {
  Matrix m(v.rows(), v.dim());
  for (size_t r = 0; r < v.rows(); ++r) std::copy(v.row(r), v.row(r) + v.dim(), m.row(r));
  return m;
}

int64_t FirstNonFiniteRow(MatrixView m) {
  for (size_t r = 0; r < m.rows(); ++r) {
    const float* p = m.row(r);
    for (size_t c = 0; c < m.dim(); ++c) {
      if (!std::isfinite(p[c])) return static_cast<int64_t>(r);
    }
  }
  return -1;
}

void NormalizeRow(float* p, size_t dim, float eps) {
  double ss = 0.0;
  for (size_t c = 0; c < dim; ++c) ss += static_cast<double>(p[c]) * p[c];
  const double norm = std::sqrt(ss);
  if (norm <= eps) return;
  // Already unit length (to float precision): leave the bytes alone, so
  // normalising stored vectors again is a no-op (index fingerprints rely on it).
  if (std::fabs(norm - 1.0) <= 2e-6) return;
  const float inv = static_cast<float>(1.0 / norm);
  for (size_t c = 0; c < dim; ++c) p[c] *= inv;
}

void NormalizeRows(Matrix* m, float eps) {
  for (size_t r = 0; r < m->rows(); ++r) NormalizeRow(m->row(r), m->dim(), eps);
}

Matrix NormalizedCopy(MatrixView v, float eps) {
  Matrix m = Matrix::FromView(v);
  NormalizeRows(&m, eps);
  return m;
}

}  // namespace deltamap::index
