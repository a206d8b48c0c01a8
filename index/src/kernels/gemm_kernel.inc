// Shared body of the GEMM kernel; included by the portable and AVX2 builds.
#include <Eigen/Core>

#include "lanes.h"

namespace {
using RowMajorMap =
    Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>, 0, Eigen::OuterStride<>>;
using OutMap =
    Eigen::Map<Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>, 0, Eigen::OuterStride<>>;

inline void GemmBody(const float* a, long m, long lda, const float* b, long n, long ldb, long k, float* c, long ldc) {
  RowMajorMap A(a, m, k, Eigen::OuterStride<>(lda));
  RowMajorMap B(b, n, k, Eigen::OuterStride<>(ldb));
  OutMap C(c, m, n, Eigen::OuterStride<>(ldc));
  C.noalias() = A * B.transpose();
}
// C = beta * C + op(A) * op(B); A is a_rows x a_cols row-major (op = transpose
// when ta), likewise B.
inline void GemmGeneral(int ta, int tb, float beta, const float* a, long a_rows, long a_cols, long lda, const float* b,
                        long b_rows, long b_cols, long ldb, float* c, long ldc) {
  RowMajorMap A(a, a_rows, a_cols, Eigen::OuterStride<>(lda));
  RowMajorMap B(b, b_rows, b_cols, Eigen::OuterStride<>(ldb));
  const long m = ta ? a_cols : a_rows, n = tb ? b_rows : b_cols;
  OutMap C(c, m, n, Eigen::OuterStride<>(ldc));
  if (beta == 0.0f)
    C.setZero();
  else if (beta != 1.0f)
    C *= beta;
  if (!ta && !tb)
    C.noalias() += A * B;
  else if (ta && !tb)
    C.noalias() += A.transpose() * B;
  else if (!ta && tb)
    C.noalias() += A * B.transpose();
  else
    C.noalias() += A.transpose() * B.transpose();
}
// C = A * B^T where every element is one dot product of a row of A and a row
// of B, accumulated in a fixed order (64 interleaved partial sums, reduced
// pairwise): an output row depends only on its input row, bit for bit,
// whatever the batch around it. The streaming session path uses it so a
// vehicle's matches never depend on how it batched its frames.
inline void RowStableBody(const float* a, long m, long lda, const float* b, long n, long ldb, long k, float* c,
                          long ldc) {
  constexpr long kLanes = 64;
  const long full = k / kLanes * kLanes;
  // Four rows of B per pass share each load of A's row; every output is still
  // its own 64-lane accumulation in the same order, so blocking changes no bits.
  long j = 0;
  for (; j + 4 <= n; j += 4) {
    const float* b0 = b + j * ldb;
    const float* b1 = b0 + ldb;
    const float* b2 = b1 + ldb;
    const float* b3 = b2 + ldb;
    for (long i = 0; i < m; ++i) {
      const float* ai = a + i * lda;
      float acc0[kLanes] = {}, acc1[kLanes] = {}, acc2[kLanes] = {}, acc3[kLanes] = {};
      for (long t = 0; t < full; t += kLanes) {
        for (long l = 0; l < kLanes; ++l) {
          const float x = ai[t + l];
          acc0[l] += x * b0[t + l];
          acc1[l] += x * b1[t + l];
          acc2[l] += x * b2[t + l];
          acc3[l] += x * b3[t + l];
        }
      }
      for (long t = full; t < k; ++t) {
        acc0[t - full] += ai[t] * b0[t];
        acc1[t - full] += ai[t] * b1[t];
        acc2[t - full] += ai[t] * b2[t];
        acc3[t - full] += ai[t] * b3[t];
      }
      c[i * ldc + j] = ReduceLanes(acc0, kLanes);
      c[i * ldc + j + 1] = ReduceLanes(acc1, kLanes);
      c[i * ldc + j + 2] = ReduceLanes(acc2, kLanes);
      c[i * ldc + j + 3] = ReduceLanes(acc3, kLanes);
    }
  }
  for (; j < n; ++j) {
    const float* bj = b + j * ldb;
    for (long i = 0; i < m; ++i) {
      const float* ai = a + i * lda;
      float acc[kLanes] = {};
      for (long t = 0; t < full; t += kLanes) {
        for (long l = 0; l < kLanes; ++l) acc[l] += ai[t + l] * bj[t + l];
      }
      for (long t = full; t < k; ++t) acc[t - full] += ai[t] * bj[t];
      c[i * ldc + j] = ReduceLanes(acc, kLanes);
    }
  }
}
}  // namespace
