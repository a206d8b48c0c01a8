// Internal helpers shared by the index implementations.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include "deltamap/index/nn_index.h"

namespace deltamap::index {

Status CheckSearchArgs(const NnIndex& index, MatrixView q, size_t k);
void PrepareNeighbors(size_t queries, size_t k, Neighbors* out);
std::unique_ptr<NnIndex> MakeExactIndex(Matrix normalised);
// Defined in flann_index.cc, the only file that includes FLANN.
Result<std::unique_ptr<NnIndex>> MakeFlannIndex(Matrix normalised, const IndexOptions& opts);
// `version` is the blob's: 1 for one FLANN index, 2 for a shard table.
Result<std::unique_ptr<NnIndex>> LoadFlannIndex(Matrix normalised, const IndexOptions& opts, std::string_view payload,
                                                uint32_t version);

// The blob header shared by every index type.
struct BlobHeader {
  uint32_t version = 1;  // 1: one index; 2: FLANN shards (the payload starts with their table)
  uint32_t type = 0;
  int32_t branching = 0, iterations = 0, trees = 0;
  uint64_t rows = 0, dim = 0;
  uint32_t fingerprint = 0;
};
std::string EncodeBlob(const BlobHeader& h, std::string_view payload);
// Validates magic, versions, header CRC, payload length and CRC; returns the payload.
Result<std::string_view> DecodeBlob(std::string_view blob, BlobHeader* h);
BlobHeader HeaderFor(const NnIndex& index, const IndexOptions& opts);
const char* FlannVersion();

}  // namespace deltamap::index
