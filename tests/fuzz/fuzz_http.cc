// libFuzzer target: the connection layer itself. A real HttpServer (Beast)
// on 127.0.0.1:0 in front of RestApi on a temp store, with an admin key "a"
// and a vehicle key "v", small limits and short timeouts. Each input is
// written raw to a fresh connection (chunked framing, extensions, trailers,
// pipelined requests, partial headers), the write side is then closed, and
// everything the server sends back is read. Properties: the server answers
// or closes within its timeouts; every response it sends starts with a
// status line "HTTP/1.1 NNN" (100-599); after the input, a /livez on a new
// connection gets 200; no sanitizer report.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <deque>
#include <mutex>
#include <cstdlib>
#include <memory>
#include <string>

#include "deltamap/api/map_store.h"
#include "deltamap/api/rest.h"
#include "deltamap/api/session.h"
#include "deltamap/server/http_server.h"

namespace {

using namespace deltamap;

struct World {
  std::unique_ptr<api::MapStore> store;
  std::unique_ptr<api::SessionManager> sessions;
  std::unique_ptr<api::RestApi> rest;
  std::unique_ptr<server::HttpServer> http;
};

std::deque<std::string>& Recent() {
  static std::deque<std::string> lines;
  return lines;
}

World* MakeWorld() {
  char tmpl[] = "/tmp/deltamap-fuzz-http-XXXXXX";
  if (!mkdtemp(tmpl)) std::abort();
  auto* w = new World;
  api::MapStoreOptions so;
  so.path = tmpl;
  so.sync = false;
  w->store = std::move(api::MapStore::Open(so)).value();
  w->sessions = std::make_unique<api::SessionManager>(*w->store, api::SessionLimits{});
  api::RestOptions ro;
  ro.admin_key = "a";
  ro.vehicle_key = "v";
  ro.max_body_bytes = 1 << 20;
  ro.max_small_body_bytes = 1 << 16;
  ro.log_error = [](const std::string&, const std::string&) {};
  w->rest = std::make_unique<api::RestApi>(*w->store, *w->sessions, ro);
  server::ServerOptions hs;
  hs.port = 0;
  hs.read_timeout_s = 2;
  hs.request_timeout_s = 3;
  hs.write_timeout_s = 2;
  hs.max_header_bytes = 4096;
  hs.log_line = [](const std::string& l) {
    static std::mutex mu;
    std::lock_guard<std::mutex> g(mu);
    Recent().push_back(l);
    if (Recent().size() > 12) Recent().pop_front();
  };
  w->http = std::make_unique<server::HttpServer>(*w->rest, nullptr, hs);
  if (!w->http->Start().ok()) std::abort();
  return w;
}

int Connect(uint16_t port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(port);
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  int rc;
  while ((rc = connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a))) != 0 && errno == EINTR) {
  }
  if (rc != 0) {
    std::perror("connect");
    std::abort();
  }
  timeval tv{5, 0};  // beyond the server's timeouts: a read that waits this long is a hang
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof(tv));
  // Closed with a reset, so that hundreds of connections a second leave no
  // TIME_WAIT behind to exhaust loopback's ephemeral ports.
  linger lg{1, 0};
  setsockopt(fd, SOL_SOCKET, SO_LINGER, &lg, sizeof(lg));
  return fd;
}

// Everything until the server closes; aborts when it neither answers nor closes.
int& LastError() {
  static int e = 0;
  return e;
}

std::string ReadAll(int fd) {
  LastError() = 0;
  std::string out;
  char buf[8192];
  for (;;) {
    const ssize_t n = recv(fd, buf, sizeof(buf), 0);
    if (n == 0) break;
    if (n < 0) {
      if (errno == EINTR) continue;  // libFuzzer's SIGALRM (its -timeout)
      if (errno == EAGAIN || errno == EWOULDBLOCK) std::abort();  // a hang
      LastError() = errno;
      break;  // reset: closed
    }
    out.append(buf, static_cast<size_t>(n));
  }
  return out;
}

bool StartsWithStatusLine(const std::string& r) {
  if (r.size() < 12 || r.compare(0, 9, "HTTP/1.1 ") != 0) return false;
  const int code = std::atoi(r.c_str() + 9);
  return code >= 100 && code <= 599;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static World* world = MakeWorld();
  const int fd = Connect(world->http->port());
  size_t off = 0;
  while (off < size) {
    const ssize_t n = send(fd, data + off, size - off, MSG_NOSIGNAL);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;  // the server closed: it refused what it read
    off += static_cast<size_t>(n);
  }
  shutdown(fd, SHUT_WR);
  const std::string reply = ReadAll(fd);
  close(fd);
  if (!reply.empty() && !StartsWithStatusLine(reply)) std::abort();
  const int probe = Connect(world->http->port());
  const std::string livez = "GET /livez HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n";
  while (send(probe, livez.data(), livez.size(), MSG_NOSIGNAL) < 0 && errno == EINTR) {
  }
  const std::string ok = ReadAll(probe);
  close(probe);
  if (ok.compare(0, 12, "HTTP/1.1 200") != 0) {
    std::fprintf(stderr, "/livez after the input got: '%s' (%s)\n", ok.substr(0, 400).c_str(),
                 LastError() ? std::strerror(LastError()) : "closed");
    for (const auto& l : Recent()) std::fprintf(stderr, "server: %s\n", l.c_str());
    std::abort();
  }
  return 0;
}
