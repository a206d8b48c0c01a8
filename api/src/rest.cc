#include "deltamap/api/rest.h"

#include <nlohmann/json.hpp>

#include <chrono>
#include <cmath>
#include <cstring>
#include <functional>
#include <list>
#include <mutex>

#include "deltamap/api/matcher.h"
#include "deltamap/index/npy.h"

namespace deltamap::api {

// Responses use float numbers (about 9 significant digits), not 17-digit doubles.
using ojson = nlohmann::basic_json<std::map, std::vector, std::string, bool, std::int64_t, std::uint64_t, float>;
using nlohmann::json;

int HttpStatusFor(StatusCode code) {
  switch (code) {
    case StatusCode::kOk: return 200;
    case StatusCode::kInvalidArgument: return 400;
    case StatusCode::kUnauthenticated: return 401;
    case StatusCode::kPermissionDenied: return 403;
    case StatusCode::kNotFound: return 404;
    case StatusCode::kAlreadyExists: return 409;
    case StatusCode::kFailedPrecondition: return 409;
    case StatusCode::kResourceExhausted: return 429;  // 413 for bodies is decided by the router
    case StatusCode::kUnsupported: return 415;
    case StatusCode::kUnprocessable: return 422;
    case StatusCode::kUnavailable: return 503;
    case StatusCode::kCorruption: return 500;
    case StatusCode::kInternal: return 500;
  }
  return 500;
}

namespace {

enum class Role { kOpen, kVehicle, kAdmin };

struct Route {
  std::string method;
  std::string tmpl;
  Role role;
  bool big_body;
  std::vector<std::string> parts;
};

std::vector<std::string> Split(const std::string& path) {
  std::vector<std::string> out;
  size_t i = 0;
  while (i < path.size()) {
    while (i < path.size() && path[i] == '/') ++i;
    const size_t j = path.find('/', i);
    const size_t e = j == std::string::npos ? path.size() : j;
    if (e > i) out.push_back(path.substr(i, e - i));
    i = e;
  }
  return out;
}

const std::vector<Route>& Table() {
  static const std::vector<Route> routes = [] {
    std::vector<Route> r = {
        {"PUT", "/v1/maps/{map}", Role::kAdmin, false, {}},
        {"GET", "/v1/maps", Role::kVehicle, false, {}},
        {"GET", "/v1/maps/{map}", Role::kVehicle, false, {}},
        {"DELETE", "/v1/maps/{map}", Role::kAdmin, false, {}},
        {"GET", "/v1/maps/{map}/traverses", Role::kVehicle, false, {}},
        {"PUT", "/v1/maps/{map}/traverses/{traverse}", Role::kAdmin, true, {}},
        {"DELETE", "/v1/maps/{map}/traverses/{traverse}", Role::kAdmin, false, {}},
        {"POST", "/v1/maps/{map}/traverses/{traverse}/chunks", Role::kAdmin, true, {}},
        {"POST", "/v1/maps/{map}/traverses/{traverse}/commit", Role::kAdmin, false, {}},
        {"PUT", "/v1/maps/{map}/traverses/{traverse}/positions", Role::kAdmin, true, {}},
        {"POST", "/v1/maps/{map}/sessions", Role::kVehicle, false, {}},
        {"POST", "/v1/maps/{map}/match", Role::kVehicle, true, {}},
        {"POST", "/v1/maps/{map}/distances", Role::kVehicle, true, {}},
        {"POST", "/v1/sessions/{id}/frames", Role::kVehicle, false, {}},
        {"GET", "/v1/sessions/{id}", Role::kVehicle, false, {}},
        {"DELETE", "/v1/sessions/{id}", Role::kVehicle, false, {}},
        {"GET", "/livez", Role::kOpen, false, {}},
        {"GET", "/readyz", Role::kOpen, false, {}},
        {"GET", "/metrics", Role::kOpen, false, {}},
        {"GET", "/version", Role::kOpen, false, {}},
    };
    for (auto& x : r) x.parts = Split(x.tmpl);
    return r;
  }();
  return routes;
}

// Finds the route; fills params. Sets *path_known when the path matches a
// template under another method (405-style, answered as 404 with a hint).
const Route* Match(const std::string& method, const std::string& path, std::map<std::string, std::string>* params,
                   bool* path_known) {
  const auto parts = Split(path);
  for (const auto& r : Table()) {
    if (r.parts.size() != parts.size()) continue;
    std::map<std::string, std::string> p;
    bool ok = true;
    for (size_t i = 0; i < parts.size() && ok; ++i) {
      const std::string& t = r.parts[i];
      if (t.size() > 2 && t.front() == '{' && t.back() == '}') p[t.substr(1, t.size() - 2)] = parts[i];
      else ok = t == parts[i];
    }
    if (!ok) continue;
    if (r.method != method) {
      if (path_known) *path_known = true;
      continue;
    }
    if (params) *params = std::move(p);
    return &r;
  }
  return nullptr;
}

HttpResponse Json(int status, const ojson& j) {
  HttpResponse r;
  r.status = status;
  r.body = j.dump();
  return r;
}

// The served generation of a map, or why there is none (unknown map: 404;
// not ready: 409 naming its state).
Result<std::shared_ptr<const MapSnapshot>> ReadySnapshot(const MapStore& store, const std::string& map) {
  auto snap = store.Snapshot(map);
  if (snap) return snap;
  DELTAMAP_ASSIGN_OR_RETURN(MapStatus s, store.GetStatus(map));
  return Status::FailedPrecondition("map '" + map + "' is " + MapStateName(s.state) + ", not ready");
}

HttpResponse Error(const Status& s, const std::string& request_id, int http = 0, ojson extra = ojson::object()) {
  ojson e = {{"code", StatusCodeName(s.code())}, {"message", s.message()}, {"request_id", request_id}};
  for (auto it = extra.begin(); it != extra.end(); ++it) e[it.key()] = it.value();
  return Json(http ? http : HttpStatusFor(s.code()), ojson{{"error", e}});
}

// Content errors from the store/session layers are 422 once the body parsed.
Status AsContentError(Status s) {
  if (s.code() == StatusCode::kInvalidArgument) return Status::Unprocessable(s.message());
  return s;
}

// A boolean query parameter: present and not "0" or "false".
bool QueryFlag(const HttpRequest& req, const std::string& name) {
  const auto it = req.query.find(name);
  return it != req.query.end() && it->second != "0" && it->second != "false";
}

Result<uint64_t> QueryInt(const HttpRequest& req, const std::string& name, bool required, uint64_t fallback = 0) {
  auto it = req.query.find(name);
  if (it == req.query.end()) {
    if (required) return Status::InvalidArgument("query parameter '" + name + "' is required");
    return fallback;
  }
  const std::string& v = it->second;
  if (v.empty() || v.size() > 19 || v.find_first_not_of("0123456789") != std::string::npos) {
    return Status::InvalidArgument("query parameter '" + name + "' must be a non-negative integer, got '" + v + "'");
  }
  return static_cast<uint64_t>(std::stoull(v));
}

// Descriptors from a body: .npy (sniffed by magic), JSON {"descriptors": [[...]]}
// (or the given key), or raw little-endian float32 with an X-Shape: N,D header.
Result<index::Matrix> ParseDescriptors(const HttpRequest& req, uint32_t dim, const char* key = "descriptors",
                                       uint64_t* json_seq = nullptr) {
  if (req.body.empty()) return Status::InvalidArgument("empty body: send .npy, JSON or raw float32 descriptors");
  const std::string ct = req.header("content-type");
  if (index::LooksLikeNpy(req.body)) {
    index::NpyLimits lim;
    auto m = index::ParseNpyMatrix(req.body, lim);
    if (!m.ok()) return m.status();
    if (dim && m->dim() != dim) {
      return Status::Unprocessable("dimension mismatch: expected " + std::to_string(dim) + " columns, got " +
                                   std::to_string(m->dim()));
    }
    return m;
  }
  const std::string shape = req.header("x-shape");
  if (!shape.empty()) {
    uint64_t n = 0, d = 0;
    if (std::sscanf(shape.c_str(), "%lu,%lu", &n, &d) != 2 || n == 0 || d == 0) {
      return Status::InvalidArgument("X-Shape must be 'N,D', got '" + shape + "'");
    }
    // X-Dtype: a NumPy descr ('<f4' default, '|u1', '<f8', '<f2', ...), so a
    // shell script can send the data part of any .npy it slices.
    const std::string descr = req.header("x-dtype").empty() ? "<f4" : req.header("x-dtype");
    auto raw = index::RawArrayHeader(descr, n, d);
    if (!raw.ok()) return Status(raw.status().code(), "X-Dtype '" + descr + "': " + raw.status().message());
    const index::NpyHeader& h = *raw;
    if (req.body.size() != n * d * h.item_size) {
      return Status::InvalidArgument("raw body has " + std::to_string(req.body.size()) + " bytes, X-Shape " + shape +
                                     " of " + h.descr + " needs " + std::to_string(n * d * h.item_size));
    }
    if (dim && d != dim) return Status::Unprocessable("dimension mismatch: expected " + std::to_string(dim) + ", X-Shape has " + std::to_string(d));
    index::Matrix m;
    index::ConvertNpyRows(h, req.body.data(), n, &m);
    return m;
  }
  if (ct.find("json") == std::string::npos && req.body[0] != '{') {
    return Status::Unsupported("unsupported body: send .npy (application/x-npy or application/octet-stream), "
                               "JSON (application/json) or raw float32 with an X-Shape header");
  }
  json j = json::parse(req.body, nullptr, false);
  if (j.is_discarded() || !j.is_object()) return Status::InvalidArgument("malformed JSON body");
  if (json_seq && j.contains("seq")) {
    if (!j["seq"].is_number_unsigned()) return Status::InvalidArgument("'seq' must be a non-negative integer");
    *json_seq = j["seq"].get<uint64_t>();
  }
  if (!j.contains(key) || !j[key].is_array() || j[key].empty()) {
    return Status::InvalidArgument(std::string("JSON body needs a non-empty '") + key + "' array of arrays");
  }
  const json& rows = j[key];
  const size_t d = rows[0].is_array() ? rows[0].size() : 0;
  if (d == 0) return Status::InvalidArgument(std::string("'") + key + "' rows must be non-empty arrays of numbers");
  if (dim && d != dim) return Status::Unprocessable("dimension mismatch: expected " + std::to_string(dim) + " values per row, got " + std::to_string(d));
  index::Matrix m(rows.size(), d);
  for (size_t r = 0; r < rows.size(); ++r) {
    if (!rows[r].is_array() || rows[r].size() != d) {
      return Status::InvalidArgument("row " + std::to_string(r) + " has a different length from row 0");
    }
    for (size_t c = 0; c < d; ++c) {
      const json& v = rows[r][c];
      if (!v.is_number()) return Status::InvalidArgument("row " + std::to_string(r) + " has a non-number");
      m.at(r, c) = v.get<float>();
    }
  }
  return m;
}

ojson ConfigJson(const MapConfig& c) {
  return {{"dim", c.dim}, {"descriptor", index::DescriptorOpName(c.descriptor)}, {"delta_length", c.delta_length},
          {"pca_components", c.pca_components}, {"seqmatch_length", c.seqmatch_length},
          {"index", IndexChoiceName(c.index)}};
}

ojson StatusJson(const MapStatus& s) {
  ojson t = ojson::array();
  for (const auto& x : s.traverses) {
    t.push_back({{"name", x.name}, {"frames", x.frames}, {"vectors", x.rows}, {"first_centre", x.first_centre},
                 {"has_positions", x.has_positions}});
  }
  ojson staging = ojson::array();
  for (const auto& [name, n] : s.staging) staging.push_back({{"traverse", name}, {"contiguous_frames", n}});
  return {{"name", s.name}, {"state", MapStateName(s.state)}, {"progress", s.progress}, {"phase", s.phase},
          {"message", s.message}, {"generation", s.generation}, {"frames", s.frames}, {"traverses", t},
          {"staging", staging}, {"config", ConfigJson(s.config)}, {"stored_dim", s.stored_dim},
          {"explained_variance", static_cast<float>(s.explained_variance)}, {"index", s.index_description}};
}

ojson FrameJson(const FrameResult& f) {
  ojson j = {{"seq", f.seq}, {"status", FrameStatusName(f.status)}, {"centre", f.centre}};
  if (f.has_match) {
    ojson m = {{"traverse", f.traverse_name}, {"frame", f.frame}, {"score", f.score},
               {"single_frame_score", f.single_frame_score}, {"ratio", f.ratio}};
    m["position"] = f.has_position ? ojson::array({static_cast<float>(f.x), static_cast<float>(f.y)}) : ojson();
    j["match"] = m;
    j["current_frame_estimate"] = f.current_frame_estimate;
  } else {
    j["match"] = nullptr;
    j["current_frame_estimate"] = nullptr;
  }
  return j;
}

}  // namespace

struct RestApi::Impl {
  MapStore& store;
  SessionManager& sessions;
  RestOptions opts;
  std::mutex builds_mu;
  std::list<std::thread> builds;
  Impl(MapStore& s, SessionManager& m, RestOptions o) : store(s), sessions(m), opts(std::move(o)) {}
};

RestApi::RestApi(MapStore& store, SessionManager& sessions, RestOptions opts)
    : impl_(std::make_unique<Impl>(store, sessions, std::move(opts))) {}

RestApi::~RestApi() {
  std::lock_guard<std::mutex> l(impl_->builds_mu);
  for (auto& t : impl_->builds) {
    if (t.joinable()) t.join();
  }
}

std::vector<std::pair<std::string, std::string>> RestApi::Routes() {
  std::vector<std::pair<std::string, std::string>> out;
  for (const auto& r : Table()) out.emplace_back(r.method, r.tmpl);
  return out;
}

std::string RestApi::RouteOf(const std::string& method, const std::string& path) {
  const Route* r = Match(method, path, nullptr, nullptr);
  return r ? r->tmpl : "unmatched";
}

size_t RestApi::BodyLimit(const std::string& method, const std::string& path) const {
  const Route* r = Match(method, path, nullptr, nullptr);
  return r && r->big_body ? impl_->opts.max_body_bytes : impl_->opts.max_small_body_bytes;
}

HttpResponse RestApi::Handle(const HttpRequest& req) {
  Impl& I = *impl_;
  const std::string& rid = req.request_id;
  std::map<std::string, std::string> p;
  bool path_known = false;
  const Route* route = Match(req.method, req.path, &p, &path_known);
  if (!route) {
    return Error(Status::NotFound(path_known ? req.method + " is not allowed on " + req.path
                                             : "no route for " + req.method + " " + req.path),
                 rid, path_known ? 405 : 404);
  }
  // Keys: Authorization: Bearer <key>. Admin can do everything.
  if (route->role != Role::kOpen && (!I.opts.admin_key.empty() || !I.opts.vehicle_key.empty())) {
    const std::string auth = req.header("authorization");
    const std::string key = auth.rfind("Bearer ", 0) == 0 ? auth.substr(7) : "";
    if (key.empty()) return Error(Status::Unauthenticated("missing 'Authorization: Bearer <key>'"), rid);
    const bool admin = !I.opts.admin_key.empty() && key == I.opts.admin_key;
    const bool vehicle = !I.opts.vehicle_key.empty() && key == I.opts.vehicle_key;
    const bool open_role = route->role == Role::kAdmin ? I.opts.admin_key.empty() : I.opts.vehicle_key.empty();
    if (!admin && !vehicle && !open_role) return Error(Status::Unauthenticated("unknown key"), rid);
    if (route->role == Role::kAdmin && !admin && !I.opts.admin_key.empty()) {
      return Error(Status::PermissionDenied("this route needs the admin key"), rid);
    }
  }
  const std::string& t = route->tmpl;
  if (t == "/livez") return Json(200, {{"status", "ok"}});
  if (t == "/version") return Json(200, {{"version", I.opts.version}, {"api", "v1"}});
  if (t == "/readyz") {
    if (shutting_down_) return Json(503, {{"status", "shutting_down"}});
    ojson maps = ojson::object();
    bool ready = true;
    for (const auto& s : I.store.List()) {
      maps[s.name] = MapStateName(s.state);
      ready &= s.state != MapState::kBuilding || s.generation > 0;
    }
    return Json(ready ? 200 : 503, {{"status", ready ? "ready" : "loading"}, {"maps", maps}});
  }
  if (t == "/metrics") return Error(Status::NotFound("metrics are served by deltamapd"), rid);

  // Maps.
  if (t == "/v1/maps" && req.method == "GET") {
    ojson list = ojson::array();
    for (const auto& s : I.store.List()) list.push_back(StatusJson(s));
    return Json(200, {{"maps", list}});
  }
  const std::string map = p.count("map") ? p["map"] : "";
  const std::string trav = p.count("traverse") ? p["traverse"] : "";
  if (t == "/v1/maps/{map}") {
    if (req.method == "GET") {
      auto s = I.store.GetStatus(map);
      return s.ok() ? Json(200, StatusJson(*s)) : Error(s.status(), rid);
    }
    if (req.method == "DELETE") {
      Status s = I.store.DeleteMap(map);
      return s.ok() ? Json(200, {{"deleted", map}}) : Error(s, rid);
    }
    // PUT: create.
    json j = req.body.empty() ? json::object() : json::parse(req.body, nullptr, false);
    if (j.is_discarded() || !j.is_object()) return Error(Status::InvalidArgument("malformed JSON body"), rid);
    MapConfig c;
    try {
      if (!j.contains("dim") || !j["dim"].is_number_unsigned()) {
        return Error(Status::InvalidArgument("'dim' (a positive integer) is required"), rid);
      }
      c.dim = j["dim"].get<uint32_t>();
      if (j.contains("descriptor")) {
        auto op = index::ParseDescriptorOp(j["descriptor"].get<std::string>());
        if (!op.ok()) return Error(op.status(), rid);
        c.descriptor = *op;
      }
      if (j.contains("delta_length")) c.delta_length = j["delta_length"].get<int>();
      if (j.contains("pca_components")) c.pca_components = j["pca_components"].get<int>();
      if (j.contains("seqmatch_length")) c.seqmatch_length = j["seqmatch_length"].get<int>();
      if (j.contains("index")) {
        auto ic = ParseIndexChoice(j["index"].get<std::string>());
        if (!ic.ok()) return Error(ic.status(), rid);
        c.index = *ic;
      }
    } catch (const std::exception& e) {
      return Error(Status::InvalidArgument(std::string("bad map configuration: ") + e.what()), rid);
    }
    bool created = false;
    Status s = I.store.CreateMap(map, c, &created);
    if (s.code() == StatusCode::kAlreadyExists) return Error(s, rid);
    if (!s.ok()) return Error(AsContentError(s), rid);
    auto st = I.store.GetStatus(map);
    return Json(created ? 201 : 200, StatusJson(*st));
  }
  if (t == "/v1/maps/{map}/traverses") {
    auto s = I.store.GetStatus(map);
    if (!s.ok()) return Error(s.status(), rid);
    return Json(200, {{"traverses", StatusJson(*s)["traverses"]}});
  }
  auto dim_of = [&](const std::string& m) -> Result<uint32_t> {
    DELTAMAP_ASSIGN_OR_RETURN(MapStatus s, I.store.GetStatus(m));
    return s.config.dim;
  };
  auto start_commit = [&](const std::string& m, const std::string& tr) {
    std::lock_guard<std::mutex> l(I.builds_mu);
    ++builds_running_;
    I.builds.emplace_back([this, m, tr] {
      const auto t0 = std::chrono::steady_clock::now();
      const bool ok = impl_->store.Commit(m, tr).ok();  // failures show in the map status
      if (ok && impl_->opts.observe) {
        impl_->opts.observe("build_seconds", std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      }
      --builds_running_;
    });
  };
  if (t == "/v1/maps/{map}/traverses/{traverse}") {
    if (req.method == "DELETE") {
      Status s = I.store.DeleteTraverse(map, trav);
      return s.ok() ? Json(200, {{"deleted", trav}}) : Error(s, rid);
    }
    auto dim = dim_of(map);
    if (!dim.ok()) return Error(dim.status(), rid);
    auto frames = ParseDescriptors(req, *dim);
    if (!frames.ok()) return Error(frames.status(), rid);
    const size_t chunk = 4096;
    for (size_t off = 0; off < frames->rows(); off += chunk) {
      auto r = I.store.PutChunk(map, trav, off, frames->view().Slice(off, std::min(chunk, frames->rows() - off)));
      if (!r.ok()) return Error(AsContentError(r.status()), rid);
    }
    start_commit(map, trav);
    return Json(202, {{"map", map}, {"traverse", trav}, {"frames", frames->rows()}, {"state", "building"}});
  }
  if (t == "/v1/maps/{map}/traverses/{traverse}/chunks") {
    auto off = QueryInt(req, "offset", true);
    if (!off.ok()) return Error(off.status(), rid);
    auto dim = dim_of(map);
    if (!dim.ok()) return Error(dim.status(), rid);
    auto frames = ParseDescriptors(req, *dim);
    if (!frames.ok()) return Error(frames.status(), rid);
    auto r = I.store.PutChunk(map, trav, *off, frames->view());
    if (!r.ok()) return Error(AsContentError(r.status()), rid);
    return Json(200, {{"offset", r->offset}, {"rows", r->rows}, {"duplicate", r->duplicate}, {"contiguous", r->contiguous}});
  }
  if (t == "/v1/maps/{map}/traverses/{traverse}/commit") {
    auto s = I.store.GetStatus(map);
    if (!s.ok()) return Error(s.status(), rid);
    bool staged = false;
    for (const auto& [name, n] : s->staging) staged |= name == trav;
    if (!staged) return Error(Status::NotFound("no frames staged for traverse '" + trav + "'"), rid);
    start_commit(map, trav);
    return Json(202, {{"map", map}, {"traverse", trav}, {"state", "building"}});
  }
  if (t == "/v1/maps/{map}/traverses/{traverse}/positions") {
    std::vector<double> xy;
    if (index::LooksLikeNpy(req.body)) {
      auto v = index::ParseNpyDoubles(req.body, 2, nullptr);
      if (!v.ok()) return Error(v.status(), rid);
      xy = std::move(v).value();
    } else {
      auto m = ParseDescriptors(req, 2, "positions");
      if (!m.ok()) return Error(m.status(), rid);
      xy.assign(m->data(), m->data() + m->rows() * 2);
    }
    Status s = I.store.PutPositions(map, trav, std::move(xy));
    return s.ok() ? Json(200, {{"map", map}, {"traverse", trav}}) : Error(AsContentError(s), rid);
  }
  if (t == "/v1/maps/{map}/sessions") {
    SessionOptions so;
    if (!req.body.empty()) {
      json j = json::parse(req.body, nullptr, false);
      if (j.is_discarded() || !j.is_object()) return Error(Status::InvalidArgument("malformed JSON body"), rid);
      try {
        if (j.contains("seqmatch_length")) so.seqmatch_length = j["seqmatch_length"].get<int>();
        if (j.contains("candidates")) so.candidates = j["candidates"].get<int>();
        if (j.contains("max_ratio")) so.max_ratio = j["max_ratio"].get<float>();
        if (j.contains("search")) {
          auto m = ParseSearchMode(j["search"].get<std::string>());
          if (!m.ok()) return Error(m.status(), rid);
          so.search = *m;
        }
        if (j.contains("track_window")) so.track_window = j["track_window"].get<int>();
        if (j.contains("global_every")) so.global_every = j["global_every"].get<int>();
        if (j.contains("global_checks")) so.global_checks = j["global_checks"].get<int>();
        if (j.contains("search_checks")) so.search_checks = j["search_checks"].get<int>();
        if (j.contains("track_max_ratio")) so.track_max_ratio = j["track_max_ratio"].get<float>();
      } catch (const std::exception& e) {
        return Error(Status::InvalidArgument(std::string("bad session options: ") + e.what()), rid);
      }
    }
    double retry = 0;
    auto s = I.sessions.Open(map, so, &retry);
    if (!s.ok()) {
      HttpResponse r = Error(AsContentError(s.status()), rid);
      if (s.status().code() == StatusCode::kResourceExhausted) {
        r.headers.emplace_back("Retry-After", std::to_string(static_cast<int>(std::ceil(retry))));
      }
      return r;
    }
    return Json(201, {{"session_id", s->id}, {"expires_in_s", static_cast<float>(s->expires_in_s)},
                      {"map", map}, {"generation", s->generation}, {"search", SearchModeName(s->search)}});
  }
  const std::string sid = p.count("id") ? p["id"] : "";
  if (t == "/v1/sessions/{id}") {
    if (req.method == "DELETE") {
      Status s = I.sessions.Close(sid);
      return s.ok() ? Json(200, {{"closed", sid}}) : Error(s, rid);
    }
    auto s = I.sessions.Get(sid);
    if (!s.ok()) return Error(s.status(), rid);
    return Json(200, {{"session_id", s->id}, {"map", s->map}, {"generation", s->generation}, {"next_seq", s->next_seq},
                      {"expires_in_s", static_cast<float>(s->expires_in_s)},
                      {"search", SearchModeName(s->search)}, {"tracking", s->tracking},
                      {"global_searches", s->global_searches}, {"local_searches", s->local_searches}});
  }
  if (t == "/v1/sessions/{id}/frames") {
    // The session knows its map's dim: no map status lookup on this hot path.
    auto info = I.sessions.Get(sid);
    if (!info.ok()) return Error(info.status(), rid);
    uint64_t json_seq = UINT64_MAX;
    auto frames = ParseDescriptors(req, info->dim, "descriptors", &json_seq);
    if (!frames.ok()) return Error(frames.status(), rid);
    uint64_t seq = json_seq;
    if (req.query.count("seq")) {
      auto q = QueryInt(req, "seq", true);
      if (!q.ok()) return Error(q.status(), rid);
      seq = *q;
    }
    if (seq == UINT64_MAX) return Error(Status::InvalidArgument("the batch needs 'seq' (query ?seq=N or JSON field)"), rid);
    uint64_t expected = 0;
    const auto t0 = std::chrono::steady_clock::now();
    auto r = I.sessions.Post(sid, seq, frames->view(), &expected);
    if (r.ok() && I.opts.observe) {
      I.opts.observe("search_seconds", std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      double matched = 0;
      for (const auto& f : *r) matched += f.has_match;
      I.opts.observe("frames_matched", matched);
    }
    if (!r.ok()) {
      ojson extra = ojson::object();
      if (r.status().code() == StatusCode::kFailedPrecondition) extra["expected_seq"] = expected;
      return Error(AsContentError(r.status()), rid, r.status().code() == StatusCode::kResourceExhausted ? 413 : 0, extra);
    }
    ojson out = ojson::array();
    for (const auto& f : *r) out.push_back(FrameJson(f));
    return Json(200, {{"frames", out}});
  }
  if (t == "/v1/maps/{map}/match") {
    auto ready = ReadySnapshot(I.store, map);
    if (!ready.ok()) return Error(ready.status(), rid);
    const std::shared_ptr<const MapSnapshot> snap = std::move(ready).value();
    auto frames = ParseDescriptors(req, snap->config.dim);
    if (!frames.ok()) return Error(frames.status(), rid);
    MatchParams mp;
    auto ls = QueryInt(req, "seqmatch_length", false, 0);
    auto k = QueryInt(req, "candidates", false, 10);
    if (!ls.ok()) return Error(ls.status(), rid);
    if (!k.ok()) return Error(k.status(), rid);
    mp.seqmatch_length = static_cast<int>(*ls);
    mp.candidates = static_cast<int>(*k);
    mp.causal = QueryFlag(req, "causal");
    const bool with_ranked = QueryFlag(req, "ranked");
    const auto t0 = std::chrono::steady_clock::now();
    auto m = MatchQuery(*snap, frames->view(), mp);
    if (!m.ok()) return Error(AsContentError(m.status()), rid);
    if (I.opts.observe) {
      I.opts.observe("search_seconds", std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      double matched = 0;
      for (const auto& f : *m) matched += f.row >= 0;
      I.opts.observe("frames_matched", matched);
    }
    if (req.header("accept").find("application/x-npy") != std::string::npos) {
      // N x 6 float64: query frame, traverse (-1 none), frame, score, single-frame score, ratio.
      std::vector<double> v;
      for (const auto& f : *m) {
        v.insert(v.end(), {static_cast<double>(f.query_frame), static_cast<double>(f.traverse), static_cast<double>(f.frame),
                           f.row >= 0 ? f.score : NAN, f.row >= 0 ? f.single_frame_score : NAN, f.ratio});
      }
      HttpResponse r;
      r.content_type = "application/x-npy";
      r.body = index::EncodeNpyDoubles(v, m->size(), 6);
      return r;
    }
    ojson out = ojson::array();
    for (const auto& f : *m) {
      FrameResult fr;
      fr.seq = static_cast<uint64_t>(f.query_frame);
      fr.centre = f.row >= 0 ? f.query_frame : -1;
      fr.status = f.row >= 0 ? FrameStatus::kMatched : FrameStatus::kNoMatch;
      fr.has_match = f.row >= 0;
      if (fr.has_match) {
        fr.traverse_name = snap->traverses[static_cast<size_t>(f.traverse)].name;
        fr.frame = f.frame;
        fr.score = f.score;
        fr.single_frame_score = f.single_frame_score;
        fr.ratio = f.ratio;
        fr.current_frame_estimate = f.frame;
        const auto& pos = snap->positions[static_cast<size_t>(f.traverse)];
        if (!pos.empty()) {
          fr.has_position = true;
          fr.x = pos[2 * static_cast<size_t>(f.frame)];
          fr.y = pos[2 * static_cast<size_t>(f.frame) + 1];
        }
      }
      ojson fj = FrameJson(fr);
      if (with_ranked) {
        // The top-K (SeqMatch-ranked) candidates as frame numbers in the
        // traverse of each, best first.
        ojson ranked = ojson::array();
        for (int64_t row : f.ranked_rows) ranked.push_back(snap->Locate(static_cast<uint64_t>(row)).second);
        fj["ranked"] = ranked;
      }
      out.push_back(fj);
    }
    return Json(200, {{"frames", out}});
  }
  if (t == "/v1/maps/{map}/distances") {
    auto ready = ReadySnapshot(I.store, map);
    if (!ready.ok()) return Error(ready.status(), rid);
    const std::shared_ptr<const MapSnapshot> snap = std::move(ready).value();
    auto frames = ParseDescriptors(req, snap->config.dim);
    if (!frames.ok()) return Error(frames.status(), rid);
    size_t ti = 0;
    if (req.query.count("traverse")) {
      const std::string& name = req.query.at("traverse");
      ti = snap->traverses.size();
      for (size_t i = 0; i < snap->traverses.size(); ++i) {
        if (snap->traverses[i].name == name) ti = i;
      }
      if (ti == snap->traverses.size()) return Error(Status::NotFound("map '" + map + "' has no traverse '" + name + "'"), rid);
    }
    auto d = DistanceMatrix(*snap, frames->view(), ti, I.opts.max_distance_entries);
    if (!d.ok()) return Error(AsContentError(d.status()), rid);
    HttpResponse r;
    r.content_type = "application/x-npy";
    r.body = index::EncodeNpy(d->view());
    return r;
  }
  return Error(Status::Internal("route without a handler: " + t), rid);
}

}  // namespace deltamap::api
