// Shared body of the GEMM kernel; included by the portable and AVX2 builds.
#include <Eigen/Core>

namespace {
using RowMajorMap = Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>, 0,
                               Eigen::OuterStride<>>;
using OutMap = Eigen::Map<Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>, 0,
                          Eigen::OuterStride<>>;

inline void GemmBody(const float* a, long m, long lda, const float* b, long n, long ldb, long k, float* c,
                     long ldc) {
  RowMajorMap A(a, m, k, Eigen::OuterStride<>(lda));
  RowMajorMap B(b, n, k, Eigen::OuterStride<>(ldb));
  OutMap C(c, m, n, Eigen::OuterStride<>(ldc));
  C.noalias() = A * B.transpose();
}
}  // namespace
