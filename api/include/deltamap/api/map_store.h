// MapStore: maps of reference traverses, stored as reduced, L2-normalised
// descriptors in RocksDB with a search index each. The glue between index/
// (algorithms) and storage/ (bytes); it is the only component that knows what
// a map is.
//
// Visibility: every change to a map (commit of a traverse, deletion of a
// traverse, positions) becomes visible through one atomic WriteBatch that
// bumps the map's generation. Vectors of a traverse being committed are
// written first under a traverse id no committed record references, so they
// are invisible until that batch lands; after a crash they are orphans and
// are removed at Open(). Readers take a shared_ptr<const MapSnapshot> and
// search lock-free; a commit or rebuild builds a new snapshot and swaps it
// in, so searches in flight keep the old one.
//
// Thread safety: all methods are safe to call concurrently. Writes to one map
// are serialised; different maps proceed in parallel.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "deltamap/base/status.h"
#include "deltamap/index/descriptors.h"
#include "deltamap/index/matrix.h"
#include "deltamap/index/nn_index.h"
#include "deltamap/index/pca.h"

namespace deltamap::api {

enum class IndexChoice { kAuto, kExact, kFlann };
enum class MapState { kEmpty, kIngesting, kBuilding, kReady, kFailed };
const char* MapStateName(MapState s);
const char* IndexChoiceName(IndexChoice c);
Result<IndexChoice> ParseIndexChoice(const std::string& s);

struct MapConfig {
  uint32_t dim = 0;  // input descriptor dimension D (required)
  index::DescriptorOp descriptor = index::DescriptorOp::kDelta;
  int delta_length = 4;         // L, even. Default: 4 (best measured on Nordland with SeqMatch)
  int pca_components = 128;     // k; 0 = no PCA. Capped at min(D, reference sample rows)
  int seqmatch_length = 10;     // default Ls for sessions and batch match
  IndexChoice index = IndexChoice::kAuto;  // auto: exact up to exact_max_rows, else FLANN k-means
  index::IndexOptions flann;    // FLANN parameters (type is set from `index`)
  bool operator==(const MapConfig& o) const;
};
Status ValidateMapConfig(const MapConfig& c);

struct TraverseInfo {
  uint32_t id = 0;
  std::string name;
  uint64_t frames = 0;        // raw frames uploaded
  int64_t first_centre = 0;   // frame index of row 0
  uint64_t rows = 0;          // stored vectors
  uint64_t row_offset = 0;    // first row of this traverse in the map's index
  bool has_positions = false;
  bool has_frame_ids = false;
};

// One immutable generation of a map, ready to search.
struct MapSnapshot {
  std::string name;
  uint32_t id = 0;
  MapConfig config;
  uint64_t generation = 0;
  uint32_t stored_dim = 0;  // k, or D without PCA
  std::vector<TraverseInfo> traverses;
  std::shared_ptr<const index::Pca> pca;        // null without PCA
  std::shared_ptr<const index::NnIndex> index;  // null when the map has no traverse
  std::vector<int64_t> segment_starts;          // row offset of each traverse
  std::vector<std::vector<double>> positions;   // per traverse: frames x 2, or empty
  std::vector<std::vector<double>> frame_ids;   // per traverse: one external id / timestamp per frame, or empty
  index::IndexOptions index_options;            // resolved type and parameters

  // Traverse index and frame number of an index row. REQUIRES row < total rows.
  std::pair<size_t, int64_t> Locate(uint64_t row) const;
  uint64_t rows() const { return index ? index->size() : 0; }
};

struct MapStatus {
  std::string name;
  MapState state = MapState::kEmpty;
  double progress = 0.0;  // of the running build, 0..1
  std::string phase;      // of the running build: "pca", "project", "index", "commit"
  std::string message;    // why the map failed, or the last event
  uint64_t generation = 0;
  uint64_t frames = 0;    // stored rows over all traverses
  std::vector<TraverseInfo> traverses;
  MapConfig config;
  uint32_t stored_dim = 0;
  double explained_variance = 0.0;
  std::string index_description;
  // Traverses being uploaded: name and contiguous frames staged from offset 0.
  std::vector<std::pair<std::string, uint64_t>> staging;
};

struct ChunkResult {
  bool duplicate = false;   // this exact chunk was already stored
  uint64_t offset = 0;
  uint64_t rows = 0;
  uint64_t contiguous = 0;  // frames staged without a gap from offset 0
};

struct MapStoreOptions {
  std::string path;
  bool sync = true;  // fsync commit batches
  // Events ("index_rebuilt", "orphans_removed", "map_failed", ...) with a detail line.
  std::function<void(const std::string& event, const std::string& map, const std::string& detail)> log;
  // Descriptors sampled for the PCA fit of a large traverse: 256 rows per
  // component at k = 128, half the fit cost of 65,536. Default: 32768.
  size_t pca_sample_rows = 32768;
  size_t write_batch_rows = 8192;   // vectors per staging-free write batch
  size_t exact_max_rows = 100000;   // IndexChoice::kAuto uses exact search up to this many rows
  uint64_t max_chunk_rows = 1u << 20;
};

using ProgressFn = std::function<void(const std::string& phase, double fraction)>;

class MapStore {
 public:
  static Result<std::unique_ptr<MapStore>> Open(const MapStoreOptions& opts);
  ~MapStore();

  // Creates a map. *created is false when a map with the same config exists
  // (no change); a different config is kAlreadyExists.
  Status CreateMap(const std::string& name, const MapConfig& config, bool* created);
  Status DeleteMap(const std::string& name);

  // Stages raw frames [offset, offset + rows) of a traverse being uploaded.
  // A chunk identical to one already stored at that offset is acknowledged
  // without storing it again; a different or overlapping one is
  // kFailedPrecondition. Frames must be finite and of the map's dim.
  Result<ChunkResult> PutChunk(const std::string& map, const std::string& traverse, uint64_t offset,
                               index::MatrixView frames);
  // Turns the staged frames (which must cover [0, N) without gaps) into a
  // committed traverse: descriptors with the window carried across chunks,
  // the PCA (fitted on the map's first traverse), projection, normalisation,
  // vectors, index; then one atomic batch publishes the new generation and
  // clears staging. Blocks until done; progress is reported through `progress`
  // and MapStatus.
  Result<MapStatus> Commit(const std::string& map, const std::string& traverse, const ProgressFn& progress = {});
  Status DeleteTraverse(const std::string& map, const std::string& traverse);
  // N x 2 positions (x, y or lat, lon) of a committed traverse, N = its frames.
  Status PutPositions(const std::string& map, const std::string& traverse, std::vector<double> xy);
  // One external frame id or timestamp per frame (float64: integers up to
  // 2^53 are exact) of a committed traverse.
  Status PutFrameIds(const std::string& map, const std::string& traverse, std::vector<double> ids);

  // The serving generation, or null (unknown map, failed, or nothing committed).
  std::shared_ptr<const MapSnapshot> Snapshot(const std::string& map) const;
  Result<MapStatus> GetStatus(const std::string& map) const;
  std::vector<MapStatus> List() const;

  // Consistent copy of the whole store into `dir`; MapStore::Open(dir) restores it.
  Status Backup(const std::string& dir);
  Status Close();

  struct Impl;  // defined in map_store.cc

 private:
  MapStore();
  std::unique_ptr<Impl> impl_;
};

}  // namespace deltamap::api
