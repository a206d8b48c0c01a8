// Backups: the manifest codec, the directory lock, CreateBackup (every
// database through MapStore::VisitDatabases, then the manifest, then
// retention), ListBackups and RestoreBackup.
#include "deltamap/api/backups.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "wire_json.h"

namespace deltamap::api {
namespace fs = std::filesystem;
using wire::Json;
using wire::OJson;

namespace {

std::string ManifestPath(const std::string& dir, uint64_t id) {
  return dir + "/manifests/" + std::to_string(id) + ".json";
}
std::string MapBackupDir(const std::string& dir, uint32_t map_id) { return dir + "/maps/" + std::to_string(map_id); }

// Bytes of every regular file under `dir`.
uint64_t DirectoryBytes(const std::string& dir) {
  uint64_t n = 0;
  std::error_code ec;
  for (fs::recursive_directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    std::error_code fec;
    if (it->is_regular_file(fec)) n += it->file_size(fec);
  }
  return n;
}

// flock(2) on <dir>/LOCK for the lifetime of the object.
class DirLock {
 public:
  explicit DirLock(const std::string& dir) : fd_(::open((dir + "/LOCK").c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644)) {}
  ~DirLock() {
    if (fd_ >= 0) ::close(fd_);  // releases the lock
  }
  DirLock(const DirLock&) = delete;
  DirLock& operator=(const DirLock&) = delete;
  Status Acquire(const std::string& dir) {
    if (fd_ < 0) return Status::Internal("cannot open '" + dir + "/LOCK'");
    if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
      return Status::FailedPrecondition("a backup into '" + dir + "' is being written; try again when it is done");
    }
    return Status::Ok();
  }

