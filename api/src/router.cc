#include "router.h"

namespace deltamap::api {

namespace {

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

bool IsParam(const std::string& segment) {
  return segment.size() > 2 && segment.front() == '{' && segment.back() == '}';
}

// Whether `parts` fit the route's template; fills *params.
bool Fits(const Route& r, const std::vector<std::string>& parts, std::map<std::string, std::string>* params) {
  if (r.parts.size() != parts.size()) return false;
  for (size_t i = 0; i < parts.size(); ++i) {
    const std::string& t = r.parts[i];
    if (IsParam(t))
      (*params)[t.substr(1, t.size() - 2)] = parts[i];
    else if (t != parts[i])
      return false;
  }
  return true;
}

}  // namespace

Route::Route(const char* m, const char* t, Role r, BodySize b, HttpResponse (&h)(const Call&))
    : method(m), tmpl(t), role(r), body(b), handler(&h), parts(Split(t)) {}

const std::vector<Route>& RouteTable() {
  static const std::vector<Route> table = [] {
    std::vector<Route> all;
    for (auto group : {MapRoutes, TraverseRoutes, SessionRoutes, MatchRoutes, ProbeRoutes}) {
      for (auto& r : group()) all.push_back(std::move(r));
    }
    return all;
  }();
  return table;
}

RouteMatch FindRoute(const std::string& method, const std::string& path) {
  RouteMatch m;
  const auto parts = Split(path);
  for (const auto& r : RouteTable()) {
    std::map<std::string, std::string> params;
    if (!Fits(r, parts, &params)) continue;
    if (r.method != method) {
      m.path_known = true;
      continue;
    }
    m.route = &r;
    m.params = std::move(params);
    return m;
  }
  return m;
}

}  // namespace deltamap::api
