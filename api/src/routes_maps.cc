// Maps: create, list, status, delete; the traverses of a map.
#include "deltamap/api/group.h"
#include "deltamap/api/wire.h"
#include "handler_util.h"
#include "router.h"

namespace deltamap::api {
namespace {

// A map with a build waiting or running reads as building (phase "queued"
// until the build starts), so a client polling for the end of its build
// never mistakes the previous generation for it.
MapStatus WithQueue(const Call& c, MapStatus s) {
  s.builds_queued = c.svc.builds.queued(s.name);
  if (c.svc.opts.group) s.replicas = c.svc.opts.group->Replicas(s.name, s.generation);
  if (c.svc.builds.pending(s.name) > 0 && s.state != MapState::kFailed && s.state != MapState::kBuilding) {
    s.state = MapState::kBuilding;
    s.phase = "queued";
    s.progress = 0;
  }
  return s;
}

HttpResponse CreateMap(const Call& c) {
  const std::string& map = c.param("map");
  auto config = wire::DecodeMapConfig(c.req.body);
  if (!config.ok()) return Fail(c, config.status());
  bool created = false;
  if (Status s = c.svc.store.CreateMap(map, *config, &created); !s.ok()) return Fail(c, s);
  auto st = c.svc.store.GetStatus(map);
  if (!st.ok()) return Fail(c, st.status());
  return JsonResponse(created ? 201 : 200, wire::EncodeMapStatus(WithQueue(c, *st)));
}

HttpResponse ListMaps(const Call& c) {
  std::vector<MapStatus> maps = c.svc.store.List();
  for (auto& s : maps) s = WithQueue(c, std::move(s));
  return JsonResponse(200, wire::EncodeMapList(maps));
}

HttpResponse GetMap(const Call& c) {
  auto s = c.svc.store.GetStatus(c.param("map"));
  return s.ok() ? JsonResponse(200, wire::EncodeMapStatus(WithQueue(c, *s))) : Fail(c, s.status());
}

HttpResponse DeleteMap(const Call& c) {
  const std::string& map = c.param("map");
  Status s = c.svc.store.DeleteMap(map);
  return s.ok() ? JsonResponse(200, wire::EncodeNamed("deleted", map)) : Fail(c, s);
}

HttpResponse ListTraverses(const Call& c) {
  auto s = c.svc.store.GetStatus(c.param("map"));
  return s.ok() ? JsonResponse(200, wire::EncodeTraverseList(s->traverses)) : Fail(c, s.status());
}

}  // namespace

std::vector<Route> MapRoutes() {
  return {
      {"PUT", "/v1/maps/{map}", Role::kAdmin, BodySize::kSmall, CreateMap},
      {"GET", "/v1/maps", Role::kVehicle, BodySize::kSmall, ListMaps},
      {"GET", "/v1/maps/{map}", Role::kVehicle, BodySize::kSmall, GetMap},
      {"DELETE", "/v1/maps/{map}", Role::kAdmin, BodySize::kSmall, DeleteMap},
      {"GET", "/v1/maps/{map}/traverses", Role::kVehicle, BodySize::kSmall, ListTraverses},
  };
}

}  // namespace deltamap::api
