#include "backup_puller.h"

#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "deltamap/api/backup_files.h"
#include "http_call.h"

namespace deltamap::server {
namespace fs = std::filesystem;
using Json = nlohmann::json;

namespace {

std::string Escape(const std::string& s) {
  std::string out;
  for (unsigned char c : s) {
    if (std::isalnum(c) || c == '-' || c == '_' || c == '.' || c == '~') {
      out += static_cast<char>(c);
    } else {
      char b[4];
      std::snprintf(b, sizeof(b), "%%%02X", c);
      out += b;
    }
  }
  return out;
}

bool IsManifest(const std::string& path) { return path.rfind("manifests/", 0) == 0; }

}  // namespace

Status BackupPuller::Fetch(const std::string& host, const std::string& port, const std::string& path, uint64_t size,
                           Pass* pass) {
  const std::string to = dir_ + "/" + path, part = to + ".part";
  std::error_code ec;
  fs::create_directories(fs::path(to).parent_path(), ec);
  if (ec) return Status::Internal("creating the directory of '" + to + "': " + ec.message());
  {
    std::ofstream out(part, std::ios::binary | std::ios::trunc);
    if (!out) return Status::Internal("cannot write '" + part + "'");
    for (uint64_t off = 0; off < size;) {
      const uint64_t n = std::min(api::kMaxBackupFilePiece, size - off);
      const std::string target = "/v1/admin/backup-file?path=" + Escape(path) + "&offset=" + std::to_string(off) +
                                 "&length=" + std::to_string(n);
      DELTAMAP_ASSIGN_OR_RETURN(HttpCallReply r, HttpCall(host, port, "GET", target, "", Auth(), timeout_s_,
                                                          api::kMaxBackupFilePiece + 4096));
      if (r.status != 200 || r.body.size() != n) {
        return Status::Unavailable("fetching '" + path + "' from " + host + ":" + port + ": HTTP " +
                                   std::to_string(r.status) + ", " + std::to_string(r.body.size()) + " bytes");
      }
      out.write(r.body.data(), static_cast<std::streamsize>(r.body.size()));
      off += n;
      pass->bytes_fetched += n;
    }
    if (!out.flush()) return Status::Internal("cannot write '" + part + "'");
  }
  fs::rename(part, to, ec);
  if (ec) return Status::Internal("renaming '" + part + "': " + ec.message());
  ++pass->files_fetched;
  return Status::Ok();
}

Result<BackupPuller::Pass> BackupPuller::Mirror(const std::string& address) {
  const size_t colon = address.rfind(':');
  if (colon == std::string::npos) return Status::InvalidArgument("the writer's address '" + address + "' has no port");
  const std::string host = address.substr(0, colon), port = address.substr(colon + 1);
  DELTAMAP_ASSIGN_OR_RETURN(HttpCallReply list,
                            HttpCall(host, port, "GET", "/v1/admin/backup-files", "", Auth(), timeout_s_, 64 << 20));
  if (list.status != 200) {
    return Status::Unavailable("the writer at " + address + " answered " + std::to_string(list.status) +
                               " to the backup listing: " + list.body.substr(0, 200));
  }
  const Json j = Json::parse(list.body, nullptr, false);
  if (!j.is_object() || !j.contains("files") || !j["files"].is_array())
    return Status::Unavailable("the writer's backup listing is not JSON");
  struct Remote {
    uint64_t size = 0;
    std::string hash;
  };
  std::map<std::string, Remote> remote;
  for (const Json& f : j["files"]) {
    if (!f.is_object() || !f.contains("path") || !f["path"].is_string() || !f.contains("size") ||
        !f["size"].is_number_unsigned())
      return Status::Unavailable("the writer's backup listing has a malformed entry");
    const std::string path = f["path"].get<std::string>();
    DELTAMAP_RETURN_IF_ERROR(api::CheckBackupPath(path));
    remote[path] = {f["size"].get<uint64_t>(), f.contains("hash") && f["hash"].is_string() ? f["hash"].get<std::string>() : ""};
  }
  DELTAMAP_ASSIGN_OR_RETURN(std::vector<api::BackupFile> have, api::ListBackupFiles(dir_));
  std::map<std::string, api::BackupFile> local;
  for (const auto& f : have) local[f.path] = f;
  Pass pass;
  for (int manifests = 0; manifests < 2; ++manifests) {  // data files first, the manifests last
    for (const auto& [path, r] : remote) {
      if (IsManifest(path) != (manifests == 1)) continue;
      // The same file: the same size, and for a small one the same content
      // (another writer may have written another one under this name).
      const auto it = local.find(path);
      if (it != local.end() && it->second.size == r.size &&
          (r.hash.empty() || (it->second.hash && std::to_string(it->second.hash) == r.hash)))
        continue;
      DELTAMAP_RETURN_IF_ERROR(Fetch(host, port, path, r.size, &pass));
    }
  }
  for (int manifests = 1; manifests >= 0; --manifests) {  // the manifests first, then what only they named
    for (const auto& [path, f] : local) {
      if (remote.count(path) || IsManifest(path) != (manifests == 1)) continue;
      std::error_code ec;
      if (fs::remove(dir_ + "/" + path, ec)) ++pass.files_removed;
    }
  }
  return pass;
}

}  // namespace deltamap::server
