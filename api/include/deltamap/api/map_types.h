// Value types of the map store: a map's configuration, its traverses, one
// immutable served generation (MapSnapshot) and its status. Plain values,
// no I/O; shared by the store, the sessions, the REST layer and the wire
// codec (deltamap/api/wire.h), so a client can decode what the server sends
// into the same structs.
//
// A MapSnapshot is assembled in exactly one place, MakeSnapshot(), which
// derives every field that follows from others (row offsets, segment
// starts, per-traverse attribute slots); once made it is shared read-only
// (shared_ptr<const MapSnapshot>) and is safe to read from any thread.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "deltamap/api/session_types.h"
#include "deltamap/base/status.h"
#include "deltamap/index/descriptors.h"
#include "deltamap/index/map_space.h"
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
  int delta_length = 4;                    // L, even. Default: 4 (best measured on Nordland with SeqMatch)
  int pca_components = 128;                // k; 0 = no PCA. Capped at min(D, reference sample rows)
  int seqmatch_length = 10;                // default Ls for sessions and batch match
  IndexChoice index = IndexChoice::kAuto;  // auto: exact up to exact_max_rows, else FLANN k-means
  index::IndexOptions flann;               // FLANN parameters (type is set from `index`)
  // Sessions' and batch matches' default sequence method. Default: filter
  // (dense up to SessionOptions::dense_filter_max_rows stored rows, sparse
  // above). Records written before maps had one decode as seqmatch.
  SequenceMethod sequence = SequenceMethod::kFilter;
  // Shrinkage whitening of the PCA components (a = 3), fitted with the PCA
  // on the first traverse. Needs a PCA. Default: false.
  bool whiten = false;
  bool operator==(const MapConfig& o) const;
};
Status ValidateMapConfig(const MapConfig& c);

struct TraverseInfo {
  uint32_t id = 0;
  std::string name;
  uint64_t frames = 0;       // raw frames uploaded
  int64_t first_centre = 0;  // frame index of row 0
  uint64_t rows = 0;         // stored vectors
  uint64_t row_offset = 0;   // first row of this traverse in the map's index
  bool has_positions = false;
  bool has_frame_ids = false;
  // Median norm of this traverse's map-space vectors before normalisation
  // (the filter's still-vehicle gate); 0 for traverses committed before it was kept.
  double delta_norm = 0.0;
  // CRC-32 (zlib's polynomial) of the uploaded frames as float32
  // little-endian, row after row: lets a client tell a re-upload of the same
  // data from different data. An accidental-change check, not a security
  // hash. Unset for traverses committed before it was kept.
  std::optional<uint32_t> frames_crc32;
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
  double delta_norm = 0.0;                      // median of the traverses' delta_norm > 0 (0: no gate)

  // Traverse index and frame number of an index row. REQUIRES row < total rows.
  std::pair<size_t, int64_t> Locate(uint64_t row) const;
  uint64_t rows() const { return index ? index->size() : 0; }
  // The encoder from input frames to this map's stored vectors.
  index::MapSpace space() const { return index::MapSpace(config.descriptor, config.delta_length, config.dim, pca); }
};

struct MapStatus {
  std::string name;
  MapState state = MapState::kEmpty;
  double progress = 0.0;  // of the running build, 0..1
  std::string phase;      // of the running build: "pca", "project", "index", "commit"
  std::string message;    // why the map failed, or the last event
  uint64_t generation = 0;
  uint64_t frames = 0;  // stored rows over all traverses
  std::vector<TraverseInfo> traverses;
  MapConfig config;
  uint32_t stored_dim = 0;
  double explained_variance = 0.0;
  std::string index_description;
  // Traverses being uploaded: name and contiguous frames staged from offset 0.
  std::vector<std::pair<std::string, uint64_t>> staging;
  uint64_t builds_queued = 0;  // builds of this map waiting for the build pool
  // Empty while its database takes writes; else why not (e.g. "disk full: ...").
  std::string storage_error;
  // In a replica group: the followers serving this generation (a commit is
  // durable once it is at least 1); absent outside a group.
  std::optional<uint32_t> replicas;
};

struct ChunkResult {
  bool duplicate = false;  // this exact chunk was already stored
  uint64_t offset = 0;
  uint64_t rows = 0;
  uint64_t contiguous = 0;  // frames staged without a gap from offset 0
};

// Map and traverse names: 1-128 characters of [A-Za-z0-9_.-], and not "."
// or ".." (they would read as path steps in URLs and file names); `what`
// names the kind in the error ("map", "traverse").
inline constexpr size_t kMaxNameLength = 128;
Status CheckName(const std::string& what, const std::string& name);

// Completes and freezes a snapshot: row offsets and segment starts from the
// traverses' rows, one (possibly empty) positions and frame-ids slot per
// traverse. The only place a MapSnapshot is assembled.
std::shared_ptr<const MapSnapshot> MakeSnapshot(MapSnapshot parts);

// Recomputes TraverseInfo::row_offset from the traverses' order and rows.
void AssignRowOffsets(std::vector<TraverseInfo>* traverses);

// The index a map of `rows` stored vectors gets: kAuto is exact up to
// exact_max_rows, FLANN k-means above; kExact/kFlann as asked.
index::IndexOptions ResolveIndex(const MapConfig& config, uint64_t rows, uint64_t exact_max_rows);

}  // namespace deltamap::api