 private:
  int fd_;
};

// Writes `text` to `path` through a temporary file, fsynced, then renamed:
// readers see the whole file or none.
Status WriteFileAtomically(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return Status::Internal("cannot create '" + tmp + "'");
  const bool ok = ::write(fd, text.data(), text.size()) == static_cast<ssize_t>(text.size()) && ::fsync(fd) == 0;
  ::close(fd);
  if (!ok || std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    return Status::Internal("cannot write '" + path + "'");
  }
  const int dfd = ::open(fs::path(path).parent_path().c_str(), O_RDONLY | O_CLOEXEC);
  if (dfd >= 0) {
    (void)::fsync(dfd);
    ::close(dfd);
  }
  return Status::Ok();
}

// Manifest ids present in <dir>/manifests, ascending.
std::vector<uint64_t> ManifestIds(const std::string& dir) {
  std::vector<uint64_t> ids;
  std::error_code ec;
  for (fs::directory_iterator it(dir + "/manifests", ec), end; !ec && it != end; it.increment(ec)) {
    const std::string f = it->path().filename().string();
    if (f.size() < 6 || f.compare(f.size() - 5, 5, ".json") != 0) continue;
    const std::string stem = f.substr(0, f.size() - 5);
    if (stem.empty() || stem.size() > 18 || !std::all_of(stem.begin(), stem.end(), ::isdigit)) continue;
    ids.push_back(std::stoull(stem));
  }
  std::sort(ids.begin(), ids.end());
  return ids;
}

Result<BackupManifest> ReadManifest(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::NotFound("cannot read '" + path + "'");
  std::stringstream ss;
  ss << in.rdbuf();
  auto m = ParseBackupManifest(ss.str());
  if (!m.ok()) return Status::Corruption("backup manifest '" + path + "': " + m.status().message());
  return m;
}

// Keeps the newest `keep` manifests that parse, then only the BackupEngine
// backups and map directories they name: a backup a kept manifest names is
// never deleted, however many others a failed backup left behind.
// Manifests go first, so no reader picks a backup whose files are being
// removed. A damaged manifest is left where it is (ListBackups reports it).
Status Retain(const std::string& dir, uint32_t keep) {
  DELTAMAP_ASSIGN_OR_RETURN(std::vector<BackupManifest> all, ListBackups(dir));
  if (all.size() > keep) {
    for (size_t i = 0; i + keep < all.size(); ++i) std::remove(ManifestPath(dir, all[i].id).c_str());
    all.erase(all.begin(), all.end() - keep);
  }
  std::set<uint32_t> catalogs;
  std::map<std::string, std::set<uint32_t>> maps;
  std::set<std::string> pending;
  for (const auto& m : all) {
    catalogs.insert(m.catalog_backup);
    for (const auto& e : m.maps) maps[std::to_string(e.id)].insert(e.backup);
    for (const auto& p : m.pending) pending.insert(p.file);
  }
  std::error_code pec;
  for (fs::recursive_directory_iterator it(dir + "/pending", pec), end; !pec && it != end; it.increment(pec)) {
    std::error_code rec;
    if (it->is_regular_file(rec) && !pending.count(fs::relative(it->path(), dir, rec).generic_string()))
      fs::remove(it->path(), rec);  // a build that was published: no kept backup names its frames
  }
  DELTAMAP_RETURN_IF_ERROR(storage::KvStore::KeepBackups(dir + "/catalog", catalogs));
  std::error_code ec;
  for (fs::directory_iterator it(dir + "/maps", ec), end; !ec && it != end; it.increment(ec)) {
    const auto wanted = maps.find(it->path().filename().string());
    if (wanted == maps.end()) {
      std::error_code rec;
      fs::remove_all(it->path(), rec);  // a deleted map: no kept backup names it
    } else {
      DELTAMAP_RETURN_IF_ERROR(storage::KvStore::KeepBackups(it->path().string(), wanted->second));
    }
  }
  return Status::Ok();
}

// A commit building: its staged frames into <dir>/pending/<id>/<traverse>.f32
// (once: a file of the right size is there from an earlier backup), and an
// entry in the manifest.
Status KeepPending(const MapStore& store, const std::string& dir, const MapStore::DatabaseRef& db,
                   BackupManifest* m) {
  const std::string file = "pending/" + std::to_string(db.id) + "/" + db.committing + ".f32";
  const std::string path = dir + "/" + file;
  auto status = store.GetStatus(db.map);
  if (!status.ok()) return status.status();
  uint64_t frames = 0;
  for (const auto& [t, n] : status->staging) frames = t == db.committing ? n : frames;
  std::error_code ec;
  const uint64_t want = frames * status->config.dim * sizeof(float);
  if (frames == 0) return Status::Ok();  // published meanwhile
  if (!fs::exists(path, ec) || fs::file_size(path, ec) != want) {
    auto rows = store.ExportStaged(db.map, db.committing, path);
    if (!rows.ok() && rows.status().code() == StatusCode::kNotFound) return Status::Ok();  // published meanwhile
    if (!rows.ok()) return rows.status();
    frames = *rows;
  }
  m->pending.push_back({db.map, db.id, db.committing, frames, file});
  return Status::Ok();
}

// The entry of map db in backup `prev` when it holds db's generation.
const BackupManifest::Map* SameGeneration(const BackupManifest* prev, const MapStore::DatabaseRef& db) {
  if (!prev) return nullptr;
  for (const auto& e : prev->maps)
    if (e.id == db.id && e.generation == db.generation) return &e;
  return nullptr;
}

}  // namespace

OJson PendingJson(const std::vector<BackupManifest::Pending>& pending) {
  OJson out = OJson::array();
  for (const auto& p : pending) {
    out.push_back({{"map", p.map}, {"id", p.id}, {"traverse", p.traverse}, {"frames", p.frames}, {"file", p.file}});
  }
  return out;
}

Status ParsePending(const Json& j, std::vector<BackupManifest::Pending>* out) {
  if (!j.is_array()) return Status::InvalidArgument("'pending' is not an array");
  for (const Json& e : j) {
    if (!e.is_object()) return Status::InvalidArgument("a 'pending' entry is not an object");
    BackupManifest::Pending p;
    DELTAMAP_RETURN_IF_ERROR(wire::ReadString(e, "map", &p.map));
    DELTAMAP_RETURN_IF_ERROR(wire::ReadIntAs(e, "id", 1, UINT32_MAX, &p.id));
    DELTAMAP_RETURN_IF_ERROR(wire::ReadString(e, "traverse", &p.traverse));
    DELTAMAP_RETURN_IF_ERROR(wire::ReadUint(e, "frames", &p.frames));
    DELTAMAP_RETURN_IF_ERROR(wire::ReadString(e, "file", &p.file));
    if (p.map.empty() || p.traverse.empty() || p.file.rfind("pending/", 0) != 0 || p.file.find("..") != std::string::npos)
      return Status::InvalidArgument("a 'pending' entry lacks its map or traverse, or names a file outside pending/");
    out->push_back(std::move(p));
  }
  return Status::Ok();
}

