// Internal: C = A * B^T for row-major float matrices, the one GEMM shape the
// index needs (cosine similarities of L2-normalised rows). Dispatches at run
// time to an AVX-512 or AVX2/FMA build of the same Eigen code when the CPU
// supports it (kernels/gemm_simd.cc, built once per ISA as a hidden-visibility
// shared library, so its Eigen instantiations never mix with the portable
// ones), else to the portable one.
#pragma once

#include <cstddef>

#include "deltamap/index/matrix.h"

namespace deltamap::index {

// c has a.rows() x b.rows() entries with row stride ldc.
// REQUIRES: a.dim() == b.dim(). Safe to call concurrently.
void SgemmNT(MatrixView a, MatrixView b, float* c, size_t ldc);
// The same product with each output row a function of its input row alone
// (bit-identical for any batch size or position); slower than SgemmNT for
// large batches.
void SgemmNTRowStable(MatrixView a, MatrixView b, float* c, size_t ldc);

// General form: C = beta * C + op(A) * op(B), op = transpose when ta / tb.
// A and B are row-major views; C has row stride ldc.
void Sgemm(bool ta, bool tb, float beta, MatrixView a, MatrixView b, float* c, size_t ldc);

// "avx2-fma" or "portable": which kernel SgemmNT uses on this machine.
const char* GemmKernelName();

}  // namespace deltamap::index
