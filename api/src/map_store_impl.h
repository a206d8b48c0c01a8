// The entry table of MapStore, shared by its implementation files
// (map_store.cc, map_store_copy.cc). Internal to api/.
//
// Locking rule, once:
//  - Impl::mu guards the table `maps` and every Entry field except write_mu;
//    it is held only for short reads and swaps, never across I/O or a build.
//  - Entry::write_mu serialises the writes to one map (chunks, commits,
//    deletions, attributes); it is taken before Impl::mu, never after, and
//    it is held across a short write's I/O, never across a build.
//  - A build (commit, traverse deletion) claims its map under write_mu by
//    setting state kBuilding, runs without any lock, and publishes under
//    write_mu again. Every write checks the claim under write_mu (Writable)
//    and answers kFailedPrecondition (409) at once while it is held, so a
//    build never makes a request wait and nothing changes the map under it.
//  - Readers (Snapshot, GetStatus, List) take only Impl::mu and copy a
//    shared_ptr or a status out.
//  - Impl::catalog_mu serialises the catalog (create, delete, backup, close);
//    it is taken before any Entry::write_mu.
#pragma once

#include <atomic>
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "catalog.h"
#include "deltamap/api/map_store.h"
#include "staging.h"
#include "traverse_build.h"

namespace deltamap::api {

struct MapStore::Impl {
  struct Entry {
    MapRecord record;
    std::shared_ptr<const MapSnapshot> snapshot;
    MapState state = MapState::kEmpty;  // kFailed and kBuilding are kept; the rest is derived (StateOf)
    std::string phase, message;
    double progress = 0.0;
    std::map<std::string, Manifest> staging;
    std::mutex write_mu;
    bool deleted = false;
    std::shared_ptr<storage::KvStore> kv;  // the map's database; null when it could not be opened
    std::string dir;                       // its directory (the database and staging/)
    std::string staging_error;             // why the last staging file write failed, if it did
    std::string committing;                // the traverse a running commit builds ("" otherwise)
  };

  MapStoreOptions opts;
  std::shared_ptr<storage::Engine> engine;  // shared by the catalog and every map's store
  std::mutex catalog_mu;
  std::unique_ptr<Catalog> catalog;
  std::unique_ptr<storage::DiskSpace> disk;  // null without a reserve
  mutable std::mutex mu;
  std::map<std::string, std::shared_ptr<Entry>> maps;
  std::atomic<uint64_t> staged_bytes{0};   // counted against opts.max_staging_bytes
  std::atomic<bool> cancel_builds{false};  // set by CancelBuilds(): every build stops at its next step

  static uint64_t PayloadBytes(const Manifest& m, uint32_t dim) { return StagedRows(m) * dim * sizeof(float); }
  // REQUIRES: mu held. Forgets a traverse's staging (its data is deleted by the caller).
  void DropStaging(Entry& e, const std::string& traverse) {
    auto it = e.staging.find(traverse);
    if (it == e.staging.end()) return;
    staged_bytes -= PayloadBytes(it->second, e.record.config.dim);
    e.staging.erase(it);
  }

  // Ok when `bytes` more fit above the disk reserve (always without one).
  Status AdmitWrite(uint64_t bytes, const std::string& what) const {
    return disk ? disk->Admit(bytes, what) : Status::Ok();
  }
  // REQUIRES: mu held. A rebuild without committed traverse `pos` writes
  // the other traverses' rows again.
  Status AdmitRebuild(const std::string& map, const Entry& e, size_t pos) const {
    const uint64_t rest = e.snapshot->rows() - e.record.traverses[pos].rows;
    return AdmitWrite(BuildBytes(rest, e.record.config),
                      "rebuilding map '" + map + "' without traverse '" + e.record.traverses[pos].name + "'");
  }
  void BeforeDelete() {
    if (disk) disk->BeforeDelete();
  }
  // What a build of `rows` more rows writes: its vectors (as stored: k or D
  // floats), the index blob, each written to the WAL and then a table, and
  // RocksDB's new files.
  static uint64_t BuildBytes(uint64_t rows, const MapConfig& c) {
    const uint64_t width = c.pca_components > 0 ? std::min<uint64_t>(c.pca_components, c.dim) : c.dim;
    return rows * (width * sizeof(float) * 2 + 32) + (uint64_t{4} << 20);
  }

