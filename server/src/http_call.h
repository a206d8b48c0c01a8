// HttpCall: one blocking HTTP/1.1 request from deltamapd to another service
// (etcd's JSON gateway, a replica group's writer), on a fresh connection,
// bounded by `timeout_s` for connect, send and receive together and by
// `body_limit` for the answer. Beast stays inside http_call.cc.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "deltamap/base/status.h"

namespace deltamap::server {

struct HttpCallReply {
  int status = 0;
  std::string body;
};

// kUnavailable when nothing answered (naming host:port and the cause); any
// HTTP status is a reply.
Result<HttpCallReply> HttpCall(const std::string& host, const std::string& port, const std::string& method,
                               const std::string& target, const std::string& body,
                               const std::vector<std::pair<std::string, std::string>>& headers, double timeout_s,
                               uint64_t body_limit);

}  // namespace deltamap::server
