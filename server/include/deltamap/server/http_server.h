// HttpServer: Boost.Beast HTTP/1.1 in front of api::RestApi.
//
// One strand per connection, keep-alive, read/write timeouts. Each request's
// header is parsed first, so a route's body limit (RestApi::BodyLimit) is
// applied before any body byte is read: an oversized Content-Length gets 413
// at once, and `Expect: 100-continue` (curl sends it above ~1 MB) gets its
// interim 100 only when the body will be accepted. Handlers run on a worker
// pool, never on I/O threads. Shutdown(): stop accepting, answer the
// requests in flight (new ones on kept-alive connections get
// `Connection: close`), wait up to the grace period, then stop.
// Beast stays inside http_server.cc; this header includes none of it.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "deltamap/api/rest.h"
#include "deltamap/base/status.h"

namespace deltamap::server {

class Metrics;

struct ServerOptions {
  std::string host = "127.0.0.1";
  uint16_t port = 8080;  // 0 = any free port (see port())
  int io_threads = 1;
  int workers = 2;
  // A request's header must arrive within read_timeout_s; its body may take
  // as long as it needs but may not stall for more than read_timeout_s.
  double read_timeout_s = 30;
  double write_timeout_s = 30;
  size_t max_header_bytes = 16384;
  // Open connections at most; one more gets a 503 and is closed. 0 = no cap.
  size_t max_connections = 4096;
  // Bearer key /metrics requires; empty = /metrics is open.
  std::string metrics_key;
  // One JSON object per line (request logs); stdout when unset.
  std::function<void(const std::string&)> log_line;
};

class HttpServer {
 public:
  HttpServer(api::RestApi& api, Metrics* metrics, ServerOptions opts);
  ~HttpServer();
  Status Start();         // binds and starts serving
  uint16_t port() const;  // the bound port
  void Shutdown(double grace_s);
  size_t in_flight() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace deltamap::server
