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

int HexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// A path segment with its %XX escapes decoded (RFC 3986; "%7E" is "~"). An
// escape that is not two hex digits stays as it is, and then names nothing.
std::string PercentDecode(const std::string& s) {
  std::string out;
  out.reserve(s.size());
  for (size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '%' && i + 2 < s.size() && HexValue(s[i + 1]) >= 0 && HexValue(s[i + 2]) >= 0) {
      out.push_back(static_cast<char>(HexValue(s[i + 1]) * 16 + HexValue(s[i + 2])));
      i += 2;
    } else {
      out.push_back(s[i]);
    }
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

Route::Route(const char* m, const char* t, Role r, BodySize b, HttpResponse (&h)(const Call&), Lane l)
    : method(m), tmpl(t), role(r), body(b), handler(&h), lane(l), parts(Split(t)) {}

const std::vector<Route>& RouteTable() {
  static const std::vector<Route> table = [] {
    std::vector<Route> all;
    for (auto group : {MapRoutes, TraverseRoutes, SessionRoutes, MatchRoutes, ProbeRoutes, AdminRoutes}) {
      for (auto& r : group()) all.push_back(std::move(r));
    }
    return all;
  }();
  return table;
}

RouteMatch FindRoute(const std::string& method, const std::string& path) {
  RouteMatch m;
  auto parts = Split(path);  // split first: an escaped '/' (%2F) stays inside its segment
  for (auto& p : parts) p = PercentDecode(p);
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
