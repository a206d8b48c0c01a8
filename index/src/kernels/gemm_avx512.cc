// Built with -mavx512f -mavx512dq -mavx512vl -mfma into a shared library with hidden visibility; only
// the C entry point below is exported.
#include "gemm_kernel.inc"

extern "C" __attribute__((visibility("default"))) void deltamap_sgemm_nt_avx512(
    const float* a, long m, long lda, const float* b, long n, long ldb, long k, float* c, long ldc) {
  GemmBody(a, m, lda, b, n, ldb, k, c, ldc);
}

extern "C" __attribute__((visibility("default"))) void deltamap_set_threads_avx512(int threads) {
  Eigen::setNbThreads(threads);
}

extern "C" __attribute__((visibility("default"))) void deltamap_sgemm_general_avx512(
    int ta, int tb, float beta, const float* a, long a_rows, long a_cols, long lda, const float* b, long b_rows,
    long b_cols, long ldb, float* c, long ldc) {
  GemmGeneral(ta, tb, beta, a, a_rows, a_cols, lda, b, b_rows, b_cols, ldb, c, ldc);
}
