// Internal helpers shared by the index implementations.
#pragma once

#include <memory>

#include "deltamap/index/nn_index.h"

namespace deltamap::index {

Status CheckSearchArgs(const NnIndex& index, MatrixView q, size_t k);
void PrepareNeighbors(size_t queries, size_t k, Neighbors* out);
std::unique_ptr<NnIndex> MakeExactIndex(Matrix normalised);
// Defined in flann_index.cc, the only file that includes FLANN.
Result<std::unique_ptr<NnIndex>> MakeFlannIndex(Matrix normalised, const IndexOptions& opts);

}  // namespace deltamap::index
