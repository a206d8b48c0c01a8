// Follower: serves the newest backup of a backup directory (api/backups.h)
// and takes each newer one as it appears, map by map, without dropping
// sessions: only the maps whose generation changed are restored, each alone,
// opened beside the copy being served and swapped in (MapStore::InstallMap),
// so a change costs the store's memory plus the changed map's, not twice
// the store; sessions already open keep the snapshot they pinned, new ones
// get the new generation. The index blobs come with each backup, so no
// index is ever rebuilt. The REST layer serves a follower read-only.
//
// A backup is taken only when it may follow the one served
// (CheckSuccession): its id and term are newer or equal, and every map
// served is still in it at the same or a newer generation unless its
// manifest records the map's deletion. Any other is refused and reported
// (State::refused, State::refusal), never served; a manifest that cannot be
// read is skipped and reported (State::damaged).
//
// Local layout, under the follower's own data directory:
//
//   <data_dir>/replica/<n>/          the store served: a data directory
//                                    (n: the first backup it held; 0 when
//                                    it started empty)
//   <data_dir>/replica/<n>/RESTORED  the manifest of what it holds,
//                                    rewritten after each backup taken
//
// At Open() the newest complete copy is served at once (a restart needs no
// restore when no newer backup exists); incomplete and older copies are
// removed. Poll() runs on one thread; state() from any.
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <vector>

#include "deltamap/api/backups.h"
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
    uint64_t serving_term = 0;    // the term of the backup served
    uint64_t newest = 0;          // newest backup id seen in backup_dir
    bool current = false;         // the last Poll() found no newer backup it could take
    uint64_t refused = 0;         // manifests refused since Open()
    std::string refusal;          // why the last one was refused
    std::vector<std::string> damaged;  // manifests of backup_dir that cannot be read, as of the last Poll()
    int64_t last_poll = 0;        // seconds since the epoch of the last Poll()
    double last_restore_s = 0.0;  // restore + open time of the last swap
    uint64_t maps_restored = 0;   // maps restored and swapped in since Open() (only changed ones are)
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
  // The manifest of what the store holds (id 0 before the first backup).
  BackupManifest serving_manifest() const;
  // The store now holds `m`, a backup made of it (a writer publishing its
  // own backups from the store it serves): recorded as served without a
  // restore, so the next Poll() takes only a newer one.
  void Published(const BackupManifest& m);

 private:
  Follower() = default;
  Result<bool> PollLocked(State* st);
  // Makes the store served hold backup `next`: each map whose copy differs
  // is restored alone and swapped in (MapStore::InstallMap), maps it lacks
  // are removed, its deletions recorded, and the marker rewritten last.
  Status TakeMapByMap(const BackupManifest& next, State* st);
  // The newest backup of `backups` that may follow `served`, or null; every
  // newer one is refused into *st.
  const BackupManifest* Choose(const std::vector<BackupManifest>& backups, const BackupManifest& served, State* st);
  Options opts_;
  std::unique_ptr<MapStore> store_;
  std::string serving_dir_;
  mutable std::mutex mu_;  // guards state_ and served_
  State state_;
  BackupManifest served_;
  std::set<uint64_t> refused_ids_;  // counted once each (Poll's thread only)
};

}  // namespace deltamap::api
