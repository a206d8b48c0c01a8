// Probes: liveness, readiness, version; /metrics is answered by the server.
#include "deltamap/api/follower.h"
#include "deltamap/api/wire.h"
#include "handler_util.h"
#include "router.h"

namespace deltamap::api {
namespace {

HttpResponse Livez(const Call&) { return JsonResponse(200, wire::EncodeLiveness()); }

HttpResponse Version(const Call& c) { return JsonResponse(200, wire::EncodeVersion(c.svc.opts.version)); }

// Ready once no map is building its first generation (a rebuild of a served
// map keeps serving the previous one). The maps and their states are listed
// only to a caller with a key (or when no key is configured): an open probe
// says ready or not, never what the server holds.
HttpResponse Readyz(const Call& c) {
  if (c.svc.shutting_down) return JsonResponse(503, wire::EncodeReadiness("shutting_down", {}));
  if (c.svc.draining) return JsonResponse(503, wire::EncodeReadiness("draining", {}));
  // A follower is ready once it serves a backup (its maps come whole).
  if (c.svc.opts.follower && c.svc.opts.follower->state().serving == 0) {
    return JsonResponse(503, wire::EncodeReadiness("waiting_for_backup", {}));
  }
  const bool show = Authenticated(c.req, c.svc.opts);
  std::vector<std::pair<std::string, std::string>> maps;
  bool ready = true;
  for (const auto& s : c.svc.store.List()) {
    if (show) maps.emplace_back(s.name, MapStateName(s.state));
    ready &= s.state != MapState::kBuilding || s.generation > 0;
  }
  if (!ready) return JsonResponse(503, wire::EncodeReadiness("loading", maps));
  // Ready, but backups have failed for long: still serving (200), and saying so.
  const std::string degraded = c.svc.opts.degraded ? c.svc.opts.degraded() : "";
  return JsonResponse(200, wire::EncodeReadiness(degraded.empty() ? "ready" : "degraded", maps, degraded));
}

HttpResponse Metrics(const Call& c) { return Fail(c, Status::NotFound("metrics are served by deltamapd")); }

}  // namespace

std::vector<Route> ProbeRoutes() {
  return {
      {"GET", "/livez", Role::kOpen, BodySize::kSmall, Livez, Lane::kProbe},
      {"GET", "/readyz", Role::kOpen, BodySize::kSmall, Readyz, Lane::kProbe},
      {"GET", "/metrics", Role::kOpen, BodySize::kSmall, Metrics, Lane::kProbe},
      {"GET", "/version", Role::kOpen, BodySize::kSmall, Version, Lane::kProbe},
  };
}

}  // namespace deltamap::api
