// The REST surface of deltamapd, independent of any transport.
//
// server/ parses HTTP (Beast) into an HttpRequest, calls RestApi::Handle and
// writes the HttpResponse back; tests call Handle directly, without sockets.
// Paths and field names follow the API contract of the server issue
// (docs/api.md once it exists). Every error is
//   {"error": {"code": "<StatusCode name>", "message": "...", "request_id": "..."}}
// with its HTTP status from one table (HttpStatusFor). Commits run on a
// background thread owned by RestApi; their progress is in the map status.
// Thread-safe.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "deltamap/api/map_store.h"
#include "deltamap/api/session.h"
#include "deltamap/base/status.h"

namespace deltamap::api {

struct HttpRequest {
  std::string method;  // "GET", "PUT", ...
  std::string path;    // without the query string
  std::map<std::string, std::string> query;
  std::map<std::string, std::string> headers;  // lower-case names
  std::string body;
  std::string request_id;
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

struct RestOptions {
  std::string admin_key;    // map writes and deletes; empty = open
  std::string vehicle_key;  // sessions and matching; empty = open
  size_t max_body_bytes = size_t{256} << 20;   // uploads (whole traverse, chunks)
  size_t max_small_body_bytes = size_t{16} << 20;  // sessions, JSON config
  size_t max_distance_entries = size_t{64} << 20;  // query frames x reference frames of /distances (256 MB)
  std::string version = "0.1.0";
  // Observations for metrics: ("frames_matched", n), ("search_seconds", s)
  // per session batch or match request, ("build_seconds", s) per commit.
  std::function<void(const std::string& what, double value)> observe;
};

class RestApi {
 public:
  RestApi(MapStore& store, SessionManager& sessions, RestOptions opts);
  ~RestApi();  // waits for background builds

  HttpResponse Handle(const HttpRequest& req);

  // Body limit of a route (for answering 413 before reading an oversized body).
  size_t BodyLimit(const std::string& method, const std::string& path) const;
  // Every (method, path template) the router serves, e.g. ("PUT", "/v1/maps/{map}").
  static std::vector<std::pair<std::string, std::string>> Routes();
  // Route template of a concrete path (for metrics labels), or "unmatched".
  static std::string RouteOf(const std::string& method, const std::string& path);

  void SetShuttingDown() { shutting_down_ = true; }
  size_t builds_running() const { return builds_running_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::atomic<bool> shutting_down_{false};
  std::atomic<size_t> builds_running_{0};
};

}  // namespace deltamap::api