std::string BackupManifestJson(const BackupManifest& m) {
  OJson maps = OJson::array();
  for (const auto& e : m.maps) {
    maps.push_back({{"name", e.name},
                    {"id", e.id},
                    {"generation", e.generation},
                    {"frames", e.frames},
                    {"backup", e.backup},
                    {"size", e.size}});
  }
  OJson j = {{"format", 1},
             {"id", m.id},
             {"created", m.created},
             {"node", m.node},
             {"term", m.term},
             {"deleted", m.deleted},
             {"pending", PendingJson(m.pending)},
             {"catalog_backup", m.catalog_backup},
             {"maps", maps},
             {"size", m.size},
             {"bytes_added", m.bytes_added},
             {"seconds", m.seconds}};
  return wire::Dump(j);
}

Result<BackupManifest> ParseBackupManifest(std::string_view text) {
  DELTAMAP_ASSIGN_OR_RETURN(Json j, wire::ParseObject(text));
  BackupManifest m;
  int64_t format = 0;
  DELTAMAP_RETURN_IF_ERROR(wire::ReadInt(j, "format", 0, 1 << 20, &format));
  if (format != 1) return Status::InvalidArgument("manifest format " + std::to_string(format) + " is not 1");
  DELTAMAP_RETURN_IF_ERROR(wire::ReadUint(j, "id", &m.id));
  DELTAMAP_RETURN_IF_ERROR(wire::ReadInt(j, "created", 0, INT64_MAX, &m.created));
  DELTAMAP_RETURN_IF_ERROR(wire::ReadString(j, "node", &m.node));
  if (j.contains("term")) DELTAMAP_RETURN_IF_ERROR(wire::ReadUint(j, "term", &m.term));
  if (j.contains("pending")) DELTAMAP_RETURN_IF_ERROR(ParsePending(j["pending"], &m.pending));
  if (j.contains("deleted")) {
    if (!j["deleted"].is_array()) return Status::InvalidArgument("'deleted' is not an array");
    for (const Json& d : j["deleted"]) {
      if (!d.is_number_unsigned() || d.get<uint64_t>() == 0 || d.get<uint64_t>() > UINT32_MAX)
        return Status::InvalidArgument("a 'deleted' entry is not a map id");
      m.deleted.push_back(d.get<uint32_t>());
    }
  }
  DELTAMAP_RETURN_IF_ERROR(wire::ReadIntAs(j, "catalog_backup", 1, UINT32_MAX, &m.catalog_backup));
  DELTAMAP_RETURN_IF_ERROR(wire::ReadUint(j, "size", &m.size));
  DELTAMAP_RETURN_IF_ERROR(wire::ReadUint(j, "bytes_added", &m.bytes_added));
  DELTAMAP_RETURN_IF_ERROR(wire::ReadDouble(j, "seconds", &m.seconds));
  if (!j.contains("maps") || !j["maps"].is_array()) return Status::InvalidArgument("manifest has no 'maps' array");
  for (const Json& e : j["maps"]) {
    if (!e.is_object()) return Status::InvalidArgument("a 'maps' entry is not an object");
    BackupManifest::Map mm;
    DELTAMAP_RETURN_IF_ERROR(wire::ReadString(e, "name", &mm.name));
    DELTAMAP_RETURN_IF_ERROR(wire::ReadIntAs(e, "id", 1, UINT32_MAX, &mm.id));
    DELTAMAP_RETURN_IF_ERROR(wire::ReadUint(e, "generation", &mm.generation));
    DELTAMAP_RETURN_IF_ERROR(wire::ReadUint(e, "frames", &mm.frames));
    DELTAMAP_RETURN_IF_ERROR(wire::ReadIntAs(e, "backup", 1, UINT32_MAX, &mm.backup));
    DELTAMAP_RETURN_IF_ERROR(wire::ReadUint(e, "size", &mm.size));
    if (mm.name.empty() || mm.id == 0 || mm.backup == 0)
      return Status::InvalidArgument("a 'maps' entry lacks name, id or backup");
    m.maps.push_back(std::move(mm));
  }
  if (m.id == 0 || m.catalog_backup == 0) return Status::InvalidArgument("manifest lacks 'id' or 'catalog_backup'");
  return m;
}

