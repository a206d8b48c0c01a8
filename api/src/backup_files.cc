#include "deltamap/api/backup_files.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "deltamap/base/bytes.h"

namespace deltamap::api {
namespace fs = std::filesystem;

namespace {

// Hash64 of a small file's content (1 for one that cannot be read, so it is never taken as the same).
uint64_t HashFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return in.bad() ? 1 : Hash64(bytes.data(), bytes.size()) | 1;
}

}  // namespace

Status CheckBackupPath(const std::string& path) {
  if (path.empty() || path.size() > 512) return Status::InvalidArgument("a backup file path must be 1-512 bytes");
  size_t start = 0;
  while (start <= path.size()) {
    const size_t slash = std::min(path.find('/', start), path.size());
    const std::string seg = path.substr(start, slash - start);
    const bool plain = std::all_of(seg.begin(), seg.end(), [](char c) {
      return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '.' || c == '-';
    });
    if (seg.empty() || seg == "." || seg == ".." || !plain) {
      return Status::InvalidArgument("'" + path + "' is not a plain relative path of [A-Za-z0-9_.-] segments");
    }
    start = slash + 1;
  }
  return Status::Ok();
}

Result<std::vector<BackupFile>> ListBackupFiles(const std::string& dir) {
  std::vector<BackupFile> out;
  std::error_code ec;
  if (!fs::exists(dir, ec)) return out;
  for (fs::recursive_directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    std::error_code fec;
    if (!it->is_regular_file(fec)) continue;
    const std::string rel = fs::relative(it->path(), dir, fec).generic_string();
    // Not the lock, nor anything being written: a *.tmp file or a file in a
    // *.tmp directory (BackupEngine's backup in progress), a *.part copy.
    const bool writing = rel.ends_with(".tmp") || rel.find(".tmp/") != std::string::npos || rel.ends_with(".part");
    if (fec || rel == "LOCK" || writing || !CheckBackupPath(rel).ok()) continue;
    const uint64_t size = it->file_size(fec);
    if (!fec) out.push_back({rel, size, size <= kHashedFileBytes ? HashFile(it->path().string()) : 0});
  }
  if (ec) return Status::Internal("listing '" + dir + "': " + ec.message());
  std::sort(out.begin(), out.end(), [](const BackupFile& a, const BackupFile& b) { return a.path < b.path; });
  return out;
}

Result<std::string> ReadBackupFile(const std::string& dir, const std::string& path, uint64_t offset,
                                   uint64_t length) {
  DELTAMAP_RETURN_IF_ERROR(CheckBackupPath(path));
  if (length == 0 || length > kMaxBackupFilePiece) {
    return Status::InvalidArgument("length must be 1-" + std::to_string(kMaxBackupFilePiece) + " bytes");
  }
  const std::string full = dir + "/" + path;
  std::error_code ec;
  if (!fs::is_regular_file(full, ec)) return Status::NotFound("no backup file '" + path + "'");
  const uint64_t size = fs::file_size(full, ec);
  if (ec) return Status::NotFound("no backup file '" + path + "'");
  if (offset > size) return Status::InvalidArgument("offset " + std::to_string(offset) + " is past the end");
  std::ifstream in(full, std::ios::binary);
  std::string out(static_cast<size_t>(std::min(length, size - offset)), '\0');
  in.seekg(static_cast<std::streamoff>(offset));
  if (!in.read(out.data(), static_cast<std::streamsize>(out.size()))) {
    return Status::NotFound("backup file '" + path + "' changed while it was read");
  }
  return out;
}

}  // namespace deltamap::api
