// RestApi: dispatch. Finds the route, checks the key for its role and calls
// its handler; everything a route does is in its routes_*.cc file.
#include "deltamap/api/rest.h"

#include <cstdio>
#include <new>

#include "deltamap/api/build_pool.h"
#include "deltamap/api/follower.h"
#include "deltamap/api/group.h"
#include "handler_util.h"
#include "deltamap/api/wire.h"
#include "router.h"

namespace deltamap::api {

int HttpStatusFor(StatusCode code) {
  switch (code) {
    case StatusCode::kOk: return 200;
    case StatusCode::kInvalidArgument: return 400;
    case StatusCode::kUnauthenticated: return 401;
    case StatusCode::kPermissionDenied: return 403;
    case StatusCode::kNotFound: return 404;
    case StatusCode::kGone: return 410;
    case StatusCode::kAlreadyExists: return 409;
    case StatusCode::kFailedPrecondition: return 409;
    case StatusCode::kResourceExhausted: return 429;  // 413 for bodies is decided by the route
    case StatusCode::kUnsupported: return 415;
    case StatusCode::kUnprocessable: return 422;
    case StatusCode::kUnavailable: return 503;
    case StatusCode::kInsufficientStorage: return 507;
    case StatusCode::kCorruption: return 500;
    case StatusCode::kInternal: return 500;
  }
  return 500;
}

HttpResponse ErrorResponse(const Status& s, const std::string& request_id, int http_status) {
  HttpResponse r;
  r.status = http_status ? http_status : HttpStatusFor(s.code());
  r.body = wire::EncodeError({StatusCodeName(s.code()), s.message(), request_id, std::nullopt, std::nullopt,
                              std::nullopt});
  return r;
}

bool KeyEquals(std::string_view presented, std::string_view configured) {
  // Every byte of the presented key is visited; a configured key shorter
  // than it is read cyclically, and the lengths are compared the same way.
  unsigned diff = presented.size() != configured.size();
  if (configured.empty()) return false;
  for (size_t i = 0; i < presented.size(); ++i)
    diff |= static_cast<unsigned char>(presented[i] ^ configured[i % configured.size()]);
  return diff == 0;
}

std::string BearerKey(const HttpRequest& req) {
  const std::string auth = req.header("authorization");
  return auth.rfind("Bearer ", 0) == 0 ? auth.substr(7) : "";
}

namespace {

// Authorization: Bearer <key>. See RestOptions for who may call what.
Status Authorize(const HttpRequest& req, Role role, const RestOptions& o) {
  if (role == Role::kOpen || (o.admin_key.empty() && o.vehicle_key.empty())) return Status::Ok();
  if (role == Role::kVehicle && o.vehicle_key.empty()) return Status::Ok();
  if (role == Role::kAdmin && o.admin_key.empty()) {
    return Status::PermissionDenied("admin routes are closed: this server has no admin key configured");
  }
  const std::string key = BearerKey(req);
  if (key.empty()) return Status::Unauthenticated("missing 'Authorization: Bearer <key>'");
  const bool admin = KeyEquals(key, o.admin_key);
  if (admin || (role == Role::kVehicle && KeyEquals(key, o.vehicle_key))) return Status::Ok();
  if (role == Role::kAdmin && KeyEquals(key, o.vehicle_key)) {
    return Status::PermissionDenied("this route needs the admin key");
  }
  return Status::Unauthenticated("unknown key");
}

// Runs a handler; an exception (out of memory, a library failure) becomes a
// JSON 503/500 with the request id and a log line, never a dead server.
HttpResponse Guarded(const Route& r, const Call& call, const RestOptions& o) {
  std::string what;
  try {
    return r.handler(call);
  } catch (const std::bad_alloc&) {
    what = "out of memory";
  } catch (const std::exception& e) {
    what = e.what();
  } catch (...) {
    what = "unknown exception";
  }
  const std::string detail = r.method + " " + r.tmpl + " (request " + call.rid() + "): " + what;
  if (o.log_error)
    o.log_error("handler_exception", detail);
  else
    std::fprintf(stderr, "deltamap: handler_exception: %s\n", detail.c_str());
  if (what == "out of memory") {
    return ErrorResponse(Status::Unavailable("the server ran out of memory for this request; retry later"), call.rid());
  }
  return ErrorResponse(Status::Internal("internal error while serving the request: " + what), call.rid());
}

// What a follower refuses: every change to its maps, and backups (the
// writer makes them). Draining and reads are a follower's too.
bool IsMapWrite(const Route& r) {
  return r.role == Role::kAdmin && r.method != "GET" &&
         (r.tmpl.rfind("/v1/maps", 0) == 0 || r.tmpl == "/v1/admin/backups");
}

// A map write on a group member that is not the writer: 409 naming it.
HttpResponse NotTheWriter(const GroupView& g, const std::string& request_id) {
  const GroupStatus st = g.status();
  std::string msg = "this node (" + st.node + ") is a " + st.role + " of replica group '" + st.group + "'; ";
  msg += st.writer.empty() ? "no writer is elected right now: retry in a few seconds"
                           : "send map writes to its writer '" + st.writer + "' at " + st.writer_address;
  HttpResponse r;
  r.status = 409;
  wire::ErrorBody e{StatusCodeName(StatusCode::kFailedPrecondition), msg, request_id, std::nullopt, std::nullopt,
                    std::nullopt};
  if (!st.writer.empty()) {
    e.writer = st.writer;
    e.writer_address = st.writer_address;
    r.headers.emplace_back("X-Deltamap-Writer", st.writer_address);
  }
  r.body = wire::EncodeError(e);
  return r;
}

std::string ReadOnlyReason(const Follower& f) {
  return "this server is a read-only follower of the backups in '" + f.backup_dir() +
         "'; send map writes to the writer that makes them";
}

}  // namespace

bool Authenticated(const HttpRequest& req, const RestOptions& o) {
  if (o.admin_key.empty() && o.vehicle_key.empty()) return true;
  const std::string key = BearerKey(req);
  return !key.empty() && (KeyEquals(key, o.admin_key) || KeyEquals(key, o.vehicle_key));
}

RestApi::RestApi(MapStore& store, SessionManager& sessions, RestOptions opts)
    : store_(store),
      sessions_(sessions),
      opts_(std::move(opts)),
      builds_(std::make_unique<BuildPool>(std::max<size_t>(1, opts_.build_workers))) {}

RestApi::~RestApi() = default;  // the pool's destructor waits for its builds

size_t RestApi::builds_running() const { return builds_->running() + builds_->queued(); }

void RestApi::WaitForBuilds() { builds_->WaitIdle(); }

Status RestApi::ResumeCommit(const std::string& map, const std::string& traverse) {
  DELTAMAP_RETURN_IF_ERROR(store_.CheckCommit(map, traverse));
  SubmitCommit(*builds_, store_, opts_, map, traverse);
  return Status::Ok();
}

std::optional<HttpResponse> RestApi::Refusal(const HttpRequest& req, const RouteMatch& m) const {
  if (!m.route) {
    return ErrorResponse(Status::NotFound(m.path_known ? req.method + " is not allowed on " + req.path
                                                       : "no route for " + req.method + " " + req.path),
                         req.request_id, m.path_known ? 405 : 404);
  }
  if (Status s = Authorize(req, m.route->role, opts_); !s.ok()) return ErrorResponse(s, req.request_id);
  if (opts_.group) {
    if (IsMapWrite(*m.route) && !opts_.group->may_write()) return NotTheWriter(*opts_.group, req.request_id);
  } else if (opts_.follower && IsMapWrite(*m.route)) {
    return ErrorResponse(Status::FailedPrecondition(ReadOnlyReason(*opts_.follower)), req.request_id);
  }
  return std::nullopt;
}

std::optional<HttpResponse> RestApi::Admit(const HttpRequest& head) const {
  return Refusal(head, FindRoute(head.method, head.path));
}

HttpResponse RestApi::Handle(const HttpRequest& req) {
  const RouteMatch m = FindRoute(req.method, req.path);
  if (auto refused = Refusal(req, m)) return std::move(*refused);
  Services svc{store_, sessions_, *builds_, opts_, shutting_down_, draining_};
  return Guarded(*m.route, Call{req, m.params, svc}, opts_);
}

size_t RestApi::BodyLimit(const std::string& method, const std::string& path) const {
  const RouteMatch m = FindRoute(method, path);
  return m.route && m.route->body == BodySize::kLarge ? opts_.max_body_bytes : opts_.max_small_body_bytes;
}

std::vector<std::pair<std::string, std::string>> RestApi::Routes() {
  std::vector<std::pair<std::string, std::string>> out;
  for (const auto& r : RouteTable()) out.emplace_back(r.method, r.tmpl);
  return out;
}

std::string RestApi::RouteOf(const std::string& method, const std::string& path, Lane* lane) {
  const RouteMatch m = FindRoute(method, path);
  if (lane) *lane = m.route ? m.route->lane : Lane::kInteractive;
  return m.route ? m.route->tmpl : "unmatched";
}

}  // namespace deltamap::api
