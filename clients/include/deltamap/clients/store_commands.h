// `deltamap store` subcommands: offline administration of a map store
// directory (create, ingest with resumable chunked upload and progress,
// positions, status, delete, backup, match). Each opens the store, does one
// thing and closes it; the directory must not be held by a running server.
#pragma once

#include <iosfwd>
#include <string>

#include "deltamap/api/map_store.h"
#include "deltamap/api/matcher.h"
#include "deltamap/base/status.h"

namespace deltamap::clients {

Status StoreCreate(const std::string& dir, const std::string& map, const api::MapConfig& cfg, std::ostream& out);
// Streams `npy` in chunks of `chunk` frames (never whole in memory), resuming
// after the frames already staged for this traverse, then commits.
Status StoreIngest(const std::string& dir, const std::string& map, const std::string& traverse, const std::string& npy,
                   size_t chunk, std::ostream& out);
Status StorePositions(const std::string& dir, const std::string& map, const std::string& traverse,
                      const std::string& npy, std::ostream& out);
// N x 1 external frame ids or timestamps (any accepted dtype, kept as float64).
Status StoreFrameIds(const std::string& dir, const std::string& map, const std::string& traverse,
                     const std::string& npy, std::ostream& out);
Status StoreStatus(const std::string& dir, const std::string& map, std::ostream& out);  // map empty = all
Status StoreDelete(const std::string& dir, const std::string& map, const std::string& traverse, std::ostream& out);
Status StoreBackup(const std::string& dir, const std::string& to, std::ostream& out);
// Restores backup `id` (0 = the newest) of a backup directory written by
// POST /v1/admin/backups into the new data directory `to`, and checks that
// it opens with every map of the manifest at its generation.
Status StoreRestore(const std::string& backup_dir, uint64_t id, const std::string& to, std::ostream& out);
// Matches a query traverse against the map; writes the `deltamap match` CSV
// (match = frame within the matched traverse).
Status StoreMatch(const std::string& dir, const std::string& map, const std::string& query_npy,
                  const api::MatchParams& params, const std::string& out_csv, std::ostream& out);

}  // namespace deltamap::clients
