// MapStore: the public operations, and opening and loading the maps. The
// entry table and its locking rule are map_store_impl.h; the jobs live
// beside it: the record codec (map_record.cc), staging (staging.cc), open
// and loading (snapshot_loader.cc), the commit steps (traverse_build.cc) and
// whole-store copies (map_store_copy.cc).
#include "deltamap/api/map_store.h"

#include <malloc.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <map>
#include <mutex>

#include "deltamap/storage/keys.h"
#include "map_record.h"
#include "map_store_impl.h"
#include "snapshot_loader.h"
#include "staging.h"
#include "traverse_build.h"

namespace deltamap::api {

using storage::BlobKind;
using storage::Cf;
using storage::KvStore;
namespace keys = storage::keys;

Status MapStore::Impl::CheckCommittable(const std::string& map, const Entry& e, const std::string& traverse,
                                        Manifest* manifest) const {
  DELTAMAP_RETURN_IF_ERROR(Writable(map, e));
  MapConfig cfg;
  {
    std::lock_guard<std::mutex> l(mu);
    if (FindTraverse(e.record, traverse) >= 0) {
      return Status::AlreadyExists("traverse '" + traverse + "' is already committed");
    }
    auto it = e.staging.find(traverse);
    if (it == e.staging.end()) return Status::NotFound("no frames staged for traverse '" + traverse + "'");
    *manifest = it->second;
    cfg = e.record.config;
  }
  DELTAMAP_RETURN_IF_ERROR(CheckStagedFrames(cfg, traverse, *manifest));
  return AdmitWrite(BuildBytes(StagedRows(*manifest), cfg), "committing traverse '" + traverse + "' of map '" + map + "'");
}

// Staging manifests whose staging file does not exist (a store restored
// from a backup, which holds no staging files, or a file removed by hand)
// describe frames that are gone: their entries are deleted, so the uploader
// sees nothing staged and sends the traverse again from frame 0.
Status MapStore::Impl::ForgetLostStaging(const std::string& name, Entry& e) {
  KvStore::Batch b;
  for (auto it = e.staging.begin(); it != e.staging.end();) {
    std::error_code ec;
    if (std::filesystem::exists(StagingPath(e.dir, it->first), ec)) {
      ++it;
      continue;
    }
    b.DeleteRange(Cf::kMeta, keys::Manifest(e.record.id, it->first, 0),
                  keys::Manifest(e.record.id, it->first, UINT64_MAX));
    Log("staging_lost", name, "staged frames of traverse '" + it->first + "' have no staging file; upload it again");
    it = e.staging.erase(it);
  }
  return b.Count() ? e.kv->Write(b, opts.sync) : Status::Ok();
}

// An entry for every map of the catalog, each loaded from its own database;
// a damaged or missing one fails alone.
Status MapStore::Impl::LoadAll() {
  for (const auto& [name, id] : catalog->maps()) maps[name] = LoadMap(name, id);
  return Status::Ok();
}

std::shared_ptr<MapStore::Impl::Entry> MapStore::Impl::LoadMap(const std::string& name, uint32_t id) {
  auto e = std::make_shared<Entry>();
  e->record.id = id;
  e->dir = catalog->MapDir(id);
  const auto fail = [&](const Status& st) {
    e->state = MapState::kFailed;
    e->message = st.message();
    Log("map_failed", name, e->message);
    return e;
  };
  auto kv = catalog->OpenMap(id, /*create=*/false);
  if (!kv.ok()) return fail(kv.status());
  e->kv = std::move(kv).value();
  auto stored = ReadStoredMap(*e->kv, name);
  if (!stored.ok()) return fail(stored.status());
  if (!stored->record.ok()) return fail(stored->record.status());
  e->record = std::move(stored->record).value();
  e->staging = std::move(stored->staging);
  if (Status st = ForgetLostStaging(name, *e); !st.ok()) return fail(st);
  for (const auto& [t, m] : e->staging) staged_bytes += PayloadBytes(m, e->record.config.dim);
  if (size_t n = RemoveOrphanStagingFiles(e->dir, e->staging))
    Log("orphans_removed", name, std::to_string(n) + " staging file(s) of finished uploads removed");
  auto orphans = RemoveOrphanVectors(*e->kv, e->record, opts.sync);
  if (!orphans.ok()) return fail(orphans.status());
  if (*orphans) Log("orphans_removed", name, std::to_string(*orphans) + " uncommitted traverse(s) removed");
  auto snap = LoadSnapshot(*e->kv, opts, name, e->record);
  if (!snap.ok()) return fail(snap.status());
  e->snapshot = std::move(snap).value();
  e->state = MapState::kReady;  // StateOf refines it (empty / ingesting / ready)
  return e;
}

MapStore::MapStore() : impl_(std::make_unique<Impl>()) {}
MapStore::~MapStore() { (void)Close(); }

Result<std::unique_ptr<MapStore>> MapStore::Open(const MapStoreOptions& opts) {
  auto ms = std::unique_ptr<MapStore>(new MapStore());
  Impl& I = *ms->impl_;
  I.opts = opts;
  storage::StoreOptions so;
  so.sync_commits = opts.sync;
  storage::Engine::Options eo;
  eo.compaction_buffer_bytes = opts.disk_reserve_bytes / 2;
  so.engine = opts.engine ? opts.engine : storage::Engine::Create(eo);
  I.engine = so.engine;
  if (opts.disk_reserve_bytes > 0) {
    storage::DiskSpace::Options dso{opts.path, opts.disk_reserve_bytes, opts.disk_reserve_bytes / 2};
    DELTAMAP_ASSIGN_OR_RETURN(I.disk, storage::DiskSpace::Open(dso));
    if (const auto st = I.disk->state(); !st.writable) {
      I.Log("disk_full_at_start", "",
            std::to_string(st.free_bytes >> 20) + " MiB free, below the reserve of " +
                std::to_string(st.floor_bytes >> 20) +
                " MiB: serving read-only (reads, sessions, deletions) until space returns");
    }
  }
  DELTAMAP_ASSIGN_OR_RETURN(I.catalog,
                            Catalog::Open(opts.path, so, [&I](const std::string& d) { I.Log("cleaned", "", d); }));
  DELTAMAP_RETURN_IF_ERROR(I.LoadAll());
  malloc_trim(0);  // loading freed blobs and scan buffers: give the pages back
  return ms;
}

Status MapStore::CreateMap(const std::string& name, const MapConfig& config, bool* created) {
  Impl& I = *impl_;
  DELTAMAP_RETURN_IF_ERROR(CheckName("map", name));
  DELTAMAP_RETURN_IF_ERROR(ValidateMapConfig(config));
  DELTAMAP_RETURN_IF_ERROR(I.AdmitWrite(uint64_t{4} << 20, "creating map '" + name + "'"));
  std::lock_guard<std::mutex> c(I.catalog_mu);
  if (!I.catalog) return Status::Unavailable("store is closed");
  {
    std::lock_guard<std::mutex> l(I.mu);
    auto it = I.maps.find(name);
    if (it != I.maps.end()) {
      if (it->second->state != MapState::kFailed && it->second->record.config == config) {
        if (created) *created = false;
        return Status::Ok();
      }
      return Status::AlreadyExists("map '" + name + "' exists with a different configuration");
    }
  }
  auto e = std::make_shared<Impl::Entry>();
  e->record.id = I.catalog->next_id();
  e->record.config = config;
  e->dir = I.catalog->MapDir(e->record.id);
  // Its database first, the catalog entry last: a crash between leaves a
  // directory no entry names, removed at the next open.
  DELTAMAP_ASSIGN_OR_RETURN(e->kv, I.catalog->OpenMap(e->record.id, /*create=*/true));
  KvStore::Batch b;
  b.Put(Cf::kMeta, keys::MapRecord(name), EncodeMapRecord(e->record));
  Status st = e->kv->Write(b, I.opts.sync);
  if (st.ok()) st = I.catalog->Add(name, e->record.id);
  if (!st.ok()) {
    (void)e->kv->Close();
    (void)I.catalog->Remove(name, e->record.id, nullptr);
    return st;
  }
  MapSnapshot s;
  s.name = name;
  s.id = e->record.id;
  s.config = config;
  e->snapshot = MakeSnapshot(std::move(s));
  std::lock_guard<std::mutex> l(I.mu);
  I.maps[name] = e;
  if (created) *created = true;
  return Status::Ok();
}

// Closes the map's database and removes its directory: no write to it, so a
// full disk cannot stop a deletion, and the space is back at once.
Status MapStore::DeleteMap(const std::string& name) {
  Impl& I = *impl_;
  std::lock_guard<std::mutex> c(I.catalog_mu);
  if (!I.catalog) return Status::Unavailable("store is closed");
  DELTAMAP_ASSIGN_OR_RETURN(auto e, I.Require(name));
  std::lock_guard<std::mutex> w(e->write_mu);
  if (Status st = I.Writable(name, *e); !st.ok() && e->state != MapState::kFailed) return st;
  I.BeforeDelete();  // on a full disk the catalog's write needs the ballast's room
  if (e->kv) DELTAMAP_RETURN_IF_ERROR(e->kv->Close());
  DELTAMAP_RETURN_IF_ERROR(
      I.catalog->Remove(name, e->record.id, [&I, &name](const std::string& d) { I.Log("delete_pending", name, d); }));
  std::lock_guard<std::mutex> l(I.mu);
  while (!e->staging.empty()) I.DropStaging(*e, e->staging.begin()->first);
  e->deleted = true;
  e->kv.reset();
  I.maps.erase(name);
  I.engine->ReleaseUnusedCache();  // the closed database's blocks
  return Status::Ok();
}

Result<ChunkResult> MapStore::PutChunk(const std::string& map, const std::string& traverse, uint64_t offset,
                                       index::MatrixView frames) {
  Impl& I = *impl_;
  DELTAMAP_RETURN_IF_ERROR(CheckName("traverse", traverse));
  DELTAMAP_ASSIGN_OR_RETURN(auto e, I.Require(map));
  if (frames.rows() == 0) return Status::Unprocessable("chunk has no frames");
  if (frames.rows() > I.opts.max_chunk_rows) {
    return Status::ResourceExhausted("chunk has more than " + std::to_string(I.opts.max_chunk_rows) + " frames");
  }
  std::lock_guard<std::mutex> w(e->write_mu);
  DELTAMAP_RETURN_IF_ERROR(I.Writable(map, *e));
  if (frames.dim() != e->record.config.dim) {
    return Status::Unprocessable("dimension mismatch: map '" + map + "' takes " + std::to_string(e->record.config.dim) +
                                 "-D descriptors, chunk has " + std::to_string(frames.dim()));
  }
  const int64_t bad = index::FirstNonFiniteRow(frames);
  if (bad >= 0)
    return Status::Unprocessable("frame " + std::to_string(offset + static_cast<uint64_t>(bad)) +
                                 " contains NaN or Inf");
  if (FindTraverse(e->record, traverse) >= 0) {
    return Status::AlreadyExists("traverse '" + traverse + "' is already committed; delete it first");
  }
  DELTAMAP_RETURN_IF_ERROR(
      I.AdmitWrite(frames.rows() * frames.dim() * sizeof(float) * 2 + (uint64_t{1} << 20),
                   "staging " + std::to_string(frames.rows()) + " frames of traverse '" + traverse + "'"));
  const uint64_t hash = ChunkHash(frames);
  Manifest current;
  {
    std::lock_guard<std::mutex> l(I.mu);
    auto it = e->staging.find(traverse);
    if (it != e->staging.end()) current = it->second;
  }
  ChunkResult res;
  res.offset = offset;
  res.rows = frames.rows();
  DELTAMAP_RETURN_IF_ERROR(CheckChunkFits(current, offset, frames.rows(), hash, &res.duplicate));
  if (res.duplicate) {
    res.contiguous = Contiguous(current);
    return res;
  }
  ChunkMeta meta{frames.rows(), hash, 0};
  const uint64_t bytes = frames.rows() * frames.dim() * sizeof(float);
  const uint64_t staged = I.staged_bytes.fetch_add(bytes) + bytes;  // reserved; given back on refusal or failure
  if (I.opts.max_staging_bytes && staged > I.opts.max_staging_bytes) {
    I.staged_bytes -= bytes;
    return Status::InsufficientStorage("staging is full: " + std::to_string(I.staged_bytes.load()) + " of " +
                                       std::to_string(I.opts.max_staging_bytes) +
                                       " bytes of uploads in progress; commit or delete staged traverses first");
  }
  // The payload once, into the traverse's staging file; then its manifest
  // entry through the WAL. Neither is fsynced: an acknowledged chunk
  // survives a crash of the server process (the kernel holds both), so an
  // interrupted upload resumes where its acknowledgements ended; a power loss
  // may lose the last chunks (their hash then fails), and the status says
  // what to re-send. Commits are fsynced.
  auto pos = AppendChunk(StagingPath(e->dir, traverse), frames);
  {
    std::lock_guard<std::mutex> l(I.mu);
    e->staging_error = pos.ok() ? "" : pos.status().message();
  }
  if (!pos.ok()) {
    I.staged_bytes -= bytes;
    return pos.status();
  }
  meta.pos = *pos;
  KvStore::Batch b;
  b.Put(Cf::kMeta, keys::Manifest(e->record.id, traverse, offset), EncodeManifestValue(meta));
  if (Status st = e->kv->Write(b, /*sync=*/false); !st.ok()) {
    I.staged_bytes -= bytes;
    return st;
  }
  std::lock_guard<std::mutex> l(I.mu);
  e->staging[traverse][offset] = meta;
  res.contiguous = Contiguous(e->staging[traverse]);
  return res;
}

Status MapStore::CheckCommit(const std::string& map, const std::string& traverse) const {
  DELTAMAP_RETURN_IF_ERROR(CheckName("traverse", traverse));
  DELTAMAP_ASSIGN_OR_RETURN(auto e, impl_->Require(map));
  Manifest manifest;
  return impl_->CheckCommittable(map, *e, traverse, &manifest);  // (the disk too)
}

Result<MapStatus> MapStore::Commit(const std::string& map, const std::string& traverse, const ProgressFn& progress) {
  Impl& I = *impl_;
  DELTAMAP_RETURN_IF_ERROR(CheckName("traverse", traverse));
  DELTAMAP_ASSIGN_OR_RETURN(auto e, I.Require(map));
  BuildInput in;
  {
    std::lock_guard<std::mutex> w(e->write_mu);
    DELTAMAP_RETURN_IF_ERROR(I.CheckCommittable(map, *e, traverse, &in.manifest));
    in.map = map;
    in.traverse = traverse;
    in.record = e->record;
    in.cancel = &I.cancel_builds;
    in.staging_path = StagingPath(e->dir, traverse);
    std::lock_guard<std::mutex> l(I.mu);
    in.old = e->snapshot;
    I.Claim(*e, "starting");
    e->committing = traverse;
  }
  const ProgressFn phase = [&](const std::string& p, double f) {
    I.SetPhase(*e, p, f);
    if (progress) progress(p, f);
  };
  auto built = BuildTraverse(*e->kv, I.opts, in, phase);
  {
    std::lock_guard<std::mutex> w(e->write_mu);
    std::lock_guard<std::mutex> l(I.mu);
    if (built.ok()) {
      I.Serve(*e, std::move(built).value());
      I.DropStaging(*e, traverse);
      RemoveStagingFile(in.staging_path);  // its manifest went with the publish
    }
    I.FinishBuild(*e, built.status());
  }
  if (!built.ok()) return built.status();
  if (progress) progress("done", 1.0);
  std::lock_guard<std::mutex> l(I.mu);
  return Impl::StatusOf(map, *e);
}

Result<bool> MapStore::DeleteNeedsRebuild(const std::string& map, const std::string& traverse) const {
  DELTAMAP_ASSIGN_OR_RETURN(auto e, impl_->Require(map));
  std::lock_guard<std::mutex> l(impl_->mu);
  if (const int64_t pos = FindTraverse(e->record, traverse); pos >= 0) {
    DELTAMAP_RETURN_IF_ERROR(impl_->AdmitRebuild(map, *e, static_cast<size_t>(pos)));
    return true;
  }
  if (e->staging.count(traverse)) return false;
  return Status::NotFound("traverse '" + traverse + "' does not exist in map '" + map + "'");
}

Status MapStore::DeleteTraverse(const std::string& map, const std::string& traverse) {
  Impl& I = *impl_;
  DELTAMAP_ASSIGN_OR_RETURN(auto e, I.Require(map));
  std::unique_lock<std::mutex> w(e->write_mu);
  DELTAMAP_RETURN_IF_ERROR(I.Writable(map, *e));
  const uint32_t id = e->record.id;
  const int64_t pos = FindTraverse(e->record, traverse);
  std::shared_ptr<const MapSnapshot> old;
  {
    std::lock_guard<std::mutex> l(I.mu);
    const bool staged = e->staging.count(traverse) > 0;
    if (pos < 0 && !staged) return Status::NotFound("traverse '" + traverse + "' does not exist in map '" + map + "'");
    if (pos >= 0) {
      DELTAMAP_RETURN_IF_ERROR(I.AdmitRebuild(map, *e, static_cast<size_t>(pos)));
    } else {
      I.BeforeDelete();
    }
    old = e->snapshot;
    if (pos >= 0) I.Claim(*e, "index");
  }
  if (pos < 0) {  // a traverse only staged: drop its chunks
    KvStore::Batch b;
    const std::string mp = keys::ManifestOfTraverse(id, traverse);
    b.DeleteRange(Cf::kMeta, mp, keys::PrefixEnd(mp));
    DELTAMAP_RETURN_IF_ERROR(e->kv->Write(b, I.opts.sync));
    RemoveStagingFile(StagingPath(e->dir, traverse));
    std::lock_guard<std::mutex> l(I.mu);
    I.DropStaging(*e, traverse);
    return Status::Ok();
  }
  const MapRecord record = e->record;
  w.unlock();  // claimed: the rebuild runs without the lock
  auto out = RemoveTraverse(*e->kv, I.opts, record, old, static_cast<size_t>(pos));
  w.lock();
  std::lock_guard<std::mutex> l(I.mu);
  if (out.ok()) I.Serve(*e, std::move(out).value());
  I.FinishBuild(*e, out.status());
  return out.status();
}

Status MapStore::PutFrameAttribute(const std::string& map, const std::string& traverse, std::vector<double> values,
                                   Attribute attr) {
  Impl& I = *impl_;
  DELTAMAP_ASSIGN_OR_RETURN(auto e, I.Require(map));
  std::lock_guard<std::mutex> w(e->write_mu);
  DELTAMAP_RETURN_IF_ERROR(I.Writable(map, *e));
  const int64_t pos = FindTraverse(e->record, traverse);
  if (pos < 0) return Status::NotFound("traverse '" + traverse + "' is not committed in map '" + map + "'");
  const size_t t = static_cast<size_t>(pos);
  const TraverseInfo& ti = e->record.traverses[t];
  const size_t width = attr == Attribute::kPositions ? 2 : 1;
  const char* what = attr == Attribute::kPositions ? "positions" : "frame ids";
  if (values.size() != ti.frames * width) {
    return Status::Unprocessable(std::string(what) + " must be " + std::to_string(ti.frames) + " x " +
                                 std::to_string(width) + " (one per frame), got " +
                                 std::to_string(values.size() / width) + " rows");
  }
  if (!std::all_of(values.begin(), values.end(), [](double v) { return std::isfinite(v); })) {
    return Status::Unprocessable(std::string(what) + " contain NaN or Inf");
  }
  DELTAMAP_RETURN_IF_ERROR(I.AdmitWrite(values.size() * sizeof(double) * 2 + (uint64_t{1} << 20),
                                        std::string("storing the ") + what + " of traverse '" + traverse + "'"));
  MapRecord rec = e->record;
  (attr == Attribute::kPositions ? rec.traverses[t].has_positions : rec.traverses[t].has_frame_ids) = true;
  rec.generation += 1;
  KvStore::Batch b;
  b.Put(Cf::kMeta, keys::MapRecord(map), EncodeMapRecord(rec));
  b.Put(Cf::kBlobs,
        keys::Blob(rec.id, attr == Attribute::kPositions ? BlobKind::kPositions : BlobKind::kFrameIds, ti.id),
        std::string_view(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(double)));
  DELTAMAP_RETURN_IF_ERROR(e->kv->Write(b, I.opts.sync));
  std::lock_guard<std::mutex> l(I.mu);
  MapSnapshot s = *e->snapshot;
  s.generation = rec.generation;
  s.traverses = rec.traverses;
  s.positions.resize(rec.traverses.size());
  s.frame_ids.resize(rec.traverses.size());
  (attr == Attribute::kPositions ? s.positions : s.frame_ids)[t] = std::move(values);
  e->record = std::move(rec);
  e->snapshot = MakeSnapshot(std::move(s));
  return Status::Ok();
}

Status MapStore::PutPositions(const std::string& map, const std::string& traverse, std::vector<double> xy) {
  return PutFrameAttribute(map, traverse, std::move(xy), Attribute::kPositions);
}

Status MapStore::PutFrameIds(const std::string& map, const std::string& traverse, std::vector<double> ids) {
  return PutFrameAttribute(map, traverse, std::move(ids), Attribute::kFrameIds);
}

std::shared_ptr<const MapSnapshot> MapStore::Snapshot(const std::string& map) const {
  auto e = impl_->Require(map);
  if (!e.ok()) return nullptr;
  std::lock_guard<std::mutex> l(impl_->mu);
  const auto& entry = **e;
  if (entry.state == MapState::kFailed || !entry.snapshot || !entry.snapshot->index) return nullptr;
  return entry.snapshot;
}

Result<MapStatus> MapStore::GetStatus(const std::string& map) const {
  DELTAMAP_ASSIGN_OR_RETURN(auto e, impl_->Require(map));
  std::lock_guard<std::mutex> l(impl_->mu);
  return Impl::StatusOf(map, *e);
}

Result<uint32_t> MapStore::MapId(const std::string& map) const {
  DELTAMAP_ASSIGN_OR_RETURN(auto e, impl_->Require(map));
  std::lock_guard<std::mutex> l(impl_->mu);
  return e->record.id;
}

std::vector<MapStatus> MapStore::List() const {
  std::lock_guard<std::mutex> l(impl_->mu);
  std::vector<MapStatus> out;
  for (const auto& [name, e] : impl_->maps) out.push_back(Impl::StatusOf(name, *e));
  return out;
}

uint64_t MapStore::staged_bytes() const { return impl_->staged_bytes; }

storage::DiskSpace::State MapStore::disk_state() const {
  return impl_->disk ? impl_->disk->state() : storage::DiskSpace::State{};
}

uint64_t MapStore::table_bytes() const { return impl_->engine ? impl_->engine->table_bytes() : 0; }

void MapStore::RefreshDiskSpace() {
  if (impl_->disk) impl_->disk->Refresh();
}

void MapStore::CancelBuilds() { impl_->cancel_builds = true; }

size_t MapStore::storage_errors() const {
  size_t n = 0;
  for (const MapStatus& m : List()) n += !m.storage_error.empty();
  std::lock_guard<std::mutex> c(impl_->catalog_mu);
  return n + (impl_->catalog && !impl_->catalog->kv().storage_error().empty());
}

Status MapStore::Close() {
  if (!impl_) return Status::Ok();
  std::lock_guard<std::mutex> c(impl_->catalog_mu);
  if (!impl_->catalog) return Status::Ok();
  std::map<std::string, std::shared_ptr<Impl::Entry>> maps;
  {
    std::lock_guard<std::mutex> l(impl_->mu);
    maps.swap(impl_->maps);
  }
  Status s;
  for (auto& [name, e] : maps) {
    std::lock_guard<std::mutex> w(e->write_mu);
    if (!e->kv) continue;
    // Closed, not reset: a request that found this entry before an
    // InstallMap() may still read its storage_error() (a closed store answers it).
    if (Status st = e->kv->Close(); !st.ok() && s.ok()) s = st;
  }
  if (Status st = impl_->catalog->Close(); !st.ok() && s.ok()) s = st;
  impl_->catalog.reset();
  return s;
}

}  // namespace deltamap::api
