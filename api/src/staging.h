// Staging of traverses being uploaded: the manifest (offset -> rows, hash
// and file position of every staged chunk), the pure checks a new chunk must
// pass, the staging file a traverse's chunks are appended to, and a reader
// that visits staged chunks in offset order. Layout in
// docs/storage_format.md: the float32 payloads in
// <map dir>/staging/<traverse>.f32, written once (no WAL copy, no blob-file
// copy), manifest entries in the map database's meta family through its WAL.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "deltamap/api/map_types.h"
#include "deltamap/base/status.h"
#include "deltamap/index/matrix.h"

namespace deltamap::api {

struct ChunkMeta {
  uint64_t rows = 0;
  uint64_t hash = 0;  // Hash64 of the float32 payload
  uint64_t pos = 0;   // byte position of the payload in the traverse's staging file
};
using Manifest = std::map<uint64_t, ChunkMeta>;  // offset -> chunk

// Frames staged without a gap from offset 0, and all frames staged.
uint64_t Contiguous(const Manifest& m);
uint64_t StagedRows(const Manifest& m);

// Hash64 of a chunk's float32 payload (rows in order).
uint64_t ChunkHash(index::MatrixView m);

// The staging file of `traverse` in the map directory `map_dir`.
std::string StagingPath(const std::string& map_dir, const std::string& traverse);
// Appends the chunk's payload to the staging file (created with its
// directory if missing) and returns the byte position it starts at. Not
// fsynced: like the WAL entry that records it, it survives a crash of the
// process. A full disk is kInsufficientStorage.
Result<uint64_t> AppendChunk(const std::string& path, index::MatrixView m);

// Deletes a staging file (a missing one is fine).
void RemoveStagingFile(const std::string& path);
// Deletes the staging files under `map_dir` of traverses with no entry in
// `staging` (a crash between a publish or a deletion and the unlink);
// returns how many.
size_t RemoveOrphanStagingFiles(const std::string& map_dir, const std::map<std::string, Manifest>& staging);

// Manifest value: be32 rows, be64 hash, be64 file position.
std::string EncodeManifestValue(const ChunkMeta& c);
std::optional<ChunkMeta> DecodeManifestValue(std::string_view v);

// Whether a chunk of `rows` frames with `hash` may be staged at `offset`:
// Ok with *duplicate = true when the same chunk is already there;
// kFailedPrecondition when a different chunk is at that offset or the
// chunk overlaps a staged one.
Status CheckChunkFits(const Manifest& m, uint64_t offset, uint64_t rows, uint64_t hash, bool* duplicate);

// Ok when the staged frames of `traverse` can be committed under `cfg`:
// kFailedPrecondition for a gap (naming the first missing frame),
// kUnprocessable for fewer frames than the filter length.
Status CheckStagedFrames(const MapConfig& cfg, const std::string& traverse, const Manifest& manifest);

// Reads a traverse's staged chunks from its staging file, in offset order,
// through one reusable buffer. The manifest must outlive the reader.
class ChunkReader {
 public:
  ChunkReader(std::string path, uint32_t dim, const Manifest& manifest)
      : path_(std::move(path)), dim_(dim), manifest_(manifest) {}
  using Visit = std::function<Status(uint64_t offset, const index::Matrix& chunk)>;
  // Every chunk, or only those at the offsets in *only (sorted), if given.
  // kCorruption when the file is missing or short, or a chunk's hash differs.
  Status ForEach(const Visit& fn, const std::vector<uint64_t>* only = nullptr) const;

 private:
  std::string path_;
  uint32_t dim_;
  const Manifest& manifest_;
};

}  // namespace deltamap::api
