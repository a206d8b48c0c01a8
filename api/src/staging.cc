#include "staging.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <memory>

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

namespace {

constexpr size_t kBlock = 4096;  // O_DIRECT alignment of buffers, sizes and offsets

// pwrite until done; 0 or the errno.
int WriteAll(int fd, const char* p, size_t n, uint64_t at) {
  while (n > 0) {
    const ssize_t w = ::pwrite(fd, p, n, static_cast<off_t>(at));
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) return w < 0 ? errno : ENOSPC;
    p += w;
    at += static_cast<uint64_t>(w);
    n -= static_cast<size_t>(w);
  }
  return 0;
}

struct FreeDeleter {
  void operator()(void* p) const { std::free(p); }
};

// The payload with O_DIRECT at block-aligned `at`, padded to whole blocks:
// no copy into the page cache (the kernel's copy was most of an upload's
// CPU). An aligned buffer goes as it is; the rest through an aligned copy.
int WriteDirect(int fd, const char* p, size_t n, uint64_t at) {
  const size_t body = reinterpret_cast<uintptr_t>(p) % kBlock == 0 ? n / kBlock * kBlock : 0;
  if (body) {
    if (int err = WriteAll(fd, p, body, at)) return err;
  }
  const size_t rest = n - body, padded = (rest + kBlock - 1) / kBlock * kBlock;
  if (!padded) return 0;
  std::unique_ptr<char, FreeDeleter> buf(static_cast<char*>(std::aligned_alloc(kBlock, padded)));
  if (!buf) return ENOMEM;
  std::memcpy(buf.get(), p + body, rest);
  std::memset(buf.get() + rest, 0, padded - rest);
  return WriteAll(fd, buf.get(), padded, at + body);
}

}  // namespace

Result<uint64_t> AppendChunk(const std::string& path, index::MatrixView m) {
  std::error_code ec;
  std::filesystem::create_directories(std::filesystem::path(path).parent_path(), ec);
  if (ec) return Status::Internal("creating the staging directory of '" + path + "': " + ec.message());
  // O_DIRECT where the file system has it (not tmpfs): then every chunk
  // starts on a block boundary.
  bool direct = true;
  int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_CLOEXEC | O_DIRECT, 0644);
  if (fd < 0 && errno == EINVAL) {
    direct = false;
    fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_CLOEXEC, 0644);
  }
  if (fd < 0) return Status::Internal("opening '" + path + "': " + std::strerror(errno));
  // At the end as it is now: bytes of a write that failed half-way (a full
  // disk) or was never recorded stay unused.
  const off_t end = ::lseek(fd, 0, SEEK_END);
  const uint64_t pos = end < 0 ? 0 : direct ? (static_cast<uint64_t>(end) + kBlock - 1) / kBlock * kBlock : end;
  const char* p = reinterpret_cast<const char*>(m.data());
  const size_t n = m.rows() * m.dim() * sizeof(float);
  int err = end < 0 ? errno : direct ? WriteDirect(fd, p, n, pos) : WriteAll(fd, p, n, pos);
  ::close(fd);
  if (direct && err == EINVAL) {  // a device that refuses this alignment: buffered
    fd = ::open(path.c_str(), O_WRONLY | O_CLOEXEC);
    err = fd < 0 ? errno : WriteAll(fd, p, n, pos);
    if (fd >= 0) ::close(fd);
  }
  if (err == ENOSPC || err == EDQUOT)
    return Status::InsufficientStorage("disk full: staging a chunk in '" + path + "'");
  if (err) return Status::Internal("writing '" + path + "': " + std::strerror(err));
  return pos;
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

namespace {

// pread until done; the bytes read.
size_t ReadAll(int fd, char* p, size_t n, uint64_t at) {
  size_t got = 0;
  while (got < n) {
    const ssize_t r = ::pread(fd, p + got, n - got, static_cast<off_t>(at + got));
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) break;
    got += static_cast<size_t>(r);
  }
  return got;
}

}  // namespace

// Chunks were written past the page cache, and buffered reads of them run at
// a third of the device's speed here: the block-aligned body of a chunk is
// read with O_DIRECT into the chunk's (aligned) buffer, the rest buffered.
Status ChunkReader::ForEach(const Visit& fn, const std::vector<uint64_t>* only) const {
  const int fd = ::open(path_.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return Status::Corruption("staging file '" + path_ + "': " + std::strerror(errno));
  const int dfd = ::open(path_.c_str(), O_RDONLY | O_CLOEXEC | O_DIRECT);  // -1: buffered only
  index::Matrix chunk;
  Status st;
  for (const auto& [off, c] : manifest_) {
    if (only && !std::binary_search(only->begin(), only->end(), off)) continue;
    chunk.Resize(c.rows, dim_);
    char* buf = reinterpret_cast<char*>(chunk.data());
    const size_t bytes = c.rows * dim_ * sizeof(float);
    const bool aligned = dfd >= 0 && c.pos % kBlock == 0 && reinterpret_cast<uintptr_t>(buf) % kBlock == 0;
    const size_t body = aligned ? bytes / kBlock * kBlock : 0;
    size_t got = body ? ReadAll(dfd, buf, body, c.pos) : 0;
    if (got == body) got += ReadAll(fd, buf + body, bytes - body, c.pos + body);
    if (got != bytes) {
      st = Status::Corruption("staged chunk at offset " + std::to_string(off) + " is missing from '" + path_ + "'");
    } else if (ChunkHash(chunk.view()) != c.hash) {
      st = Status::Corruption("staged chunk at offset " + std::to_string(off) + " is damaged (hash mismatch)");
    } else {
      st = fn(off, chunk);
    }
    if (!st.ok()) break;
  }
  if (dfd >= 0) ::close(dfd);
  ::close(fd);
  return st;
}

}  // namespace deltamap::api
