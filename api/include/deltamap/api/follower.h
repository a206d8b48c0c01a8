// Follower: serves the newest backup of a backup directory (api/backups.h)
// and takes each newer one as it appears, without dropping sessions: the new
// copy is restored and opened beside the one being served, then swapped in
// (MapStore::Replace); sessions already open keep the snapshot they pinned,
// new ones get the new generation. The index blobs come with each backup, so
// no index is ever rebuilt. The REST layer serves a follower read-only.
//
// Local layout, under the follower's own data directory:
//
//   <data_dir>/replica/<n>/          backup n restored: a data directory
//   <data_dir>/replica/<n>/RESTORED  written once the restore is complete
//
// At Open() the newest complete copy is served at once (a restart needs no
// restore when no newer backup exists); incomplete and older copies are
// removed. Poll() runs on one thread; state() from any.
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>

#include "deltamap/api/map_store.h"
#include "deltamap/base/status.h"

namespace deltamap::api {

class Follower {
 public:
  struct Options {
    std::string backup_dir;  // where the writer's backups appear (a local or mounted directory)
    std::string data_dir;    // this follower's own directory
    MapStoreOptions store;   // `path` is set per copy; one Engine is shared by every copy
  };
  struct State {
    uint64_t serving = 0;         // backup id served; 0 = none yet (not ready)
    uint64_t newest = 0;          // newest backup id seen in backup_dir
    int64_t last_poll = 0;        // seconds since the epoch of the last Poll()
    double last_restore_s = 0.0;  // restore + open time of the last swap
    std::string error;            // why the last Poll() failed; empty when it worked
  };

  static Result<std::unique_ptr<Follower>> Open(Options opts);
  ~Follower();

  // The store the server serves; its contents change at each swap, the
  // object stays the same.
  MapStore& store() { return *store_; }
  // Restores the newest backup if it is not the one served, opens it and
  // swaps it in; true when it did. A failed restore leaves the served copy
  // as it is and is retried at the next Poll().
  Result<bool> Poll();
  State state() const;
  const std::string& backup_dir() const { return opts_.backup_dir; }

 private:
  Follower() = default;
  Result<bool> PollLocked(State* st);
  Options opts_;
  std::unique_ptr<MapStore> store_;
  std::string serving_dir_;
  mutable std::mutex mu_;  // guards state_
  State state_;
};

}  // namespace deltamap::api
