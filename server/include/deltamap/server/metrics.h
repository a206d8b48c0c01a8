// Prometheus metrics of deltamapd (prometheus-cpp core, served on the API
// port by the server; names and labels in docs/api.md, "Metrics").
//
// Every series an alert or a rate() needs exists from the start at 0: the
// request counters for every route and every status the server answers, the
// frame counters for every outcome. Label sets are bounded: route templates,
// status codes, map names; never session or vehicle ids.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "deltamap/api/rest.h"

namespace deltamap::server {

class Metrics : public api::ApiObserver {
 public:
  explicit Metrics(const std::string& version = "");
  ~Metrics() override;
  // One finished request: `route` is the template (RestApi::RouteOf) or
  // "unmatched"; a method outside the usual ones is counted as "OTHER".
  void ObserveRequest(const std::string& method, const std::string& route, int status, double seconds);
  void SetSessions(double n);
  void SetEvictionsTotal(double total);  // the session manager's running count
  void SetStorageErrors(double n);       // databases whose writes are stopped (disk full)
  // The maps' gauges (points, build progress, queued builds, maps by state);
  // series of maps no longer listed are removed.
  void SetMaps(const std::vector<api::MapStatus>& maps);
  void SetDataDirSpace(double free_bytes, double total_bytes);  // the file system of --data-dir
  // The disk reserve: the free space below which writes are refused (with
  // a released ballast, that too), the ballast held, and whether writes
  // are admitted now.
  void SetDiskReserve(double floor_bytes, double ballast_bytes, double table_bytes, bool writable);
  // A follower's backup ids (serving, newest seen), whether its last poll
  // failed, the manifests it refused since start and the damaged ones it skips.
  void SetFollower(double serving, double newest, bool failing, double refused = 0, double damaged = 0);
  // A writer's backups: the last success (seconds since the epoch, 0 none),
  // seconds they have been failing (0 when the last worked), failures since
  // start, and the last manifest published (id, term).
  void SetBackups(double last_success, double failing_s, double failures, double manifest_id, double term);
  // A replica group member's group, role ("writer", "follower",
  // "candidate") and the writer's term. One thread calls it (housekeeping).
  void SetGroup(const std::string& group, const std::string& role, double term);
  // api::ApiObserver
  void OnFrames(api::MatchKind kind, const api::FrameOutcomes& frames, double seconds) override;
  void OnBuildSeconds(double seconds) override;
  // Prometheus text format 0.0.4; the process_* gauges are read at this moment.
  std::string Serialize() const;

  // The status codes every route's request counter starts with.
  static const std::vector<int>& KnownStatuses();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace deltamap::server
