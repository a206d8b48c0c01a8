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
