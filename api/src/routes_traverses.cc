// Traverses: whole uploads, chunked uploads and their commit, deletion,
// positions. Commits and the index rebuild of a deletion go to the build
// pool and answer 202; their progress is in the map status.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <functional>

#include "deltamap/api/wire.h"
#include "deltamap/index/npy.h"
#include "handler_util.h"
#include "router.h"

namespace deltamap::api {
namespace {

constexpr size_t kStageRows = 4096;  // rows per staged chunk of a whole-traverse upload

Result<uint32_t> DimOf(const MapStore& store, const std::string& map) {
  DELTAMAP_ASSIGN_OR_RETURN(MapStatus s, store.GetStatus(map));
  return s.config.dim;
}

// Runs a build job; a failure is logged (the map status carries the
// message) and an exception never leaves the pool's thread.
void RunBuild(const RestOptions& opts, const std::string& what, const std::function<Status()>& build) {
  std::string failure, event = "build_failed";
  try {
    const Status s = build();
    if (!s.ok()) failure = s.ToString();
    if (s.code() == StatusCode::kUnavailable) event = "build_cancelled";
  } catch (const std::exception& e) {
    failure = std::string("exception: ") + e.what();
  } catch (...) {
    failure = "unknown exception";
  }
  if (failure.empty()) return;
  if (opts.log_error)
    opts.log_error(event, what + ": " + failure);
  else
    std::fprintf(stderr, "deltamap: %s: %s: %s\n", event.c_str(), what.c_str(), failure.c_str());
}

// Queues the commit of a staged traverse; the caller has checked CheckCommit.
HttpResponse QueueCommit(const Call& c, wire::BuildAccepted accepted) {
  accepted.queued = SubmitCommit(c.svc.builds, c.svc.store, c.svc.opts, accepted.map, accepted.traverse);
  return JsonResponse(202, wire::EncodeBuildAccepted(accepted));
}

// Whether any frame of `trav` is staged.
bool HasStaged(const MapStore& store, const std::string& map, const std::string& trav) {
  auto st = store.GetStatus(map);
  if (!st.ok()) return false;
  return std::any_of(st->staging.begin(), st->staging.end(), [&](const auto& s) { return s.first == trav; });
}

// A whole upload refused part-way (the staging quota, a full disk) takes
// back what it staged, so it holds no quota; `why` gains a note when that fails.
Status DropPartialUpload(MapStore& store, const std::string& map, const std::string& trav, Status why) {
  const Status dropped = store.DeleteTraverse(map, trav);
  if (dropped.ok()) return why;
  return Status(why.code(), why.message() + "; the frames this upload staged could not be removed (" +
                                dropped.message() + "): DELETE /v1/maps/" + map + "/traverses/" + trav);
}

HttpResponse PutTraverse(const Call& c) {
  const std::string &map = c.param("map"), &trav = c.param("traverse");
  auto dim = DimOf(c.svc.store, map);
  if (!dim.ok()) return Fail(c, dim.status());
  auto frames = ParseDescriptors(c.req, *dim);
  if (!frames.ok()) return Fail(c, frames.status());
  const bool fresh = !HasStaged(c.svc.store, map, trav);  // nothing of it staged before this request
  for (size_t off = 0; off < frames->rows(); off += kStageRows) {
    const size_t n = std::min(kStageRows, frames->rows() - off);
    auto r = c.svc.store.PutChunk(map, trav, off, frames->view().Slice(off, n));
    if (r.ok()) continue;
    return Fail(c, fresh && off > 0 ? DropPartialUpload(c.svc.store, map, trav, r.status()) : r.status());
  }
  if (Status s = c.svc.store.CheckCommit(map, trav); !s.ok()) {
    // Too few frames to commit: a whole upload leaves nothing staged behind.
    if (s.code() == StatusCode::kUnprocessable) (void)c.svc.store.DeleteTraverse(map, trav);
    return Fail(c, s);
  }
  wire::BuildAccepted a;
  a.map = map;
  a.traverse = trav;
  a.frames = frames->rows();
  return QueueCommit(c, a);
}

HttpResponse PutChunk(const Call& c) {
  const std::string &map = c.param("map"), &trav = c.param("traverse");
  auto off = QueryInt(c.req, "offset", true);
  if (!off.ok()) return Fail(c, off.status());
  auto dim = DimOf(c.svc.store, map);
  if (!dim.ok()) return Fail(c, dim.status());
  auto frames = ParseDescriptors(c.req, *dim);
  if (!frames.ok()) return Fail(c, frames.status());
  auto r = c.svc.store.PutChunk(map, trav, *off, frames->view());
  return r.ok() ? JsonResponse(200, wire::EncodeChunkAck(*r)) : Fail(c, r.status());
}

HttpResponse Commit(const Call& c) {
  const std::string &map = c.param("map"), &trav = c.param("traverse");
  if (Status s = c.svc.store.CheckCommit(map, trav); !s.ok()) return Fail(c, s);
  wire::BuildAccepted a;
  a.map = map;
  a.traverse = trav;
  return QueueCommit(c, a);
}

// A staged-only traverse is dropped at once (200); a committed one needs an
// index rebuild, queued like a commit (202).
HttpResponse DeleteTraverse(const Call& c) {
  const std::string map = c.param("map"), trav = c.param("traverse");
  auto rebuild = c.svc.store.DeleteNeedsRebuild(map, trav);
  if (!rebuild.ok()) return Fail(c, rebuild.status());
  if (!*rebuild) {
    Status s = c.svc.store.DeleteTraverse(map, trav);
    return s.ok() ? JsonResponse(200, wire::EncodeNamed("deleted", trav)) : Fail(c, s);
  }
  MapStore& store = c.svc.store;
  wire::BuildAccepted a;
  a.map = map;
  a.traverse = trav;
  a.state = "deleting";
  const RestOptions& opts = c.svc.opts;
  a.queued = c.svc.builds.Submit(map, [&store, &opts, map, trav] {
    RunBuild(opts, "deletion of " + map + "/" + trav, [&] { return store.DeleteTraverse(map, trav); });
  });
  return JsonResponse(202, wire::EncodeBuildAccepted(a));
}

HttpResponse PutPositions(const Call& c) {
  const std::string &map = c.param("map"), &trav = c.param("traverse");
  std::vector<double> xy;
  if (index::LooksLikeNpy(c.req.body)) {
    auto v = index::ParseNpyDoubles(c.req.body, 2, nullptr);
    if (!v.ok()) return Fail(c, v.status());
    xy = std::move(v).value();
  } else {
    auto m = ParseDescriptors(c.req, 2, "positions");
    if (!m.ok()) return Fail(c, m.status());
    xy.assign(m->data(), m->data() + m->rows() * 2);
  }
  Status s = c.svc.store.PutPositions(map, trav, std::move(xy));
  return s.ok() ? JsonResponse(200, wire::EncodeMapTraverse(map, trav)) : Fail(c, s);
}

HttpResponse GetPositions(const Call& c) {
  const std::string &map = c.param("map"), &trav = c.param("traverse");
  auto ready = ReadySnapshot(c.svc.store, map);
  if (!ready.ok()) return Fail(c, ready.status());
  const MapSnapshot& snap = **ready;
  for (size_t t = 0; t < snap.traverses.size(); ++t) {
    if (snap.traverses[t].name != trav) continue;
    if (snap.positions[t].empty()) {
      return Fail(c, Status::NotFound("traverse '" + trav + "' of map '" + map + "' has no positions"));
    }
    return JsonResponse(200, wire::EncodePositions(map, trav, snap.positions[t]));
  }
  return Fail(c, Status::NotFound("map '" + map + "' has no committed traverse '" + trav + "'"));
}

}  // namespace

size_t SubmitCommit(BuildPool& builds, MapStore& store, const RestOptions& opts, const std::string& map,
                    const std::string& traverse) {
  return builds.Submit(map, [&store, &opts, map, traverse] {
    RunBuild(opts, "commit of " + map + "/" + traverse, [&]() -> Status {
      const auto t0 = std::chrono::steady_clock::now();
      DELTAMAP_RETURN_IF_ERROR(store.Commit(map, traverse).status());
      if (opts.observer) {
        opts.observer->OnBuildSeconds(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      }
      return Status::Ok();
    });
  });
}

std::vector<Route> TraverseRoutes() {
  return {
      {"PUT", "/v1/maps/{map}/traverses/{traverse}", Role::kAdmin, BodySize::kLarge, PutTraverse},
      {"DELETE", "/v1/maps/{map}/traverses/{traverse}", Role::kAdmin, BodySize::kSmall, DeleteTraverse},
      {"POST", "/v1/maps/{map}/traverses/{traverse}/chunks", Role::kAdmin, BodySize::kLarge, PutChunk},
      {"POST", "/v1/maps/{map}/traverses/{traverse}/commit", Role::kAdmin, BodySize::kSmall, Commit},
      {"PUT", "/v1/maps/{map}/traverses/{traverse}/positions", Role::kAdmin, BodySize::kLarge, PutPositions},
      {"GET", "/v1/maps/{map}/traverses/{traverse}/positions", Role::kVehicle, BodySize::kSmall, GetPositions},
  };
}

}  // namespace deltamap::api
