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
// Layout: a catalog plus one RocksDB database per map under `path`, sharing
// one storage::Engine (catalog.h), so a damaged file fails one map, and a
// map deletion frees its space without writing to it (a full disk too).
//
// Thread safety: all methods are safe to call concurrently. Writes to one map
// are serialised; different maps proceed in parallel.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "deltamap/api/map_types.h"
#include "deltamap/base/status.h"
#include "deltamap/index/matrix.h"
#include "deltamap/storage/disk_space.h"
#include "deltamap/storage/kv_store.h"

namespace deltamap::api {

struct MapStoreOptions {
  std::string path;
  // Shared by the catalog and every map's database; null = a default Engine.
  std::shared_ptr<storage::Engine> engine;
  bool sync = true;  // fsync commit batches
  // Events ("index_rebuilt", "orphans_removed", "map_failed", ...) with a detail line.
  std::function<void(const std::string& event, const std::string& map, const std::string& detail)> log;
  // Descriptors sampled for the PCA fit of a large traverse: 256 rows per
  // component at k = 128, half the fit cost of 65,536. Default: 32768.
  size_t pca_sample_rows = 32768;
  size_t write_batch_rows = 8192;  // vectors per staging-free write batch
  size_t exact_max_rows = 100000;  // IndexChoice::kAuto uses exact search up to this many rows
  uint64_t max_chunk_rows = 1u << 20;
  // Raw frames staged for uploads in progress, over all maps, in bytes
  // (float32 payload). A chunk beyond it is kInsufficientStorage (507).
  // Default: 0 = no quota.
  uint64_t max_staging_bytes = 0;
  // Free space kept on the data directory's file system (storage::DiskSpace):
  // a write that would leave less is kInsufficientStorage naming what to
  // free, and a ballast file of half of it is held for deletions on a disk
  // that fills anyway. 0 = no checks (the library's default; deltamapd's
  // --disk-reserve is 256 MiB).
  uint64_t disk_reserve_bytes = 0;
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
  // and MapStatus. While it runs the map is kBuilding and every write to it
  // (chunks, commits, deletions, attributes) is kFailedPrecondition at once.
  // After CancelBuilds() it stops at its next step with kUnavailable, the
  // previous generation served and the frames still staged.
  Result<MapStatus> Commit(const std::string& map, const std::string& traverse, const ProgressFn& progress = {});
  // Whether Commit(map, traverse) can start now, without running it: Ok, or
  // kNotFound (no map, nothing staged), kAlreadyExists (committed),
  // kFailedPrecondition (a gap in the staged frames, the map failed) or
  // kUnprocessable (fewer frames than the filter length L).
  Status CheckCommit(const std::string& map, const std::string& traverse) const;
  // Whether DeleteTraverse(map, traverse) would rebuild the index (a
  // committed traverse: true) or only drop staged chunks (false);
  // kNotFound when the map or traverse does not exist.
  Result<bool> DeleteNeedsRebuild(const std::string& map, const std::string& traverse) const;
  Status DeleteTraverse(const std::string& map, const std::string& traverse);
  // N x 2 positions (x, y or lat, lon) of a committed traverse, N = its frames.
  Status PutPositions(const std::string& map, const std::string& traverse, std::vector<double> xy);
  // One external frame id or timestamp per frame (float64: integers up to
  // 2^53 are exact) of a committed traverse.
  Status PutFrameIds(const std::string& map, const std::string& traverse, std::vector<double> ids);

  // The serving generation, or null (unknown map, failed, or nothing committed).
  std::shared_ptr<const MapSnapshot> Snapshot(const std::string& map) const;
  Result<MapStatus> GetStatus(const std::string& map) const;
  // The id of the map now called `map` (a deleted and re-created map has a
  // new id); kNotFound when there is none. Cheap: one lookup under a mutex.
  Result<uint32_t> MapId(const std::string& map) const;
  std::vector<MapStatus> List() const;

  // Makes every running and later build stop at its next step (shutdown).
  // Cannot be undone; the store still reads and takes short writes.
  void CancelBuilds();
  // The data directory's free space and whether writes are admitted; zeros
  // (writable) without a reserve.
  storage::DiskSpace::State disk_state() const;
  // Once a second: makes the ballast again once it fits.
  void RefreshDiskSpace();
  // Bytes of RocksDB table files over the catalog and every map.
  uint64_t table_bytes() const;

  // Consistent copy of the whole store into `dir` (RocksDB checkpoints, hard
  // links on the same filesystem); MapStore::Open(dir) opens it as it is.
  Status Backup(const std::string& dir);
  // One database of the store, as VisitDatabases passes it: the catalog
  // (map empty, id 0, with the ids of every deleted map) or a map's, with
  // the generation and rows it serves.
  struct DatabaseRef {
    std::string map;
    uint32_t id = 0;
    uint64_t generation = 0;
    uint64_t frames = 0;
    storage::KvStore* kv = nullptr;
    std::vector<uint32_t> deleted;
    bool building = false;  // a build of this map is running (its database holds vectors no record names yet)
    std::string committing;  // the traverse a running commit builds, if one does
  };
  // Calls `fn` with the catalog's database, then with each map's, in id
  // order, for consistent copies (checkpoints, backups): the catalog lock is
  // held throughout (no map is created or deleted) and each map's write lock
  // while `fn` runs on it (no write changes it; a running build keeps its
  // invisible vectors, which the copy's Open() removes as orphans). Maps
  // whose database could not be opened are skipped. Stops at the first error.
  Status VisitDatabases(const std::function<Status(const DatabaseRef&)>& fn);
  // A follower taking a newer backup map by map (api/follower.h): the
  // database at `db_dir` (a restored backup of map `name`, id `id`, on this
  // store's file system) becomes that map. It is moved under the store,
  // opened and loaded beside the copy being served, then swapped in for
  // readers at once; the map it replaces (same id, an older generation; or
  // another id under that name, then deleted with a tombstone) is closed
  // and removed. Sessions and searches already holding a snapshot keep it.
  // The store must take no other writes meanwhile. On failure the map
  // served is unchanged and `db_dir` is removed.
  Status InstallMap(const std::string& name, uint32_t id, const std::string& db_dir);
  // Writes the frames staged for `traverse` of `map`, [0, N) in offset
  // order, as raw float32 rows to `path` (through a temporary file, so the
  // file is whole or absent); returns N. Takes no write lock: callable while
  // the traverse's commit builds (its staging stays until the publish), and
  // from VisitDatabases. kNotFound when nothing is staged.
  Result<uint64_t> ExportStaged(const std::string& map, const std::string& traverse, const std::string& path) const;
  // Records maps deleted elsewhere (tombstones; api/backups.h, `deleted`).
  Status RecordDeletions(const std::vector<uint32_t>& ids);
  Status Close();
  uint64_t staged_bytes() const;  // float32 payload of every staged chunk
  // Databases (maps and the catalog) whose writes are stopped by a storage
  // error (a full disk); 0 when all work. Writes resume by themselves.
  size_t storage_errors() const;

 private:
  struct Impl;
  enum class Attribute { kPositions, kFrameIds };
  MapStore();
  Status PutFrameAttribute(const std::string& map, const std::string& traverse, std::vector<double> values,
                           Attribute attr);
  std::unique_ptr<Impl> impl_;
};

}  // namespace deltamap::api
