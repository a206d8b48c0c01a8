// The GEMM kernel entry points for one ISA. Compiled once per ISA into its own
// shared library (index/CMakeLists.txt), with hidden visibility and
// DELTAMAP_ISA set to the suffix (avx2, avx512); only these C entry points
// are exported.
#include "gemm_kernel.inc"

#define DELTAMAP_CAT_(a, b) a##b
#define DELTAMAP_CAT(a, b) DELTAMAP_CAT_(a, b)
#define DELTAMAP_EXPORT extern "C" __attribute__((visibility("default")))

DELTAMAP_EXPORT void DELTAMAP_CAT(deltamap_sgemm_nt_, DELTAMAP_ISA)(const float* a, long m, long lda, const float* b,
                                                                    long n, long ldb, long k, float* c, long ldc) {
  GemmBody(a, m, lda, b, n, ldb, k, c, ldc);
}

DELTAMAP_EXPORT void DELTAMAP_CAT(deltamap_set_threads_, DELTAMAP_ISA)(int threads) { Eigen::setNbThreads(threads); }

DELTAMAP_EXPORT void DELTAMAP_CAT(deltamap_sgemm_general_, DELTAMAP_ISA)(int ta, int tb, float beta, const float* a,
                                                                         long a_rows, long a_cols, long lda,
                                                                         const float* b, long b_rows, long b_cols,
                                                                         long ldb, float* c, long ldc) {
  GemmGeneral(ta, tb, beta, a, a_rows, a_cols, lda, b, b_rows, b_cols, ldb, c, ldc);
}

DELTAMAP_EXPORT void DELTAMAP_CAT(deltamap_sgemm_nt_stable_, DELTAMAP_ISA)(const float* a, long m, long lda,
                                                                           const float* b, long n, long ldb, long k,
                                                                           float* c, long ldc) {
  RowStableBody(a, m, lda, b, n, ldb, k, c, ldc);
}
