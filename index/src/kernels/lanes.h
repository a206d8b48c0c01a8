// Fixed-order reductions shared by the kernels that must give the same bits
// on every path (the row-stable projection, SeqMatch's exact scoring). In an
// anonymous namespace on purpose: the per-ISA kernel libraries compile it
// with their own flags, and no two copies may ever be merged.
#pragma once

namespace {

// Sums acc[0 .. lanes) pairwise (lanes a power of two) into acc[0].
inline float ReduceLanes(float* acc, long lanes) {
  for (long w = lanes / 2; w >= 1; w /= 2) {
    for (long l = 0; l < w; ++l) acc[l] += acc[l + w];
  }
  return acc[0];
}

// Dot product with 16 interleaved float partial sums reduced pairwise:
// vectorisable, and a fixed order, so every caller gets the same bits
// whatever the compiler unrolls (SeqMatch's exact scoring, the sparse filter).
inline float DotLanes(const float* a, const float* b, unsigned long dim) {
  constexpr unsigned long kLanes = 16;
  float acc[kLanes] = {};
  const unsigned long full = dim / kLanes * kLanes;
  for (unsigned long t = 0; t < full; t += kLanes) {
    for (unsigned long l = 0; l < kLanes; ++l) acc[l] += a[t + l] * b[t + l];
  }
  for (unsigned long t = full; t < dim; ++t) acc[t - full] += a[t] * b[t];
  return ReduceLanes(acc, static_cast<long>(kLanes));
}

}  // namespace
