// The parts of serving a request that need no Beast: the target split into
// path and query, request ids, the console's files, and the answer to heavy
// work the pool did not admit.
#pragma once

#include <cstdint>
#include <map>
#include <string>

#include "deltamap/api/rest.h"
#include "deltamap/server/http_server.h"
#include "work_pool.h"

namespace deltamap::server {

std::string Lower(std::string s);
// The raw path (the router decodes each segment once) and the decoded query.
void SplitTarget(const std::string& target, std::string* path, std::map<std::string, std::string>* query);
std::string NewRequestId();  // 32 hex digits
// A client's X-Request-Id is echoed in logs and error bodies only when it is
// 1-128 printable ASCII characters (no spaces, quotes or bytes >= 0x80).
bool IsPrintableId(const std::string& id);
double NowS();  // steady clock
// A file of the web console, with headers that keep it to its own origin;
// /ui redirects to /ui/, an unknown file is the API's JSON 404.
api::HttpResponse UiResponse(const std::string& path, const std::string& request_id);
// Heavy work the pool refused: 413 when it can never fit the budget, else
// 429 with Retry-After (the pool's expected wait), naming the estimate.
api::HttpResponse HeavyRefusal(WorkPool::Admission a, const api::WorkEstimate& est, const ServerOptions& opts,
                               uint64_t admitted_bytes, double wait_s, const std::string& request_id);

}  // namespace deltamap::server