Status CheckSuccession(const BackupManifest& prev, const BackupManifest& next) {
  const std::string what = "backup " + std::to_string(next.id) + " (term " + std::to_string(next.term) + ")";
  if (next.id <= prev.id)
    return Status::FailedPrecondition(what + " is not newer than backup " + std::to_string(prev.id));
  if (next.term < prev.term) {
    return Status::FailedPrecondition(what + " is of an older term than backup " + std::to_string(prev.id) +
                                      " (term " + std::to_string(prev.term) + "): its writer was deposed");
  }
  const std::set<uint32_t> deleted(next.deleted.begin(), next.deleted.end());
  std::map<uint32_t, const BackupManifest::Map*> by_id;
  for (const auto& e : next.maps) by_id[e.id] = &e;
  for (const auto& e : prev.maps) {
    const auto it = by_id.find(e.id);
    if (it == by_id.end() && !deleted.count(e.id)) {
      return Status::FailedPrecondition(what + " lacks map '" + e.name + "' (id " + std::to_string(e.id) +
                                        ") of backup " + std::to_string(prev.id) + " and records no delete of it");
    }
    if (it != by_id.end() && it->second->generation < e.generation) {
      return Status::FailedPrecondition(what + " holds map '" + e.name + "' at generation " +
                                        std::to_string(it->second->generation) + ", older than the " +
                                        std::to_string(e.generation) + " of backup " + std::to_string(prev.id));
    }
  }
  return Status::Ok();
}

Result<BackupManifest> CreateBackup(MapStore& store, const BackupOptions& opts, std::string* retention_error) {
  if (opts.keep < 2) return Status::InvalidArgument("keep must be at least 2 (the newest stays restorable)");
  std::error_code ec;
  fs::create_directories(opts.dir + "/manifests", ec);
  if (!ec) fs::create_directories(opts.dir + "/maps", ec);
  if (ec) return Status::Internal("creating backup directory '" + opts.dir + "': " + ec.message());
  DirLock lock(opts.dir);
  DELTAMAP_RETURN_IF_ERROR(lock.Acquire(opts.dir));
  const auto t0 = std::chrono::steady_clock::now();
  const uint64_t before = DirectoryBytes(opts.dir);
  BackupManifest m;
  const std::vector<uint64_t> ids = ManifestIds(opts.dir);
  m.id = ids.empty() ? 1 : ids.back() + 1;
  m.node = opts.node;
  m.term = opts.term;
  m.created =
      std::chrono::duration_cast<std::chrono::seconds>(std::chrono::system_clock::now().time_since_epoch()).count();
  DELTAMAP_ASSIGN_OR_RETURN(std::vector<BackupManifest> listed, ListBackups(opts.dir));
  const BackupManifest* prev = listed.empty() ? nullptr : &listed.back();
  DELTAMAP_RETURN_IF_ERROR(store.VisitDatabases([&](const MapStore::DatabaseRef& db) -> Status {
    // A map being built serves the generation the last backup holds: that
    // backup's copy stands for it, so a long build holds up only its own map.
    if (!db.committing.empty()) DELTAMAP_RETURN_IF_ERROR(KeepPending(store, opts.dir, db, &m));
    if (const BackupManifest::Map* same = db.building ? SameGeneration(prev, db) : nullptr) {
      m.maps.push_back(*same);
      m.size += same->size;
      return Status::Ok();
    }
    const std::string to = db.id == 0 ? opts.dir + "/catalog" : MapBackupDir(opts.dir, db.id);
    DELTAMAP_ASSIGN_OR_RETURN(storage::BackupInfo info, db.kv->Backup(to));
    m.size += info.size;
    if (db.id == 0) {
      m.catalog_backup = info.id;
      m.deleted = db.deleted;
    } else {
      m.maps.push_back({db.map, db.id, db.generation, db.frames, info.id, info.size});
    }
    return Status::Ok();
  }));
  const uint64_t after = DirectoryBytes(opts.dir);
  m.bytes_added = after > before ? after - before : 0;
  m.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  for (const auto& c : opts.carry) {
    const bool listed = std::any_of(m.pending.begin(), m.pending.end(), [&](const auto& p) { return p.file == c.file; });
    if (!listed) m.pending.push_back(c);
  }
  if (prev) {
    if (Status s = CheckSuccession(*prev, m); !s.ok()) {
      return Status::FailedPrecondition(
          "not backing up into '" + opts.dir + "': " + s.message() +
          "; restore the newest backup first (deltamap store restore), or delete the map on purpose");
    }
  }
  DELTAMAP_RETURN_IF_ERROR(WriteFileAtomically(ManifestPath(opts.dir, m.id), BackupManifestJson(m)));
  if (Status s = Retain(opts.dir, opts.keep); !s.ok() && retention_error) *retention_error = s.ToString();
  return m;
}

