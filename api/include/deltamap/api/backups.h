// Backups of a live map store into a backup directory, and restores of them
// (docs/scaling.md). A writer adds backups (POST /v1/admin/backups);
// followers restore the newest one (api/follower.h). Layout:
//
//   <dir>/catalog/           RocksDB BackupEngine directory of the catalog's database
//   <dir>/maps/<id>/         the same for the database of map <id>
//   <dir>/manifests/<n>.json backup n: the BackupEngine backup of every
//                            database and each map's generation; written
//                            last, so a backup without its manifest does not exist
//   <dir>/pending/<id>/<traverse>.f32  the staged frames of a commit that was
//                            building (raw float32 rows), for the next writer
//   <dir>/LOCK               held (flock) while a backup is written
//
// Incremental: each BackupEngine directory shares table and blob files
// between its backups (same name, size and checksum), so a backup copies only
// the files written since the last one, plus a few small ones per database.
// Staging files (uploads in progress) live outside the databases and are
// never part of a backup. One writer per directory; any number of readers,
// also while a backup is being written: they see only complete manifests,
// and the `keep` newest backups stay restorable.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "deltamap/api/map_store.h"
#include "deltamap/base/status.h"

namespace deltamap::api {

struct BackupManifest {
  struct Map {
    std::string name;
    uint32_t id = 0;
    uint64_t generation = 0;
    uint64_t frames = 0;
    uint32_t backup = 0;  // BackupEngine backup id in <dir>/maps/<id>
    uint64_t size = 0;    // bytes of that backup's files
  };
  uint64_t id = 0;
  int64_t created = 0;  // seconds since the epoch
  std::string node;     // the writer's --node-id
  // The writer's election term in a replica group (0 outside one): a
  // manifest of an older term than one already taken is refused.
  uint64_t term = 0;
  // Ids of the maps deleted on purpose (the catalog's tombstones): a map a
  // later backup lacks must be one of them.
  std::vector<uint32_t> deleted;
  // Commits acknowledged and building when the backup was taken: their
  // staged frames are in `file` (raw float32 rows, relative to the backup
  // directory), so the next writer can build them if this one dies.
  struct Pending {
    std::string map;
    uint32_t id = 0;
    std::string traverse;
    uint64_t frames = 0;
    std::string file;
  };
  std::vector<Pending> pending;
  uint32_t catalog_backup = 0;
  std::vector<Map> maps;
  uint64_t size = 0;         // bytes every file of this backup holds, shared with others or not
  uint64_t bytes_added = 0;  // bytes this backup added to the directory
  double seconds = 0.0;      // time it took
};

struct BackupOptions {
  std::string dir;
  // Newest backups kept; older manifests, and files only they need, are
  // removed after each backup. At least 2, so the newest stays restorable
  // while the next one is written. Default: 4.
  uint32_t keep = 4;
  std::string node;  // recorded in the manifest
  uint64_t term = 0;  // recorded in the manifest; a directory whose newest manifest has a larger one refuses
  // Pending commits to list even though this store does not build them (yet):
  // a new writer resuming its predecessor's, until its own build of them runs.
  std::vector<BackupManifest::Pending> carry;
};

// Whether `next` may follow `prev` (a backup taken or served before it): its
// id and term do not go backwards, and it keeps every map of `prev` at the
// same or a newer generation unless the map's id is in next.deleted. Ok, or
// kFailedPrecondition saying what `next` would lose.
Status CheckSuccession(const BackupManifest& prev, const BackupManifest& next);

// Adds a consistent backup of `store` to opts.dir (created if missing):
// the catalog and each map as of the moment its turn comes, each map under
// its write lock (MapStore::VisitDatabases). kFailedPrecondition when
// another backup into the directory is being written (by this process or
// another), and when the backup would not succeed the directory's newest
// (CheckSuccession: a store started empty, or a writer of an older term):
// then no manifest is written and the directory's backups stay as they
// were. kInvalidArgument for keep < 2. Retention (the `keep` newest, and
// only the files they need) runs after the manifest is written; when it
// fails the backup still stands and *retention_error says why.
Result<BackupManifest> CreateBackup(MapStore& store, const BackupOptions& opts,
                                    std::string* retention_error = nullptr);

// What a backup of `store` would hold, in a few bytes: it changes whenever a
// map is created, deleted (also deleted and created again under the same
// name: a new id), committed or changes state, so a writer backs up only
// when it differs from the last backup's.
std::string BackupSignature(const MapStore& store);

// The backups of `dir`, oldest first (a missing directory has none). A
// manifest that cannot be read or parsed is skipped; *damaged (when given)
// gets one line per such file, naming it and what is wrong.
Result<std::vector<BackupManifest>> ListBackups(const std::string& dir, std::vector<std::string>* damaged = nullptr);

// Restores backup `m` of `dir` into `target`, which must not exist yet: a
// data directory MapStore::Open() opens, with every file's checksum verified
// on the way. The index blobs come with it, so opening it loads indexes and
// never rebuilds them. The restore goes into `target` + kRestoringSuffix and
// is renamed into place at the end: when it fails, neither exists after it.
inline constexpr const char* kRestoringSuffix = ".restoring";
Status RestoreBackup(const std::string& dir, const BackupManifest& m, const std::string& target);
// Restores one map of a backup of `dir` into `db_dir` (which must not
// exist): that map's database, checksums verified; for MapStore::InstallMap.
Status RestoreMapBackup(const std::string& dir, const BackupManifest::Map& map, const std::string& db_dir);

// The manifest's JSON (the file, and the answers of /v1/admin/backups).
std::string BackupManifestJson(const BackupManifest& m);
Result<BackupManifest> ParseBackupManifest(std::string_view text);

}  // namespace deltamap::api
