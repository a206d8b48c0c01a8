// The catalog of a data directory: which maps exist, by name and id, and
// where each one's own database lives. Layout (docs/storage_format.md):
//
//   <data>/catalog/     a KvStore: 'M' name -> be32(id), 'C' next_map_id,
//                       'D' be32(id) -> name of each deleted map (tombstones)
//   <data>/maps/<id>/   a KvStore per map: its record, staging, vectors, blobs
//   <data>/maps/<id>.gone/  a deletion in progress (finished at the next open)
//
// One database per map means a damaged or missing file fails only that map,
// a deletion frees its space without writing to it (even on a full disk),
// and a map can be copied or moved alone. Creating a map writes its database
// first and the catalog entry last; deleting renames its directory first and
// removes the catalog entry after; Open() finishes or undoes whichever was
// interrupted. Not thread-safe: the map store serialises calls.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <set>
#include <vector>
#include <string>

#include "deltamap/base/status.h"
#include "deltamap/storage/kv_store.h"

namespace deltamap::api {

class Catalog {
 public:
  // Opens (creating) the catalog under `root`, then removes map directories
  // no entry names (an interrupted create) and finishes interrupted deletions.
  // `log` gets one line per directory cleaned up. A directory in the older
  // single-database layout is kFailedPrecondition naming it.
  static Result<std::unique_ptr<Catalog>> Open(const std::string& root, const storage::StoreOptions& base,
                                               const std::function<void(const std::string&)>& log);

  const std::map<std::string, uint32_t>& maps() const { return maps_; }
  uint32_t next_id() const { return next_id_; }
  // Ids of the maps deleted from this catalog (or from the one it was
  // restored from): a backup that lacks one of them lacks it on purpose.
  const std::set<uint32_t>& deleted() const { return deleted_; }
  std::string MapDir(uint32_t id) const;

  // Opens the database of map `id`; create = a new map (its directory must not exist).
  Result<std::unique_ptr<storage::KvStore>> OpenMap(uint32_t id, bool create) const;
  // Records map `name` as `id` (durable); the next id becomes id + 1.
  Status Add(const std::string& name, uint32_t id);
  // Deletes map `name` of id `id`, whose database is closed: its directory
  // is renamed away and emptied (space is back at once), then the entry
  // goes. Ok once the rename is done; a failure after it is finished by the
  // next Open().
  Status Remove(const std::string& name, uint32_t id, const std::function<void(const std::string&)>& log);
  // Records maps deleted elsewhere (a backup's `deleted` list a follower
  // takes): tombstones only, no directory is touched. Durable.
  Status AddTombstones(const std::vector<uint32_t>& ids);
  // The catalog's own database.
  storage::KvStore& kv() { return *kv_; }
  Status Close();

 private:
  Catalog() = default;
  Status Clean(const std::function<void(const std::string&)>& log);

  std::string root_;
  storage::StoreOptions base_;
  std::unique_ptr<storage::KvStore> kv_;
  std::map<std::string, uint32_t> maps_;
  std::set<uint32_t> deleted_;
  uint32_t next_id_ = 1;
};

}  // namespace deltamap::api
