// MapStore: copies. VisitDatabases hands each database to a copier under
// the locks that keep it consistent; Backup makes checkpoints with it
// (api/backups.cc makes BackupEngine backups with it); InstallMap swaps in
// one map's restored database
// (a follower taking a newer backup map by map).
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <mutex>

#include "map_store_impl.h"

namespace deltamap::api {

Status MapStore::VisitDatabases(const std::function<Status(const DatabaseRef&)>& fn) {
  Impl& I = *impl_;
  std::lock_guard<std::mutex> c(I.catalog_mu);
  if (!I.catalog) return Status::Unavailable("store is closed");
  std::vector<std::pair<std::string, std::shared_ptr<Impl::Entry>>> entries;
  {
    std::lock_guard<std::mutex> l(I.mu);
    for (const auto& [name, e] : I.maps) entries.emplace_back(name, e);
  }
  std::sort(entries.begin(), entries.end(),
            [](const auto& a, const auto& b) { return a.second->record.id < b.second->record.id; });
  const auto& gone = I.catalog->deleted();
  DELTAMAP_RETURN_IF_ERROR(
      fn(DatabaseRef{"", 0, 0, 0, &I.catalog->kv(), std::vector<uint32_t>(gone.begin(), gone.end()), false, ""}));
  for (const auto& [name, e] : entries) {
    std::lock_guard<std::mutex> w(e->write_mu);
    if (!e->kv || e->deleted) continue;
    bool building = false;
    std::string committing;
    {
      std::lock_guard<std::mutex> l(I.mu);
      building = e->state == MapState::kBuilding;
      committing = e->committing;
    }
    DatabaseRef ref{name, e->record.id, e->record.generation, 0, e->kv.get(), {}, building, committing};
    for (const auto& t : e->record.traverses) ref.frames += t.rows;
    DELTAMAP_RETURN_IF_ERROR(fn(ref));
  }
  return Status::Ok();
}

Status MapStore::Backup(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(std::filesystem::path(dir) / "maps", ec);
  if (ec) return Status::Internal("creating '" + dir + "/maps': " + ec.message());
  return VisitDatabases([&dir](const DatabaseRef& db) {
    return db.kv->Checkpoint(db.id == 0 ? dir + "/catalog" : dir + "/maps/" + std::to_string(db.id));
  });
}

}  // namespace deltamap::api

namespace deltamap::api {

Status MapStore::InstallMap(const std::string& name, uint32_t id, const std::string& db_dir) {
  namespace fs = std::filesystem;
  Impl& I = *impl_;
  std::error_code ec;
  const auto drop = [&](Status s) {
    fs::remove_all(db_dir, ec);
    return s;
  };
  DELTAMAP_RETURN_IF_ERROR(CheckName("map", name));
  std::lock_guard<std::mutex> c(I.catalog_mu);
  if (!I.catalog) return drop(Status::Unavailable("store is closed"));
  std::shared_ptr<Impl::Entry> old;
  {
    std::lock_guard<std::mutex> l(I.mu);
    if (auto it = I.maps.find(name); it != I.maps.end()) old = it->second;
  }
  std::unique_lock<std::mutex> w;
  if (old) w = std::unique_lock<std::mutex>(old->write_mu);
  const std::string dir = I.catalog->MapDir(id), aside = dir + ".replaced";
  fs::remove_all(aside, ec);
  const bool same = old && old->record.id == id;
  if (same && old->kv) DELTAMAP_RETURN_IF_ERROR(old->kv->Close());  // readers need snapshots, not the database
  if (fs::exists(dir, ec)) fs::rename(dir, aside, ec);
  if (!ec) fs::rename(db_dir, dir, ec);
  if (ec) {
    if (fs::exists(aside)) fs::rename(aside, dir, ec);
    return drop(Status::Internal("moving map '" + name + "' into place: " + ec.message()));
  }
  auto fresh = I.LoadMap(name, id);
  if (fresh->state == MapState::kFailed) {
    // Put the copy being served back (its database reopened), drop the new one.
    fs::remove_all(dir, ec);
    if (fs::exists(aside)) fs::rename(aside, dir, ec);
    if (same) {
      if (auto kv = I.catalog->OpenMap(id, false); kv.ok()) old->kv = std::move(kv).value();
    }
    return Status::Corruption("the backup of map '" + name + "' did not load: " + fresh->message);
  }
  if (!same) {
    if (old) {
      if (old->kv) (void)old->kv->Close();
      DELTAMAP_RETURN_IF_ERROR(I.catalog->Remove(name, old->record.id, nullptr));  // with its tombstone
    }
    DELTAMAP_RETURN_IF_ERROR(I.catalog->Add(name, id));
  }
  {
    std::lock_guard<std::mutex> l(I.mu);
    if (old) old->deleted = true;
    I.maps[name] = std::move(fresh);
  }
  fs::remove_all(aside, ec);
  return Status::Ok();
}

Status MapStore::RecordDeletions(const std::vector<uint32_t>& ids) {
  Impl& I = *impl_;
  std::lock_guard<std::mutex> c(I.catalog_mu);
  if (!I.catalog) return Status::Unavailable("store is closed");
  return I.catalog->AddTombstones(ids);
}

}  // namespace deltamap::api

namespace deltamap::api {

Result<uint64_t> MapStore::ExportStaged(const std::string& map, const std::string& traverse,
                                        const std::string& path) const {
  const Impl& I = *impl_;
  DELTAMAP_ASSIGN_OR_RETURN(auto e, I.Require(map));
  Manifest manifest;
  uint32_t dim = 0;
  {
    std::lock_guard<std::mutex> l(I.mu);
    auto it = e->staging.find(traverse);
    if (it == e->staging.end()) return Status::NotFound("no frames staged for " + map + "/" + traverse);
    manifest = it->second;
    dim = e->record.config.dim;
  }
  const std::string tmp = path + ".tmp";
  std::error_code ec;
  std::filesystem::create_directories(std::filesystem::path(path).parent_path(), ec);
  std::FILE* out = std::fopen(tmp.c_str(), "wb");
  if (!out) return Status::Internal("cannot write '" + tmp + "'");
  uint64_t rows = 0;
  const ChunkReader reader(StagingPath(e->dir, traverse), dim, manifest);
  Status s = reader.ForEach([&](uint64_t offset, const index::Matrix& chunk) -> Status {
    if (offset != rows) return Status::FailedPrecondition("a gap in the staged frames at " + std::to_string(rows));
    const size_t n = chunk.rows() * chunk.dim();
    if (std::fwrite(chunk.data(), sizeof(float), n, out) != n) return Status::Internal("cannot write '" + tmp + "'");
    rows += chunk.rows();
    return Status::Ok();
  });
  if (std::fclose(out) != 0 && s.ok()) s = Status::Internal("cannot write '" + tmp + "'");
  if (s.ok()) {
    std::filesystem::rename(tmp, path, ec);
    if (ec) s = Status::Internal("renaming '" + tmp + "': " + ec.message());
  }
  if (!s.ok()) {
    std::filesystem::remove(tmp, ec);
    return s;
  }
  return rows;
}

}  // namespace deltamap::api
