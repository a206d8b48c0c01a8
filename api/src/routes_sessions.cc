// Vehicle sessions: open, post frames, state, close.
#include <chrono>
#include <cmath>

#include "deltamap/api/wire.h"
#include "handler_util.h"
#include "router.h"

namespace deltamap::api {
namespace {

HttpResponse OpenSession(const Call& c) {
  const std::string& map = c.param("map");
  auto opts = wire::DecodeSessionOptions(c.req.body);
  if (!opts.ok()) return Fail(c, opts.status());
  double retry = 0;
  // The owner whose session budget it is charged to: the key presented.
  const std::string key = BearerKey(c.req);
  const std::string owner = !c.svc.opts.admin_key.empty() && KeyEquals(key, c.svc.opts.admin_key)       ? "admin"
                            : !c.svc.opts.vehicle_key.empty() && KeyEquals(key, c.svc.opts.vehicle_key) ? "vehicle"
                                                                                                          : "";
  auto s = c.svc.sessions.Open(map, *opts, &retry, owner);
  if (!s.ok()) {
    HttpResponse r = Fail(c, s.status());
    if (s.status().code() == StatusCode::kResourceExhausted) {
      r.headers.emplace_back("Retry-After", std::to_string(static_cast<int>(std::ceil(retry))));
    }
    return r;
  }
  return JsonResponse(201, wire::EncodeSessionOpened(*s));
}

HttpResponse GetSession(const Call& c) {
  auto s = c.svc.sessions.Get(c.param("id"));
  return s.ok() ? JsonResponse(200, wire::EncodeSessionState(*s)) : Fail(c, s.status());
}

HttpResponse ListSessions(const Call& c) { return JsonResponse(200, wire::EncodeSessionList(c.svc.sessions.List())); }

// The session's recent answers (?since=SEQ: only those from that seq on).
HttpResponse GetTrace(const Call& c) {
  const std::string& id = c.param("id");
  auto since = QueryInt(c.req, "since", false, 0);
  if (!since.ok()) return Fail(c, since.status());
  SessionInfo info;
  auto trace = c.svc.sessions.Trace(id, *since, &info);
  return trace.ok() ? JsonResponse(200, wire::EncodeTrace(info, *trace)) : Fail(c, trace.status());
}

HttpResponse CloseSession(const Call& c) {
  const std::string& id = c.param("id");
  Status s = c.svc.sessions.Close(id);
  return s.ok() ? JsonResponse(200, wire::EncodeNamed("closed", id)) : Fail(c, s);
}

// The batch's first seq: ?seq=N, else the JSON body's "seq".
Result<uint64_t> BatchSeq(const HttpRequest& req, const std::optional<uint64_t>& json_seq) {
  if (req.query.count("seq")) return QueryInt(req, "seq", true);
  if (json_seq) return *json_seq;
  return Status::InvalidArgument("the batch needs 'seq' (query ?seq=N or JSON field)");
}

// A gap answers 409 with the expected seq; an oversized batch 413.
HttpResponse FailBatch(const Call& c, const Status& s, uint64_t expected) {
  const int http = s.code() == StatusCode::kResourceExhausted ? 413 : 0;
  if (s.code() != StatusCode::kFailedPrecondition) return Fail(c, s, http);
  wire::ErrorBody e{StatusCodeName(s.code()), s.message(), c.rid(), expected, std::nullopt, std::nullopt};
  return JsonResponse(HttpStatusFor(s.code()), wire::EncodeError(e));
}

HttpResponse PostFrames(const Call& c) {
  const std::string& id = c.param("id");
  // The session knows its map's dim: no map status lookup on this hot path.
  auto info = c.svc.sessions.Get(id);
  if (!info.ok()) return Fail(c, info.status());
  std::optional<uint64_t> json_seq;
  // One descriptor buffer per worker thread, kept between batches of the
  // same shape (a vehicle's batches have one): no allocation per batch.
  // A buffer over 1 MiB (a batch of more than 64 frames of 4096-D) is freed.
  thread_local index::Matrix frames;
  struct Trim {
    ~Trim() {
      if (frames.rows() * frames.dim() > (size_t{1} << 18)) frames.Clear();
    }
  } trim;
  if (Status s = ParseDescriptorsInto(c.req, info->dim, &frames, "descriptors", &json_seq); !s.ok()) return Fail(c, s);
  auto seq = BatchSeq(c.req, json_seq);
  if (!seq.ok()) return Fail(c, seq.status());
  uint64_t expected = 0;
  const auto t0 = std::chrono::steady_clock::now();
  auto r = c.svc.sessions.Post(id, *seq, frames.view(), &expected);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!r.ok()) return FailBatch(c, r.status(), expected);
  ObserveFrames(c.svc.opts, MatchKind::kSessionBatch, CountOutcomes(*r), seconds);
  return JsonResponse(200, wire::EncodeFrames(*r));
}

}  // namespace

std::vector<Route> SessionRoutes() {
  return {
      {"POST", "/v1/maps/{map}/sessions", Role::kVehicle, BodySize::kSmall, OpenSession},
      {"POST", "/v1/sessions/{id}/frames", Role::kVehicle, BodySize::kSmall, PostFrames},
      {"GET", "/v1/sessions/{id}", Role::kVehicle, BodySize::kSmall, GetSession},
      {"DELETE", "/v1/sessions/{id}", Role::kVehicle, BodySize::kSmall, CloseSession},
      {"GET", "/v1/sessions", Role::kAdmin, BodySize::kSmall, ListSessions},
      {"GET", "/v1/sessions/{id}/trace", Role::kVehicle, BodySize::kSmall, GetTrace},
  };
}

}  // namespace deltamap::api
