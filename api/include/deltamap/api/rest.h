// The REST surface of deltamapd, independent of any transport.
//
// server/ parses HTTP (Beast) into an HttpRequest, calls RestApi::Handle and
// writes the HttpResponse back; tests call Handle directly, without sockets.
// Routes are entries of one table (api/src/router.cc), each with its method,
// path template, role, body limit and handler; the handlers are grouped by
// resource (routes_*.cc) and docs/api.md and docs/openapi.yaml describe them.
// Every error is
//   {"error": {"code": "<StatusCode name>", "message": "...", "request_id": "..."}}
// (wire::ErrorBody) with its HTTP status from one table (HttpStatusFor).
// Commits and traverse deletions run on a bounded build pool owned by
// RestApi; their progress is in the map status. Thread-safe.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "deltamap/api/map_store.h"
#include "deltamap/api/session.h"
#include "deltamap/base/status.h"
#include "deltamap/base/stop.h"

namespace deltamap::api {

class Follower;
class GroupView;

struct HttpRequest {
  std::string method;  // "GET", "PUT", ...
  std::string path;    // without the query string
  std::map<std::string, std::string> query;
  std::map<std::string, std::string> headers;  // lower-case names
  std::string body;
  std::string request_id;
  // Set by the server for work it may stop (kHeavy routes): the client
  // went away, the server shuts down, or the deadline passed. Not owned.
  StopToken* stop = nullptr;
  std::string header(const std::string& name) const {
    auto it = headers.find(name);
    return it == headers.end() ? std::string() : it->second;
  }
};

struct HttpResponse {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;
};

// The one table from internal codes to HTTP.
int HttpStatusFor(StatusCode code);
// The JSON error response of `s`: status HttpStatusFor(s.code()) unless
// `http_status` is given (413 for an oversized body, 405, 431).
HttpResponse ErrorResponse(const Status& s, const std::string& request_id, int http_status = 0);

// Constant-time comparison of a presented key with a configured one (the
// time taken depends only on the presented key's length).
bool KeyEquals(std::string_view presented, std::string_view configured);
// The key of an `Authorization: Bearer <key>` header, or "" without one.
std::string BearerKey(const HttpRequest& req);

// What the API reports for metrics; server/ adapts it to Prometheus.
// Called from request and build threads; implementations must be thread-safe.
// The frames one session batch or batch match answered, by outcome. A
// revision (the filter's later answer for an earlier frame) is not counted
// again.
struct FrameOutcomes {
  size_t matched = 0;         // a match the session accepts (batch SeqMatch: every match)
  size_t low_confidence = 0;  // a match below the session's min_confidence
  size_t no_match = 0;
  size_t warming_up = 0;  // before the first delta descriptor
  size_t stationary = 0;  // the vehicle stands still (the filter)
};
FrameOutcomes CountOutcomes(const std::vector<FrameAnswer>& frames);

enum class MatchKind { kSessionBatch, kBatchMatch };

class ApiObserver {
 public:
  virtual ~ApiObserver() = default;
  // One session batch or batch match: its frames and the time spent matching
  // them (projection, deltas, search, sequence method; not the HTTP parts).
  virtual void OnFrames(MatchKind kind, const FrameOutcomes& frames, double seconds) = 0;
  virtual void OnBuildSeconds(double seconds) = 0;  // one successful commit
};

struct RestOptions {
  std::string admin_key;                           // map writes and deletes; empty = open
  std::string vehicle_key;                         // sessions and matching; empty = open
  size_t max_body_bytes = size_t{256} << 20;       // uploads (whole traverse, chunks)
  size_t max_small_body_bytes = size_t{16} << 20;  // sessions, JSON config
  size_t max_distance_entries = size_t{64} << 20;  // query frames x reference frames of /distances (256 MB)
  size_t max_match_entries = size_t{16} << 20;     // query frames x candidates of a batch match (~512 MB of lists)
  size_t build_workers = 1;  // builds (commits, traverse deletions) run at once; more wait in a queue
  std::string version = "0.1.0";
  // Backups (POST /v1/admin/backups) go into this directory; empty = no
  // backups (the route answers 409 saying how to enable them).
  std::string backup_dir;
  uint32_t backup_keep = 4;  // newest backups kept in backup_dir (at least 2)
  std::string node_id;       // this node's name, recorded in its backups
  // Set on a follower (not owned): the server is read-only (every map write
  // answers 409 naming the directory it follows), /readyz is 503 until the
  // first backup is served, and GET /v1/admin/backups shows what it serves.
  const Follower* follower = nullptr;
  // Set on a replica group's member (not owned; docs/scaling.md): map
  // writes are taken only while group->may_write(), else 409 naming the
  // writer ("writer", "writer_address" in the error, and the
  // X-Deltamap-Writer header); map status says "replicas"; GET
  // /v1/admin/group answers the member's view. `follower` is then the
  // member's copy (readiness and /v1/admin/backups), not a read-only mark.
  GroupView* group = nullptr;
  // Why this node is degraded (backups failing for long), or empty: /readyz
  // then answers 200 with "status": "degraded" and the reason. May be unset.
  std::function<std::string()> degraded;
  ApiObserver* observer = nullptr;  // not owned; may be null
  // One line per failure the caller did not cause (an exception in a handler
  // or a build, a build that failed); stderr when unset.
  std::function<void(const std::string& what, const std::string& detail)> log_error;
};

// Where the server runs a route's handler. kProbe: at once, where the
// connection is served (probes answer while everything else is busy);
// kInteractive: the worker pool (sessions, map reads and writes); kHeavy:
// the bounded work pool with admission, a deadline and cancellation
// (batch matches, distance matrices).
enum class Lane { kProbe, kInteractive, kHeavy };

// What a kHeavy request will cost, from its header and body before any of
// it is parsed: frames (exact for .npy and raw bodies, counted by the rows'
// brackets for JSON), candidates per frame, the map's stored rows, the estimated memory
// peak and the work (frames x candidates x rows, a relative figure).
struct WorkEstimate {
  uint64_t frames = 0;
  uint64_t candidates = 0;
  uint64_t map_rows = 0;
  uint64_t peak_bytes = 0;
  double work = 0;
};

class BuildPool;
struct RouteMatch;

class RestApi {
 public:
  RestApi(MapStore& store, SessionManager& sessions, RestOptions opts);
  ~RestApi();  // waits for queued and running builds