std::string BackupSignature(const MapStore& store) {
  std::string sig;
  for (const auto& m : store.List()) {
    const auto id = store.MapId(m.name);
    sig += m.name + ":" + (id.ok() ? std::to_string(*id) : "-") + ":" + std::to_string(m.generation) + ":" +
           MapStateName(m.state) + ";";
  }
  return sig;
}

Result<std::vector<BackupManifest>> ListBackups(const std::string& dir, std::vector<std::string>* damaged) {
  std::vector<BackupManifest> out;
  for (uint64_t id : ManifestIds(dir)) {
    auto m = ReadManifest(ManifestPath(dir, id));
    if (!m.ok() && m.status().code() == StatusCode::kNotFound) continue;  // removed by retention meanwhile
    if (!m.ok() || m->id != id) {
      if (damaged) {
        damaged->push_back(m.ok() ? "'" + ManifestPath(dir, id) + "' names backup " + std::to_string(m->id)
                                  : m.status().message());
      }
      continue;
    }
    out.push_back(std::move(m).value());
  }
  return out;
}

namespace {

// Every database of backup m into `to` (which must not exist).
Status RestoreInto(const std::string& dir, const BackupManifest& m, const std::string& to) {
  std::error_code ec;
  fs::create_directories(to + "/maps", ec);
  if (ec) return Status::Internal("creating '" + to + "': " + ec.message());
  DELTAMAP_RETURN_IF_ERROR(storage::KvStore::RestoreBackup(dir + "/catalog", m.catalog_backup, to + "/catalog"));
  for (const auto& e : m.maps) {
    DELTAMAP_RETURN_IF_ERROR(
        storage::KvStore::RestoreBackup(MapBackupDir(dir, e.id), e.backup, to + "/maps/" + std::to_string(e.id)));
  }
  return Status::Ok();
}

}  // namespace

Status RestoreMapBackup(const std::string& dir, const BackupManifest::Map& map, const std::string& db_dir) {
  std::error_code ec;
  if (fs::exists(db_dir, ec)) return Status::AlreadyExists("restore target '" + db_dir + "' exists");
  Status s = storage::KvStore::RestoreBackup(MapBackupDir(dir, map.id), map.backup, db_dir);
  if (!s.ok()) fs::remove_all(db_dir, ec);
  return s;
}

Status RestoreBackup(const std::string& dir, const BackupManifest& m, const std::string& target) {
  std::error_code ec;
  if (fs::exists(target, ec)) return Status::AlreadyExists("restore target '" + target + "' exists");
  // Into a temporary directory beside it, renamed into place at the end: a
  // restore that fails leaves nothing behind, so it can simply be retried.
  const std::string tmp = target + kRestoringSuffix;
  fs::remove_all(tmp, ec);  // an earlier attempt that did not finish
  Status s = RestoreInto(dir, m, tmp);
  if (s.ok()) {
    fs::rename(tmp, target, ec);
    if (ec) s = Status::Internal("renaming '" + tmp + "' to '" + target + "': " + ec.message());
  }
  if (!s.ok()) fs::remove_all(tmp, ec);
  return s;
}

}  // namespace deltamap::api
