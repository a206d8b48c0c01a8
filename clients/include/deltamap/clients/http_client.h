// A small blocking HTTP/1.1 client for the online CLI commands: one
// keep-alive connection to a deltamapd, reconnected on demand, with a
// per-request timeout. Beast stays inside http_client.cc.
//
//   auto c = HttpClient::Create("http://127.0.0.1:8080", api_key);
//   auto r = c->Request("GET", "/v1/maps");
//
// Plain http:// only; put a TLS-terminating proxy in front for https.
#pragma once

#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "deltamap/base/status.h"

namespace deltamap::clients {

struct HttpReply {
  int status = 0;
  std::string body;
  std::string content_type;
  std::string request_id;
  std::string retry_after;
  std::string writer;  // X-Deltamap-Writer: HOST:PORT of a replica group's writer (on a 409)
};

class HttpClient {
 public:
  using Headers = std::vector<std::pair<std::string, std::string>>;
  // base_url: http://HOST:PORT (a trailing slash is ignored).
  static Result<std::unique_ptr<HttpClient>> Create(const std::string& base_url, std::string api_key = "",
                                                    double timeout_s = 300);
  ~HttpClient();
  // kUnavailable when the server cannot be reached or the connection drops
  // (the request may or may not have been applied); any HTTP status is a reply.
  // A 409 from a replica group's member that names its writer
  // (X-Deltamap-Writer: HOST:PORT) is sent again to that writer, and later
  // requests go there too; when the writer cannot be reached the client goes
  // back to base_url (a proxy, or another member) for the next request.
  Result<HttpReply> Request(const std::string& method, const std::string& target, const std::string& body = "",
                            const std::string& content_type = "", const Headers& headers = {});
  const std::string& base_url() const { return base_url_; }
  // Where requests go now: base_url, or the writer a 409 named.
  std::string current_url() const;
  // Whether any request has been answered (by any server): a connection that
  // fails after that is a restart or a failover to ride through; one that
  // fails before it is a wrong URL or a server that is not up, said at once.
  bool answered_once() const { return answered_once_; }

 private:
  HttpClient() = default;
  Result<HttpReply> RequestHere(const std::string& method, const std::string& target, const std::string& body,
                                const std::string& content_type, const Headers& headers);
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::string base_url_;
  bool answered_once_ = false;
};

// The error message of a deltamapd error body ({"error": {"code", "message"}}),
// or the body itself; used to turn a non-2xx reply into one readable line.
std::string ReplyError(const HttpReply& r);
// Ok for a 2xx reply; otherwise a Status whose code follows the HTTP status
// (404 kNotFound, 409 kFailedPrecondition, 401, 403, other 4xx
// kInvalidArgument, else kUnavailable) and whose message is ReplyError's.
Status ReplyStatus(const HttpReply& r);

}  // namespace deltamap::clients
