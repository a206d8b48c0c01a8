#include "gemm.h"

#include "kernels/gemm_kernel.inc"

#ifdef DELTAMAP_HAVE_AVX2_KERNEL
extern "C" void deltamap_sgemm_nt_avx2(const float* a, long m, long lda, const float* b, long n, long ldb,
                                       long k, float* c, long ldc);
extern "C" void deltamap_set_threads_avx2(int threads);
#endif

namespace deltamap::index {
namespace {
bool UseAvx2() {
#ifdef DELTAMAP_HAVE_AVX2_KERNEL
  static const bool ok = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return ok;
#else
  return false;
#endif
}
}  // namespace

void SetGemmThreads(int threads) {
  if (threads <= 0) return;
  Eigen::setNbThreads(threads);
#ifdef DELTAMAP_HAVE_AVX2_KERNEL
  deltamap_set_threads_avx2(threads);
#endif
}

const char* GemmKernelName() { return UseAvx2() ? "avx2-fma" : "portable"; }

void SgemmNT(MatrixView a, MatrixView b, float* c, size_t ldc) {
  assert(a.dim() == b.dim());
  if (a.rows() == 0 || b.rows() == 0) return;
#ifdef DELTAMAP_HAVE_AVX2_KERNEL
  if (UseAvx2()) {
    deltamap_sgemm_nt_avx2(a.data(), static_cast<long>(a.rows()), static_cast<long>(a.stride()), b.data(),
                           static_cast<long>(b.rows()), static_cast<long>(b.stride()),
                           static_cast<long>(a.dim()), c, static_cast<long>(ldc));
    return;
  }
#endif
  GemmBody(a.data(), static_cast<long>(a.rows()), static_cast<long>(a.stride()), b.data(),
           static_cast<long>(b.rows()), static_cast<long>(b.stride()), static_cast<long>(a.dim()), c,
           static_cast<long>(ldc));
}

}  // namespace deltamap::index
