// HttpServer: Boost.Beast HTTP/1.1 in front of api::RestApi.
//
// One strand per connection, keep-alive, read/write timeouts. Each request's
// header is parsed first, so a route's body limit (RestApi::BodyLimit) is
// applied before any body byte is read: an oversized Content-Length gets 413
// at once, and `Expect: 100-continue` (curl sends it above ~1 MB) gets its
// interim 100 only when the body will be accepted; route, key and
// follower checks (RestApi::Admit) run on the header too, so a refused
// request's body is never read. Every buffer a connection grows is capped,
// and a request has one deadline. Handlers run by lane (api::Lane): probes
// at once on the I/O thread, sessions and map routes on the worker pool,
// batch matches and distance matrices on the heavy WorkPool (admitted by
// RestApi::Estimate, stopped by their deadline, their client leaving or the
// shutdown). Shutdown(): stop accepting, answer the requests in flight (new
// ones on kept-alive connections get `Connection: close`), wait up to the
// grace period, stop the heavy work still running, then stop.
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
  int workers = 2;  // sessions, map reads and writes (api::Lane::kInteractive)
  // Batch matches and distance matrices (api::Lane::kHeavy) run on their own
  // threads. At most heavy_queue wait (429 with Retry-After beyond), their
  // estimated peaks (api::WorkEstimate) together within heavy_memory_bytes
  // (429, or 413 for one that can never fit), each stopped with 503 after
  // work_deadline_s, when its client closes the connection, or at the end of
  // the shutdown grace.
  int heavy_workers = 1;
  size_t heavy_queue = 16;
  uint64_t heavy_memory_bytes = uint64_t{1} << 30;
  double work_deadline_s = 120;
  // A request's header must arrive within read_timeout_s of its first
  // byte being awaited; its body may not stall for more than read_timeout_s,
  // and all of it must arrive within request_timeout_s of the header (408
  // and close otherwise). Neither timer is reset by a byte that arrives.
  double read_timeout_s = 30;
  double request_timeout_s = 600;
  double write_timeout_s = 30;
  size_t max_header_bytes = 16384;
  // A connection's read buffer holds at most max_header_bytes + 64 KiB: a
  // chunk-size line or a trailer that does not fit is answered 400 and the
  // connection closed. Chunk extensions (which no client of deltamapd
  // sends) are refused above this many bytes per request.
  size_t max_chunk_extension_bytes = 1024;
  // Bytes of unfinished headers one client address may hold over all its
  // connections (429 and close beyond). 0 = no cap.
  size_t max_preauth_bytes_per_address = size_t{1} << 20;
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
