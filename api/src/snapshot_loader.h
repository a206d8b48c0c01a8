// Reading a map store back: the records and staging manifests found at
// open, the clean-up of vectors no record references (a commit that died
// before publishing), and the loading of one map's served generation from
// its stored vectors, PCA, positions and index blob. A damaged map fails on
// its own (the caller marks it failed); nothing here writes except the
// orphan clean-up and the rewrite of an index blob that had to be rebuilt.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "deltamap/api/map_store.h"
#include "deltamap/base/status.h"
#include "deltamap/storage/kv_store.h"
#include "map_record.h"
#include "staging.h"

namespace deltamap::api {

using EventLog = std::function<void(const std::string& event, const std::string& map, const std::string& detail)>;

// What one map's database holds besides its vectors: the record (an
// undecodable or missing one as its error) and the staging manifests by
// traverse name.
struct StoredMap {
  Result<MapRecord> record = Status::Corruption("not read");
  std::map<std::string, Manifest> staging;
};
Result<StoredMap> ReadStoredMap(const storage::KvStore& kv, const std::string& name);

// Deletes the vectors of every traverse id of the map that the record does
// not reference (an interrupted commit). Returns how many traverses went.
Result<size_t> RemoveOrphanVectors(storage::KvStore& kv, const MapRecord& record, bool sync);

// Every committed vector of a record, in index row order. Any bad key or
// value is kCorruption naming the traverse and row.
Status LoadVectors(const storage::KvStore& kv, const MapRecord& r, index::Matrix* out);

// The served generation of a record: PCA, positions, frame ids, vectors and
// the index (loaded from its blob, or rebuilt and rewritten when the blob is
// missing or damaged, logged as "index_rebuilt").
Result<std::shared_ptr<const MapSnapshot>> LoadSnapshot(storage::KvStore& kv, const MapStoreOptions& opts,
                                                        const std::string& name, const MapRecord& r);

}  // namespace deltamap::api