  HttpResponse Handle(const HttpRequest& req);
  // What Handle would refuse from the request line and headers alone (no
  // route, a missing or wrong key, a write to a follower), or nullopt. The
  // server asks before it reads a body, so a request that will be refused
  // never has its body read or gets "100 Continue".
  std::optional<HttpResponse> Admit(const HttpRequest& head) const;

  // The estimate of a kHeavy request (its body read); zeros for an unknown
  // map or a body that cannot be sized (the handler will refuse it).
  WorkEstimate Estimate(const HttpRequest& req) const;

  // Body limit of a route (for answering 413 before reading an oversized body).
  size_t BodyLimit(const std::string& method, const std::string& path) const;
  // Every (method, path template) the router serves, e.g. ("PUT", "/v1/maps/{map}").
  static std::vector<std::pair<std::string, std::string>> Routes();
  // Route template of a concrete path (for metrics labels), or "unmatched";
  // *lane (when given) gets where its handler runs (kInteractive unmatched).
  // One route lookup for both.
  static std::string RouteOf(const std::string& method, const std::string& path, Lane* lane = nullptr);

  void SetShuttingDown() { shutting_down_ = true; }
  // Queues the commit of `traverse`, staged on `map`, as POST .../commit
  // would (a new writer resuming a build its predecessor acknowledged):
  // kAlreadyExists when it is committed, the reasons of
  // MapStore::CheckCommit otherwise.
  Status ResumeCommit(const std::string& map, const std::string& traverse);
  size_t builds_running() const;  // running or queued
  // Blocks until every queued and running build has finished (before the
  // store is closed at shutdown).
  void WaitForBuilds();

 private:
  std::optional<HttpResponse> Refusal(const HttpRequest& req, const RouteMatch& m) const;

  MapStore& store_;
  SessionManager& sessions_;
  RestOptions opts_;
  std::unique_ptr<BuildPool> builds_;
  std::atomic<bool> shutting_down_{false};
  std::atomic<bool> draining_{false};
};

}  // namespace deltamap::api
