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

}  // namespace
