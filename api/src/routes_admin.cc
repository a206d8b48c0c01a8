// Admin routes beside the maps: backups (POST /v1/admin/backups makes one of
// the live store on a writer; GET lists those in the backup directory, and
// on a follower what it serves) and draining (PUT/DELETE /v1/admin/drain).
#include <nlohmann/json.hpp>

#include "deltamap/api/backup_files.h"
#include "deltamap/api/backups.h"
#include "deltamap/api/follower.h"
#include "deltamap/api/group.h"
#include "handler_util.h"
#include "router.h"

namespace deltamap::api {
namespace {

using Json = nlohmann::json;

Json ManifestJson(const BackupManifest& m) { return Json::parse(BackupManifestJson(m)); }

Json FollowerJson(const Follower& f) {
  const Follower::State s = f.state();
  return {{"backup_dir", f.backup_dir()},
          {"serving", s.serving},
          {"serving_term", s.serving_term},
          {"newest", s.newest},
          {"refused", s.refused},
          {"refusal", s.refusal},
          {"last_poll", s.last_poll},
          {"error", s.error},
          {"last_restore_seconds", s.last_restore_s}};
}

HttpResponse CreateBackupRoute(const Call& c) {
  const RestOptions& o = c.svc.opts;
  if (o.group) {
    auto m = o.group->BackupNow();
    return m.ok() ? JsonResponse(201, BackupManifestJson(*m)) : Fail(c, m.status());
  }
  if (o.backup_dir.empty()) {
    return Fail(c, Status::FailedPrecondition("backups are off: start deltamapd with --backup-dir DIR"));
  }
  if (c.svc.shutting_down) return Fail(c, Status::Unavailable("the server is shutting down"));
  std::string retention_error;
  auto m = CreateBackup(c.svc.store, BackupOptions{o.backup_dir, o.backup_keep, o.node_id, 0, {}}, &retention_error);
  if (!m.ok()) return Fail(c, m.status());
  if (!retention_error.empty() && o.log_error) o.log_error("backup retention failed", retention_error);
  return JsonResponse(201, BackupManifestJson(*m));
}

HttpResponse ListBackupsRoute(const Call& c) {
  const RestOptions& o = c.svc.opts;
  const std::string dir = o.follower ? o.follower->backup_dir() : o.backup_dir;
  Json j = {{"backup_dir", dir}, {"backups", Json::array()}, {"damaged", Json::array()}};
  if (o.follower) j["follower"] = FollowerJson(*o.follower);
  if (dir.empty()) return JsonResponse(200, j.dump());
  std::vector<std::string> damaged;
  auto all = ListBackups(dir, &damaged);
  if (!all.ok()) return Fail(c, all.status());
  for (const auto& d : damaged) j["damaged"].push_back(d);
  for (const auto& m : *all) j["backups"].push_back(ManifestJson(m));
  return JsonResponse(200, j.dump(-1, ' ', false, Json::error_handler_t::replace));
}

// The backup directory's files, for a follower that keeps its own copy.
HttpResponse BackupFilesRoute(const Call& c) {
  const std::string& dir = c.svc.opts.backup_dir;
  if (dir.empty()) return Fail(c, Status::FailedPrecondition("backups are off: start deltamapd with --backup-dir DIR"));
  auto files = ListBackupFiles(dir);
  if (!files.ok()) return Fail(c, files.status());
  Json list = Json::array();
  for (const auto& f : *files) {
    Json e = {{"path", f.path}, {"size", f.size}};
    if (f.hash) e["hash"] = std::to_string(f.hash);  // a decimal string: JSON numbers lose 64-bit precision
    list.push_back(std::move(e));
  }
  return JsonResponse(200, Json({{"files", list}}).dump());
}

// Bytes of one backup file: ?path=P&offset=O&length=L (at most 8 MiB).
HttpResponse BackupFileRoute(const Call& c) {
  const std::string& dir = c.svc.opts.backup_dir;
  if (dir.empty()) return Fail(c, Status::FailedPrecondition("backups are off: start deltamapd with --backup-dir DIR"));
  const auto p = c.req.query.find("path");
  if (p == c.req.query.end()) return Fail(c, Status::InvalidArgument("query parameter 'path' is required"));
  auto offset = QueryInt(c.req, "offset", false, 0);
  if (!offset.ok()) return Fail(c, offset.status());
  auto length = QueryInt(c.req, "length", false, kMaxBackupFilePiece);
  if (!length.ok()) return Fail(c, length.status());
  auto bytes = ReadBackupFile(dir, p->second, *offset, *length);
  if (!bytes.ok()) return Fail(c, bytes.status());
  HttpResponse r;
  r.content_type = "application/octet-stream";
  r.body = std::move(bytes).value();
  return r;
}

// A replica group member's view: its role, the writer and its term, what
// it serves.
HttpResponse GroupRoute(const Call& c) {
  if (!c.svc.opts.group) {
    return Fail(c, Status::NotFound("this node is not in a replica group: start it with --group G --etcd URL"));
  }
  const GroupStatus s = c.svc.opts.group->status();
  Json maps = Json::object();
  for (const auto& [name, gen] : s.maps) maps[name] = gen;
  const Json j = {{"group", s.group},   {"node", s.node},
                  {"role", s.role},     {"term", s.term},
                  {"writer", s.writer}, {"writer_address", s.writer_address},
                  {"serving_backup", s.serving_backup}, {"maps", maps}};
  return JsonResponse(200, j.dump(-1, ' ', false, Json::error_handler_t::replace));
}

// Draining: /readyz answers 503 "draining", so proxies send this node no new
// sessions, while its open sessions and every other route go on.
HttpResponse Drain(const Call& c) {
  const bool was = c.svc.draining.exchange(true);
  return JsonResponse(was ? 200 : 201, Json({{"draining", true}}).dump());
}

HttpResponse Undrain(const Call& c) {
  c.svc.draining = false;
  return JsonResponse(200, Json({{"draining", false}}).dump());
}

}  // namespace

std::vector<Route> AdminRoutes() {
  return {
      {"POST", "/v1/admin/backups", Role::kAdmin, BodySize::kSmall, CreateBackupRoute},
      {"GET", "/v1/admin/backups", Role::kAdmin, BodySize::kSmall, ListBackupsRoute},
      {"GET", "/v1/admin/group", Role::kAdmin, BodySize::kSmall, GroupRoute},
      {"GET", "/v1/admin/backup-files", Role::kAdmin, BodySize::kSmall, BackupFilesRoute},
      {"GET", "/v1/admin/backup-file", Role::kAdmin, BodySize::kSmall, BackupFileRoute},
      {"PUT", "/v1/admin/drain", Role::kAdmin, BodySize::kSmall, Drain},
      {"DELETE", "/v1/admin/drain", Role::kAdmin, BodySize::kSmall, Undrain},
  };
}

}  // namespace deltamap::api
