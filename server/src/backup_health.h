// BackupHealth: whether this node's backups (a writer's) and restores (a
// follower's) work, for the metrics, the log and /readyz. Thread-safe: the
// backup loop records, housekeeping and requests read.
#pragma once

#include <cstdint>
#include <mutex>
#include <string>

namespace deltamap::server {

class BackupHealth {
 public:
  struct State {
    int64_t last_success = 0;      // seconds since the epoch of the last backup published (0: none yet)
    int64_t failing_since = 0;     // since when every backup has failed (0: the last one worked)
    uint64_t failures = 0;         // backups that failed since start
    uint64_t manifest_id = 0;      // the last one published
    uint64_t manifest_term = 0;
    std::string last_error;
  };

  void Succeeded(uint64_t id, uint64_t term);
  // Returns whether this failure starts a failing spell (to log it once).
  bool Failed(const std::string& error);
  State state() const;
  // Why /readyz says degraded: backups have failed for more than
  // `threshold_s` seconds; empty otherwise.
  std::string Degraded(double threshold_s) const;

 private:
  mutable std::mutex mu_;
  State st_;
};

}  // namespace deltamap::server
