// The route table of the REST API. A Route is one entry: method, path
// template, who may call it, its body limit and its handler; a Route cannot
// be made without a handler, so the dispatcher never meets a route it cannot
// serve. Handlers are grouped by resource, one file each (routes_maps.cc,
// routes_traverses.cc, routes_sessions.cc, routes_match.cc, routes_probes.cc),
// and each group lists its own entries.
#pragma once

#include <atomic>
#include <map>
#include <string>
#include <vector>

#include "deltamap/api/build_pool.h"
#include "deltamap/api/map_store.h"
#include "deltamap/api/rest.h"
#include "deltamap/api/session.h"

namespace deltamap::api {

enum class Role { kOpen, kVehicle, kAdmin };
enum class BodySize { kSmall, kLarge };  // RestOptions::max_small_body_bytes / max_body_bytes

// What a handler may use: the services and the API's options.
struct Services {
  MapStore& store;
  SessionManager& sessions;
  BuildPool& builds;
  const RestOptions& opts;
  const std::atomic<bool>& shutting_down;
  std::atomic<bool>& draining;  // PUT /v1/admin/drain: /readyz 503, everything else served
};

// One call of a handler: the request, its path parameters and the services.
struct Call {
  const HttpRequest& req;
  const std::map<std::string, std::string>& params;
  Services& svc;
  // A path parameter of the route's template ("map", "traverse", "id").
  const std::string& param(const std::string& name) const { return params.at(name); }
  const std::string& rid() const { return req.request_id; }
};

using Handler = HttpResponse (*)(const Call&);

struct Route {
  Route(const char* method, const char* tmpl, Role role, BodySize body, HttpResponse (&handler)(const Call&),
        Lane lane = Lane::kInteractive);
  std::string method, tmpl;
  Role role;
  BodySize body;
  Handler handler;  // never null
  Lane lane;
  std::vector<std::string> parts;  // template segments, "{name}" for parameters
};

struct RouteMatch {
  const Route* route = nullptr;  // null: no route for this method and path
  bool path_known = false;       // the path matches a template under another method (405)
  std::map<std::string, std::string> params;
};
RouteMatch FindRoute(const std::string& method, const std::string& path);
// Whether the request carries a configured key (or no key is configured).
bool Authenticated(const HttpRequest& req, const RestOptions& opts);
const std::vector<Route>& RouteTable();

// The groups the table is made of.
std::vector<Route> MapRoutes();
std::vector<Route> TraverseRoutes();
std::vector<Route> SessionRoutes();
std::vector<Route> MatchRoutes();
std::vector<Route> ProbeRoutes();
std::vector<Route> AdminRoutes();

}  // namespace deltamap::api