  void Log(const std::string& ev, const std::string& map, const std::string& detail) const {
    if (opts.log) opts.log(ev, map, detail);
  }

  Result<std::shared_ptr<Entry>> Require(const std::string& name) const {
    std::lock_guard<std::mutex> l(mu);
    auto it = maps.find(name);
    if (it == maps.end()) return Status::NotFound("map '" + name + "' does not exist");
    return it->second;
  }

  // REQUIRES: write_mu held. Whether the map takes writes now.
  Status Writable(const std::string& name, const Entry& e) const {
    std::lock_guard<std::mutex> l(mu);
    if (e.deleted) return Status::NotFound("map '" + name + "' does not exist");
    if (e.state == MapState::kFailed)
      return Status::FailedPrecondition("map '" + name + "' failed to load: " + e.message);
    if (e.state == MapState::kBuilding)
      return Status::FailedPrecondition("map '" + name + "' is building (" + e.phase +
                                        "); it takes writes again when the build ends");
    return Status::Ok();
  }

  static MapState StateOf(const Entry& e) {
    if (e.state == MapState::kFailed || e.state == MapState::kBuilding) return e.state;
    if (e.snapshot && e.snapshot->index) return MapState::kReady;
    if (!e.staging.empty()) return MapState::kIngesting;
    return MapState::kEmpty;
  }

  // REQUIRES: mu held.
  static MapStatus StatusOf(const std::string& name, const Entry& e) {
    MapStatus s;
    s.name = name;
    s.state = StateOf(e);
    s.progress = e.progress;
    s.phase = e.phase;
    s.message = e.message;
    s.generation = e.record.generation;
    s.config = e.record.config;
    s.stored_dim = e.record.stored_dim;
    s.traverses = e.record.traverses;
    for (const auto& t : e.record.traverses) s.frames += t.rows;
    if (e.snapshot) {
      if (e.snapshot->pca) s.explained_variance = e.snapshot->pca->explained_variance_ratio();
      if (e.snapshot->index) s.index_description = e.snapshot->index->Describe();
    }
    for (const auto& [t, m] : e.staging) s.staging.emplace_back(t, Contiguous(m));
    if (e.kv) s.storage_error = e.kv->storage_error();
    if (s.storage_error.empty()) s.storage_error = e.staging_error;
    return s;
  }

  // REQUIRES: write_mu and mu held, Writable. Claims the map for a build.
  static void Claim(Entry& e, const std::string& phase) {
    e.state = MapState::kBuilding;
    e.phase = phase;
    e.progress = 0.0;
  }

  // A running build's progress (the map is claimed).
  void SetPhase(Entry& e, const std::string& phase, double f) {
    std::lock_guard<std::mutex> l(mu);
    e.phase = phase;
    e.progress = f;
  }

  // REQUIRES: write_mu and mu held. Ends a build: the claim is released and
  // the map serves again, with the error if any.
  static void FinishBuild(Entry& e, const Status& st) {
    e.state = MapState::kReady;  // refined by StateOf
    e.committing.clear();
    e.phase.clear();
    e.progress = st.ok() ? 1.0 : 0.0;
    e.message = st.ok() ? "" : st.message();
  }

  // REQUIRES: mu held. Swaps a new generation in.
  static void Serve(Entry& e, BuildOutput out) {
    e.record = std::move(out.record);
    e.snapshot = std::move(out.snapshot);
  }

  // Ok when a commit of `traverse` can start (takes mu; a commit calls it
  // again under write_mu, where the answer cannot change). Not building.
  Status CheckCommittable(const std::string& map, const Entry& e, const std::string& traverse,
                          Manifest* manifest) const;
  Status LoadAll();
  Status ForgetLostStaging(const std::string& name, Entry& e);
  std::shared_ptr<Entry> LoadMap(const std::string& name, uint32_t id);
};

}  // namespace deltamap::api
