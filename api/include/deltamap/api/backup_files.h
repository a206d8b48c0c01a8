// The files of a backup directory (api/backups.h), as a writer lends them to
// followers that keep their own copy (replica groups with
// --backup-transfer http; docs/scaling.md): a listing, and byte ranges of
// one file. Read-only; paths are relative to the directory and checked, so
// nothing outside it can be named.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "deltamap/base/status.h"

namespace deltamap::api {

struct BackupFile {
  std::string path;  // relative, '/'-separated, e.g. "maps/3/shared_checksum/000012_1234_567.sst"
  uint64_t size = 0;
  // Hash64 of the content, for files of at most kHashedFileBytes (0 for
  // larger ones). BackupEngine's shared files carry their checksum and size
  // in their names; the small ones (manifests, meta, private) do not, and
  // two writers can write different ones under one name.
  uint64_t hash = 0;
};
inline constexpr uint64_t kHashedFileBytes = uint64_t{1} << 20;

// The most bytes ReadBackupFile returns at once (a follower copies a large
// table file in pieces, so a request never holds more than this).
inline constexpr uint64_t kMaxBackupFilePiece = uint64_t{8} << 20;

// Every regular file of `dir` a copy needs, sorted by path: the
// BackupEngine directories and the manifests; not the LOCK file, nor files
// being written (*.tmp). A missing directory has none.
Result<std::vector<BackupFile>> ListBackupFiles(const std::string& dir);

// Whether `path` is a plain relative path of segments of [A-Za-z0-9_.-]
// (none empty, "." or ".."), at most 512 bytes: kInvalidArgument otherwise.
Status CheckBackupPath(const std::string& path);

// Bytes [offset, offset + length) of `path` under `dir` (fewer at the end
// of the file; length at most kMaxBackupFilePiece). kNotFound when there is
// no such file, kInvalidArgument for a bad path or length.
Result<std::string> ReadBackupFile(const std::string& dir, const std::string& path, uint64_t offset,
                                   uint64_t length);

}  // namespace deltamap::api
