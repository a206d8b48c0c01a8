#include "staging.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>

#include "deltamap/base/bytes.h"
#include "deltamap/index/descriptors.h"
#include "deltamap/storage/keys.h"

namespace deltamap::api {

uint64_t Contiguous(const Manifest& m) {
  uint64_t next = 0;
  for (const auto& [off, c] : m) {
    if (off != next) break;
    next += c.rows;
  }
  return next;
}

uint64_t StagedRows(const Manifest& m) {
  uint64_t n = 0;
  for (const auto& [off, c] : m) n += c.rows;
  return n;
}

Status CheckStagedFrames(const MapConfig& cfg, const std::string& traverse, const Manifest& manifest) {
  const uint64_t n = Contiguous(manifest);
  if (n != StagedRows(manifest)) {
    return Status::FailedPrecondition("staged frames of '" + traverse + "' have a gap at frame " + std::to_string(n));
  }
  index::DescriptorOptions dopt;
  dopt.op = cfg.descriptor;
  dopt.length = cfg.delta_length;
  if (index::OutputCount(static_cast<int64_t>(n), dopt) <= 0) {
    return Status::Unprocessable("traverse '" + traverse + "' has " + std::to_string(n) +
                                 " frames, fewer than L=" + std::to_string(cfg.delta_length));
  }
  return Status::Ok();
}

uint64_t ChunkHash(index::MatrixView m) {
  return Hash64(reinterpret_cast<const char*>(m.data()), m.rows() * m.dim() * sizeof(float));
}

std::string StagingPath(const std::string& map_dir, const std::string& traverse) {
  return map_dir + "/staging/" + traverse + ".f32";
}

Result<uint64_t> AppendChunk(const std::string& path, index::MatrixView m) {
  std::error_code ec;
  std::filesystem::create_directories(std::filesystem::path(path).parent_path(), ec);
  if (ec) return Status::Internal("creating the staging directory of '" + path + "': " + ec.message());
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0) return Status::Internal("opening '" + path + "': " + std::strerror(errno));
  // Appended at the end as it is now: a write that failed half-way (a full
  // disk) left bytes no manifest entry points to, and they stay unused.
  const off_t pos = ::lseek(fd, 0, SEEK_END);
  const char* p = reinterpret_cast<const char*>(m.data());
  size_t left = m.rows() * m.dim() * sizeof(float);
  int err = pos < 0 ? errno : 0;
  for (off_t at = pos; !err && left > 0;) {
    const ssize_t n = ::pwrite(fd, p, left, at);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      err = n < 0 ? errno : ENOSPC;
      break;
    }
    p += n;
    at += n;
    left -= static_cast<size_t>(n);
  }
  ::close(fd);
  if (err == ENOSPC || err == EDQUOT)
    return Status::InsufficientStorage("disk full: staging a chunk in '" + path + "'");
  if (err) return Status::Internal("writing '" + path + "': " + std::strerror(err));
  return static_cast<uint64_t>(pos);
}

void RemoveStagingFile(const std::string& path) {
  std::error_code ec;
  std::filesystem::remove(path, ec);
}

size_t RemoveOrphanStagingFiles(const std::string& map_dir, const std::map<std::string, Manifest>& staging) {
  size_t n = 0;
  std::error_code ec;
  for (const auto& f : std::filesystem::directory_iterator(map_dir + "/staging", ec)) {
    const std::string name = f.path().filename().string();
    if (name.size() < 5 || name.compare(name.size() - 4, 4, ".f32") != 0) continue;
    if (staging.count(name.substr(0, name.size() - 4))) continue;
    std::filesystem::remove(f.path(), ec);
    ++n;
  }
  return n;
}

std::string EncodeManifestValue(const ChunkMeta& c) {
  std::string v;
  storage::AppendBe32(&v, static_cast<uint32_t>(c.rows));
  storage::AppendBe64(&v, c.hash);
  storage::AppendBe64(&v, c.pos);
  return v;
}

std::optional<ChunkMeta> DecodeManifestValue(std::string_view v) {
  if (v.size() != 20) return std::nullopt;
  return ChunkMeta{storage::ReadBe32(v.data()), storage::ReadBe64(v.data() + 4), storage::ReadBe64(v.data() + 12)};
}

Status CheckChunkFits(const Manifest& m, uint64_t offset, uint64_t rows, uint64_t hash, bool* duplicate) {
  *duplicate = false;
  const auto same = m.find(offset);
  if (same != m.end()) {
    if (same->second.rows == rows && same->second.hash == hash) {
      *duplicate = true;
      return Status::Ok();
    }
    return Status::FailedPrecondition("a different chunk is already staged at offset " + std::to_string(offset));
  }
  const uint64_t end = offset + rows;
  const auto next = m.lower_bound(offset);
  if (next != m.end() && next->first < end) {
    return Status::FailedPrecondition("chunk [" + std::to_string(offset) + ", " + std::to_string(end) +
                                      ") overlaps the staged chunk at offset " + std::to_string(next->first));
  }
  if (next != m.begin()) {
    const auto prev = std::prev(next);
    if (prev->first + prev->second.rows > offset) {
      return Status::FailedPrecondition("chunk at offset " + std::to_string(offset) +
                                        " overlaps the staged chunk at offset " + std::to_string(prev->first));
    }
  }
  return Status::Ok();
}

Status ChunkReader::ForEach(const Visit& fn, const std::vector<uint64_t>* only) const {
  const int fd = ::open(path_.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return Status::Corruption("staging file '" + path_ + "': " + std::strerror(errno));
  index::Matrix chunk;
  Status st;
  for (const auto& [off, c] : manifest_) {
    if (only && !std::binary_search(only->begin(), only->end(), off)) continue;
    chunk.Resize(c.rows, dim_);
    const size_t bytes = c.rows * dim_ * sizeof(float);
    size_t got = 0;
    while (got < bytes) {
      const ssize_t n =
          ::pread(fd, reinterpret_cast<char*>(chunk.data()) + got, bytes - got, static_cast<off_t>(c.pos + got));
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) break;
      got += static_cast<size_t>(n);
    }
    if (got != bytes) {
      st = Status::Corruption("staged chunk at offset " + std::to_string(off) + " is missing from '" + path_ + "'");
    } else if (ChunkHash(chunk.view()) != c.hash) {
      st = Status::Corruption("staged chunk at offset " + std::to_string(off) + " is damaged (hash mismatch)");
    } else {
      st = fn(off, chunk);
    }
    if (!st.ok()) break;
  }
  ::close(fd);
  return st;
}

}  // namespace deltamap::api
