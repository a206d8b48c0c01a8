// BackupPuller: keeps a local copy of a replica group writer's backup
// directory, over HTTP with the admin key (--backup-transfer http;
// docs/scaling.md), so the members need no shared volume. Each member's
// --backup-dir is its own; a follower mirrors the writer's into it before
// each look for a newer backup, and a follower elected writer goes on
// publishing into it.
//
// Mirror(): GET /v1/admin/backup-files, then every file the copy lacks, or
// holds at another size, in pieces of at most 8 MiB (GET
// /v1/admin/backup-file) into <path>.part, renamed when whole (small files
// are compared by content too: two writers may have written different ones
// under one name, e.g. a deposed writer's unreplicated manifest); the
// manifests last, so a manifest is there only once every file it names is;
// then the files the writer no longer lists are removed. BackupEngine's
// files never change once written, so a name and a size identify one; the
// restore verifies every checksum anyway. One thread.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "deltamap/base/status.h"

namespace deltamap::server {

class BackupPuller {
 public:
  BackupPuller(std::string local_dir, std::string admin_key, double timeout_s)
      : dir_(std::move(local_dir)), key_(std::move(admin_key)), timeout_s_(timeout_s) {}

  struct Pass {
    uint64_t files_fetched = 0, bytes_fetched = 0, files_removed = 0;
  };
  // Makes the local directory a copy of the one served at `address`
  // (HOST:PORT). A failure leaves the copy as consistent as before it.
  Result<Pass> Mirror(const std::string& address);

 private:
  Status Fetch(const std::string& host, const std::string& port, const std::string& path, uint64_t size,
               Pass* pass);
  std::vector<std::pair<std::string, std::string>> Auth() const {
    if (key_.empty()) return {};
    return {{"Authorization", "Bearer " + key_}};
  }
  const std::string dir_, key_;
  const double timeout_s_;
};

}  // namespace deltamap::server
