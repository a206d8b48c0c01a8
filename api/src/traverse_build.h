// The commit of a staged traverse as named steps, free of the map store's
// locking: choose the PCA sample (a pure policy), fit the PCA (first
// traverse only), project every staged chunk into the map's space through
// one streaming encoder, build the index over the new generation, write the
// new vectors where no record points yet, publish in one atomic batch. The
// caller (MapStore::Commit) holds the map's write lock and swaps the result
// in. Durability order and crash behaviour: docs/storage_format.md, "Write
// protocol".
#pragma once

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "deltamap/api/map_store.h"
#include "deltamap/storage/kv_store.h"
#include "map_record.h"
#include "staging.h"

namespace deltamap::api {

// Offsets of the staged chunks whose descriptors form the PCA sample: whole
// chunks evenly spread over the traverse, enough for about `sample_rows`
// descriptors (a traverse of `out_rows` descriptors over the manifest's
// chunks), ascending and distinct.
std::vector<uint64_t> ChoosePcaSampleChunks(const Manifest& manifest, uint64_t out_rows, size_t sample_rows);

// Keeps at most `keep` of the first `filled` rows of *sample, evenly spaced,
// in place; returns the rows kept.
size_t ThinSample(index::Matrix* sample, size_t filled, size_t keep);

// Rows per stored vector record for vectors of dimension k: as many as fit in
// 256 KiB (512 at k = 128), at least one. One record per row cost 8.2 s of
// writes and most of the 6.2 s open of a 1M-frame map (docs/performance.md);
// readers accept any whole number of rows per record, so stores written one
// row per record load unchanged.
constexpr size_t kVectorRecordBytes = 256 * 1024;
inline uint64_t VectorRecordRows(size_t k) { return k ? std::max<uint64_t>(1, kVectorRecordBytes / (k * 4)) : 1; }

// What a commit starts from, read under the map's write lock.
struct BuildInput {
  std::string map, traverse;
  MapRecord record;                           // the committed record
  std::shared_ptr<const MapSnapshot> old;     // its served generation
  Manifest manifest;                          // the traverse's staged chunks, gap-free from 0
  std::string staging_path;                   // the traverse's staging file (staging.h)
  const std::atomic<bool>* cancel = nullptr;  // when set and true: stop at the next step (kUnavailable)
};

// The new generation, published (durable) but not yet served.
struct BuildOutput {
  MapRecord record;
  std::shared_ptr<const MapSnapshot> snapshot;
};

// Runs every step; `progress` gets (phase, fraction) with phases "pca",
// "project", "index", "commit". Leaves the previous generation intact on
// any error, and on cancellation (checked between steps, per staged chunk
// and per vector batch; never after the publish has started).
Result<BuildOutput> BuildTraverse(storage::KvStore& kv, const MapStoreOptions& opts, const BuildInput& in,
                                  const ProgressFn& progress);

// A generation without traverse `gone` (an index into in.record.traverses):
// index rebuilt from the served vectors, published with the range deletions
// of its data.
Result<BuildOutput> RemoveTraverse(storage::KvStore& kv, const MapStoreOptions& opts, const MapRecord& record,
                                   const std::shared_ptr<const MapSnapshot>& old, size_t gone);

}  // namespace deltamap::api
