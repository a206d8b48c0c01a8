// The RocksDB key layout of the map store: every key deltamap writes is built
// here and every key it reads back is parsed here, nowhere else. The layout
// is docs/storage_format.md ("Keys and values"); keys_test checks the
// examples printed there against these functions byte for byte.
//
// Integers in keys are big-endian and fixed-width, so byte order equals
// numeric order (a traverse's vectors iterate in frame order). `map` and
// `traverse` are the u32 ids the map record assigns; names appear only in
// map record keys and in staging keys (a traverse has no id until it is
// committed). Pure functions, no state; safe from any thread.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace deltamap::storage {

// Big-endian fixed-width encodings.
void AppendBe32(std::string* out, uint32_t v);
void AppendBe64(std::string* out, uint64_t v);
uint32_t ReadBe32(const char* p);  // REQUIRES: 4 readable bytes
uint64_t ReadBe64(const char* p);  // REQUIRES: 8 readable bytes

// What a blob key holds (the byte after the map id in the blobs family).
enum class BlobKind : char {
  kPca = 'P',        // the map's PCA model, traverse id 0
  kIndex = 'I',      // the map's index blob, traverse id 0
  kPositions = 'X',  // float64[frames][2] of one traverse
  kFrameIds = 'F',   // float64[frames] of one traverse
};

namespace keys {

// meta: 'M' name -> the map record.
std::string MapRecord(std::string_view map_name);
std::string MapRecordBegin();  // first key of the 'M' range
std::string MapRecordEnd();    // end of the 'M' range
// The map name of a map record key; nullopt for any other key.
std::optional<std::string_view> ParseMapRecord(std::string_view key);

// meta (the catalog's database): 'D' be32(id) -> the name of a deleted map:
// its tombstone, so a backup can say which maps it lacks on purpose.
std::string Tombstone(uint32_t map_id);
std::string TombstoneBegin();
std::string TombstoneEnd();
std::optional<uint32_t> ParseTombstone(std::string_view key);

// meta: 'C' name -> a counter (be32).
std::string Counter(std::string_view name);
inline constexpr std::string_view kNextMapId = "next_map_id";

// meta: 'S' be32(map) u8(len) traverse be64(offset) -> staging manifest entry.
std::string Manifest(uint32_t map, std::string_view traverse, uint64_t offset);
std::string ManifestOfTraverse(uint32_t map, std::string_view traverse);  // prefix
std::string ManifestOfMap(uint32_t map);                                  // prefix
std::string ManifestBegin();                                              // first key of every map's manifests
std::string ManifestEnd();                                                // end of that range
struct ManifestKey {
  uint32_t map = 0;
  std::string traverse;
  uint64_t offset = 0;
};
std::optional<ManifestKey> ParseManifest(std::string_view key);

// vectors: be32(map) be32(traverse) be64(first row) -> float32[n][k], the
// rows [first row, + n) of the traverse (n >= 1; n = 1 before blocked records).
std::string Vector(uint32_t map, uint32_t traverse, uint64_t row);
std::string VectorsOfTraverse(uint32_t map, uint32_t traverse);  // prefix
std::string VectorsOfMap(uint32_t map);                          // prefix
struct VectorKey {
  uint32_t map = 0;
  uint32_t traverse = 0;
  uint64_t row = 0;
};
std::optional<VectorKey> ParseVector(std::string_view key);

// blobs: be32(map) kind be32(traverse) -> blob bytes.
std::string Blob(uint32_t map, BlobKind kind, uint32_t traverse = 0);
std::string BlobsOfMap(uint32_t map);  // prefix

// staging: no keys since format 2 (chunk payloads live in staging files,
// api/src/staging.h); the column family stays, empty, so every database has
// the same set.

// The smallest key greater than every key with this prefix ("" = no bound).
std::string PrefixEnd(std::string prefix);

}  // namespace keys
}  // namespace deltamap::storage
