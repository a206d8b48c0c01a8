#include "catalog.h"

#include <filesystem>
#include <set>
#include <system_error>

#include "deltamap/storage/keys.h"

namespace deltamap::api {

namespace fs = std::filesystem;
using storage::Cf;
using storage::KvStore;
namespace keys = storage::keys;

namespace {

constexpr const char* kGone = ".gone";

// The id of a directory name "<id>" or "<id>.gone"; nullopt otherwise.
std::optional<uint32_t> DirId(const std::string& name, bool* gone) {
  std::string digits = name;
  *gone = digits.size() > 5 && digits.compare(digits.size() - 5, 5, kGone) == 0;
  if (*gone) digits.resize(digits.size() - 5);
  if (digits.empty() || digits.size() > 9 || digits.find_first_not_of("0123456789") != std::string::npos) {
    return std::nullopt;
  }
  return static_cast<uint32_t>(std::stoul(digits));
}

Status RemoveAll(const fs::path& p) {
  std::error_code ec;
  fs::remove_all(p, ec);
  if (ec) return Status::Internal("removing '" + p.string() + "': " + ec.message());
  return Status::Ok();
}

}  // namespace

std::string Catalog::MapDir(uint32_t id) const { return (fs::path(root_) / "maps" / std::to_string(id)).string(); }

Result<std::unique_ptr<Catalog>> Catalog::Open(const std::string& root, const storage::StoreOptions& base,
                                               const std::function<void(const std::string&)>& log) {
  if (fs::exists(fs::path(root) / "CURRENT")) {
    return Status::FailedPrecondition("'" + root +
                                      "' holds the single-database layout of deltamap 0.1; this version keeps one "
                                      "database per map (docs/storage_format.md): start with a new data directory "
                                      "and upload the maps again");
  }
  std::error_code ec;
  fs::create_directories(fs::path(root) / "maps", ec);
  if (ec) return Status::Internal("creating '" + root + "/maps': " + ec.message());
  auto c = std::unique_ptr<Catalog>(new Catalog());
  c->root_ = root;
  c->base_ = base;
  storage::StoreOptions so = base;
  so.path = (fs::path(root) / "catalog").string();
  DELTAMAP_ASSIGN_OR_RETURN(c->kv_, KvStore::Open(so));
  DELTAMAP_ASSIGN_OR_RETURN(auto nid, c->kv_->Get(Cf::kMeta, keys::Counter(keys::kNextMapId)));
  if (nid && nid->size() == 4) c->next_id_ = storage::ReadBe32(nid->data());
  DELTAMAP_RETURN_IF_ERROR(c->kv_->Scan(Cf::kMeta, keys::MapRecordBegin(), keys::MapRecordEnd(),
                                        [&](std::string_view k, std::string_view v) {
                                          const auto name = keys::ParseMapRecord(k);
                                          if (name && v.size() == 4)
                                            c->maps_[std::string(*name)] = storage::ReadBe32(v.data());
                                          return true;
                                        }));
  DELTAMAP_RETURN_IF_ERROR(c->kv_->Scan(Cf::kMeta, keys::TombstoneBegin(), keys::TombstoneEnd(),
                                        [&](std::string_view k, std::string_view) {
                                          if (const auto id = keys::ParseTombstone(k)) c->deleted_.insert(*id);
                                          return true;
                                        }));
  DELTAMAP_RETURN_IF_ERROR(c->Clean(log));
  return c;
}

Status Catalog::Clean(const std::function<void(const std::string&)>& log) {
  std::set<uint32_t> named;
  for (const auto& [name, id] : maps_) named.insert(id);
  std::error_code ec;
  for (const auto& d : fs::directory_iterator(fs::path(root_) / "maps", ec)) {
    bool gone = false;
    const auto id = DirId(d.path().filename().string(), &gone);
    if (!id) continue;
    next_id_ = std::max(next_id_, *id + 1);  // never reuse an id that has a directory
    if (gone) {
      for (auto it = maps_.begin(); it != maps_.end();) {
        if (it->second != *id) {
          ++it;
          continue;
        }
        KvStore::Batch b;
        b.Delete(Cf::kMeta, keys::MapRecord(it->first));
        b.Put(Cf::kMeta, keys::Tombstone(*id), it->first);
        DELTAMAP_RETURN_IF_ERROR(kv_->Write(b, true));
        deleted_.insert(*id);
        if (log) log("finished deleting map '" + it->first + "'");
        it = maps_.erase(it);
      }
      DELTAMAP_RETURN_IF_ERROR(RemoveAll(d.path()));
    } else if (!named.count(*id)) {
      DELTAMAP_RETURN_IF_ERROR(RemoveAll(d.path()));
      if (log) log("removed map directory " + std::to_string(*id) + " of an interrupted create");
    }
  }
  if (ec) return Status::Internal("listing '" + root_ + "/maps': " + ec.message());
  return Status::Ok();
}

Result<std::unique_ptr<KvStore>> Catalog::OpenMap(uint32_t id, bool create) const {
  const std::string dir = MapDir(id);
  if (create && fs::exists(dir)) return Status::Internal("map directory '" + dir + "' already exists");
  if (!create && !fs::exists(dir)) return Status::Corruption("its data directory '" + dir + "' is missing");
  storage::StoreOptions so = base_;
  so.path = dir;
  so.create_if_missing = create;
  return KvStore::Open(so);
}

Status Catalog::Add(const std::string& name, uint32_t id) {
  KvStore::Batch b;
  std::string v, next;
  storage::AppendBe32(&v, id);
  storage::AppendBe32(&next, std::max(next_id_, id + 1));
  b.Put(Cf::kMeta, keys::MapRecord(name), v);
  b.Put(Cf::kMeta, keys::Counter(keys::kNextMapId), next);
  DELTAMAP_RETURN_IF_ERROR(kv_->Write(b, true));
  maps_[name] = id;
  next_id_ = std::max(next_id_, id + 1);
  return Status::Ok();
}

Status Catalog::Remove(const std::string& name, uint32_t id, const std::function<void(const std::string&)>& log) {
  const fs::path dir = MapDir(id), gone = dir.string() + kGone;
  std::error_code ec;
  if (fs::exists(dir)) {
    fs::rename(dir, gone, ec);
    if (ec) return Status::Internal("renaming '" + dir.string() + "': " + ec.message());
  } else {
    fs::create_directory(gone, ec);  // a failed map without a directory: the marker alone
  }
  // Empty it but keep the directory: it marks the deletion until the entry is gone.
  for (const auto& f : fs::directory_iterator(gone, ec)) DELTAMAP_RETURN_IF_ERROR(RemoveAll(f.path()));
  maps_.erase(name);
  KvStore::Batch b;
  b.Delete(Cf::kMeta, keys::MapRecord(name));
  b.Put(Cf::kMeta, keys::Tombstone(id), name);
  if (Status s = kv_->Write(b, true); !s.ok()) {
    if (log) log("map '" + name + "' deleted; its catalog entry goes at the next start: " + s.message());
    return Status::Ok();
  }
  deleted_.insert(id);
  fs::remove(gone, ec);
  return Status::Ok();
}

Status Catalog::AddTombstones(const std::vector<uint32_t>& ids) {
  KvStore::Batch b;
  uint32_t next = next_id_;
  for (uint32_t id : ids) {
    if (deleted_.count(id)) continue;
    b.Put(Cf::kMeta, keys::Tombstone(id), std::string());
    next = std::max(next, id + 1);
  }
  if (b.Count() == 0) return Status::Ok();
  std::string v;
  storage::AppendBe32(&v, next);
  b.Put(Cf::kMeta, keys::Counter(keys::kNextMapId), v);
  DELTAMAP_RETURN_IF_ERROR(kv_->Write(b, true));
  deleted_.insert(ids.begin(), ids.end());
  next_id_ = next;
  return Status::Ok();
}

Status Catalog::Close() { return kv_ ? kv_->Close() : Status::Ok(); }

}  // namespace deltamap::api
