// MapStore: whole-store copies. VisitDatabases hands each database to a
// copier under the locks that keep it consistent; Backup makes checkpoints
// with it (api/backups.cc makes BackupEngine backups with it); Replace swaps
// in a store opened elsewhere (a follower's newer backup).
#include <algorithm>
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
      fn(DatabaseRef{"", 0, 0, 0, &I.catalog->kv(), std::vector<uint32_t>(gone.begin(), gone.end()), false}));
  for (const auto& [name, e] : entries) {
    std::lock_guard<std::mutex> w(e->write_mu);
    if (!e->kv || e->deleted) continue;
    bool building = false;
    {
      std::lock_guard<std::mutex> l(I.mu);
      building = e->state == MapState::kBuilding;
    }
    DatabaseRef ref{name, e->record.id, e->record.generation, 0, e->kv.get(), {}, building};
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

Status MapStore::Replace(std::unique_ptr<MapStore> fresh) {
  Impl& I = *impl_;
  Impl& F = *fresh->impl_;
  {
    std::scoped_lock c(I.catalog_mu, F.catalog_mu);
    std::scoped_lock l(I.mu, F.mu);
    std::swap(I.catalog, F.catalog);
    std::swap(I.maps, F.maps);
    std::swap(I.opts.path, F.opts.path);
    const uint64_t staged = I.staged_bytes.exchange(F.staged_bytes);
    F.staged_bytes = staged;
  }
  return fresh->Close();  // the old databases, now fresh's
}

}  // namespace deltamap::api
