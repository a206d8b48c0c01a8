// Staging of traverses being uploaded: the chunk value codec, the manifest
// (offset -> rows and hash of every staged chunk), the pure checks a new
// chunk must pass, and a reader that visits staged chunks in offset order.
// Layout in docs/storage_format.md: staging chunks in the staging column
// family, manifest entries in meta.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "deltamap/base/status.h"
#include "deltamap/index/matrix.h"
#include "deltamap/storage/kv_store.h"

namespace deltamap::api {

struct ChunkMeta {
  uint64_t rows = 0;
  uint64_t hash = 0;  // Hash64 of the float32 payload
};
using Manifest = std::map<uint64_t, ChunkMeta>;  // offset -> chunk

// Frames staged without a gap from offset 0, and all frames staged.
uint64_t Contiguous(const Manifest& m);
uint64_t StagedRows(const Manifest& m);

// Chunk value: be32 rows, be32 dim, be64 Hash64(payload), float32 payload.
std::string EncodeChunk(index::MatrixView m, uint64_t* hash);
// kCorruption on a short value, a wrong shape or a hash mismatch.
Status DecodeChunk(std::string_view value, uint32_t dim, index::Matrix* out);

// Manifest value: be32 rows, be64 hash.
std::string EncodeManifestValue(const ChunkMeta& c);
std::optional<ChunkMeta> DecodeManifestValue(std::string_view v);

// Whether a chunk of `rows` frames with `hash` may be staged at `offset`:
// Ok with *duplicate = true when the same chunk is already there;
// kFailedPrecondition when a different chunk is at that offset or the
// chunk overlaps a staged one.
Status CheckChunkFits(const Manifest& m, uint64_t offset, uint64_t rows, uint64_t hash, bool* duplicate);

// Reads a traverse's staged chunks, in offset order, through one reusable
// buffer. The manifest and the store must outlive the reader.
class ChunkReader {
 public:
  ChunkReader(const storage::KvStore& kv, uint32_t map_id, std::string traverse, uint32_t dim, const Manifest& manifest)
      : kv_(kv), map_id_(map_id), traverse_(std::move(traverse)), dim_(dim), manifest_(manifest) {}
  using Visit = std::function<Status(uint64_t offset, const index::Matrix& chunk)>;
  // Every chunk, or only those at the offsets in *only (sorted), if given.
  // kCorruption when a manifest entry has no chunk or the chunk is damaged.
  Status ForEach(const Visit& fn, const std::vector<uint64_t>* only = nullptr) const;

 private:
  const storage::KvStore& kv_;
  uint32_t map_id_;
  std::string traverse_;
  uint32_t dim_;
  const Manifest& manifest_;
};

}  // namespace deltamap::api
