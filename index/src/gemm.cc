#include "gemm.h"

#include <omp.h>

#include <algorithm>
#include <cstdlib>
#include <string>

#include "kernels/gemm_kernel.inc"

#ifdef DELTAMAP_HAVE_AVX2_KERNEL
extern "C" void deltamap_sgemm_nt_avx2(const float* a, long m, long lda, const float* b, long n, long ldb, long k,
                                       float* c, long ldc);
extern "C" void deltamap_set_threads_avx2(int threads);
extern "C" void deltamap_sgemm_nt_avx512(const float* a, long m, long lda, const float* b, long n, long ldb, long k,
                                         float* c, long ldc);
extern "C" void deltamap_set_threads_avx512(int threads);
extern "C" void deltamap_sgemm_nt_stable_avx2(const float* a, long m, long lda, const float* b, long n, long ldb,
                                              long k, float* c, long ldc);
extern "C" void deltamap_sgemm_nt_stable_avx512(const float* a, long m, long lda, const float* b, long n, long ldb,
                                                long k, float* c, long ldc);
extern "C" void deltamap_sgemm_general_avx2(int, int, float, const float*, long, long, long, const float*, long, long,
                                            long, float*, long);
extern "C" void deltamap_sgemm_general_avx512(int, int, float, const float*, long, long, long, const float*, long, long,
                                              long, float*, long);
#endif

namespace deltamap::index {
namespace {
enum class Kernel { kPortable, kAvx2, kAvx512 };

Kernel Detect() {
#ifdef DELTAMAP_HAVE_AVX2_KERNEL
  if (const char* f = std::getenv("DELTAMAP_GEMM_KERNEL")) {  // for benchmarks: portable|avx2|avx512
    const std::string s = f;
    if (s == "portable") return Kernel::kPortable;
    if (s == "avx2") return Kernel::kAvx2;
  }
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512vl") &&
      __builtin_cpu_supports("fma")) {
    return Kernel::kAvx512;
  }
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) return Kernel::kAvx2;
#endif
  return Kernel::kPortable;
}

Kernel Active() {
  static const Kernel k = Detect();
  return k;
}
}  // namespace

void SetGemmThreads(int threads) {
  if (threads <= 0) return;
  Eigen::setNbThreads(threads);
#ifdef DELTAMAP_HAVE_AVX2_KERNEL
  deltamap_set_threads_avx2(threads);
  deltamap_set_threads_avx512(threads);
#endif
}

const char* GemmKernelName() {
  switch (Active()) {
    case Kernel::kAvx512: return "avx512";
    case Kernel::kAvx2: return "avx2-fma";
    default: return "portable";
  }
}

namespace {

using NtKernel = void (*)(const float*, long, long, const float*, long, long, long, float*, long);

NtKernel ActiveNt() {
#ifdef DELTAMAP_HAVE_AVX2_KERNEL
  const Kernel kernel = Active();
  if (kernel == Kernel::kAvx512) return deltamap_sgemm_nt_avx512;
  if (kernel == Kernel::kAvx2) return deltamap_sgemm_nt_avx2;
#endif
  return &GemmBody;
}

// Multiply-adds below which a product runs on the calling thread alone.
constexpr double kParallelMacs = double(1 << 26);

// DELTAMAP_GEMM_SPLIT=even: Eigen's own even split instead of the blocks
// below (the baseline of the contention benchmarks).
bool EvenSplit() {
  static const bool even = [] {
    const char* v = std::getenv("DELTAMAP_GEMM_SPLIT");
    return v && std::string(v) == "even";
  }();
  return even;
}

}  // namespace

// A large product is cut into blocks of output rows (or columns, when B is
// the taller), about four per thread, that the OpenMP threads take one at a
// time. A thread slowed by another process on its core then takes fewer
// blocks, where an evenly split product (Eigen's own threading) makes every
// thread wait for the slowest: with one CPU hog beside it, a product split
// in two halves takes twice as long. Each block runs the kernel on one
// thread (Eigen does not nest parallel regions). A block's results do not
// depend on which thread ran it, so they are the same from run to run.
void SgemmNT(MatrixView a, MatrixView b, float* c, size_t ldc) {
  assert(a.dim() == b.dim());
  if (a.rows() == 0 || b.rows() == 0) return;
  const NtKernel fn = ActiveNt();
  const long m = static_cast<long>(a.rows()), n = static_cast<long>(b.rows()), k = static_cast<long>(a.dim());
  const long lda = static_cast<long>(a.stride()), ldb = static_cast<long>(b.stride()), ldcl = static_cast<long>(ldc);
  const int threads = omp_get_max_threads();
  if (threads <= 1 || omp_in_parallel() || EvenSplit() || double(m) * double(n) * double(k) < kParallelMacs) {
    fn(a.data(), m, lda, b.data(), n, ldb, k, c, ldcl);
    return;
  }
  const bool by_rows = m >= n;
  const long rows = by_rows ? m : n;
  const long block = std::max<long>(64, (rows / (4L * threads) + 15) / 16 * 16);
  const long blocks = (rows + block - 1) / block;
#pragma omp parallel for schedule(dynamic, 1)
  for (long i = 0; i < blocks; ++i) {
    const long r0 = i * block, nr = std::min(block, rows - r0);
    if (by_rows) {
      fn(a.data() + r0 * lda, nr, lda, b.data(), n, ldb, k, c + r0 * ldcl, ldcl);
    } else {
      fn(a.data(), m, lda, b.data() + r0 * ldb, nr, ldb, k, c + r0, ldcl);
    }
  }
}

void SgemmNTRowStable(MatrixView a, MatrixView b, float* c, size_t ldc) {
  assert(a.dim() == b.dim());
  if (a.rows() == 0 || b.rows() == 0) return;
  auto fn = &RowStableBody;
#ifdef DELTAMAP_HAVE_AVX2_KERNEL
  const Kernel kernel = Active();
  if (kernel == Kernel::kAvx512) fn = deltamap_sgemm_nt_stable_avx512;
  if (kernel == Kernel::kAvx2) fn = deltamap_sgemm_nt_stable_avx2;
#endif
  fn(a.data(), static_cast<long>(a.rows()), static_cast<long>(a.stride()), b.data(), static_cast<long>(b.rows()),
     static_cast<long>(b.stride()), static_cast<long>(a.dim()), c, static_cast<long>(ldc));
}

void Sgemm(bool ta, bool tb, float beta, MatrixView a, MatrixView b, float* c, size_t ldc) {
  const long ar = static_cast<long>(a.rows()), ac = static_cast<long>(a.dim());
  const long br = static_cast<long>(b.rows()), bc = static_cast<long>(b.dim());
  assert((ta ? ar : ac) == (tb ? bc : br));
#ifdef DELTAMAP_HAVE_AVX2_KERNEL
  const Kernel kernel = Active();
  if (kernel != Kernel::kPortable) {
    auto fn = kernel == Kernel::kAvx512 ? deltamap_sgemm_general_avx512 : deltamap_sgemm_general_avx2;
    fn(ta, tb, beta, a.data(), ar, ac, static_cast<long>(a.stride()), b.data(), br, bc, static_cast<long>(b.stride()),
       c, static_cast<long>(ldc));
    return;
  }
#endif
  GemmGeneral(ta, tb, beta, a.data(), ar, ac, static_cast<long>(a.stride()), b.data(), br, bc,
              static_cast<long>(b.stride()), c, static_cast<long>(ldc));
}

}  // namespace deltamap::index
