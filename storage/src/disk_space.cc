#include "deltamap/storage/disk_space.h"

#include <fcntl.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>

namespace deltamap::storage {

namespace {
constexpr const char* kBallastName = ".deltamap-reserve";
// Free space a deletion (the catalog's write, RocksDB's WAL and MANIFEST)
// and a start (RocksDB's files at open) need at least.
constexpr uint64_t kRoom = uint64_t{8} << 20;

std::string Mib(uint64_t bytes) { return std::to_string(bytes >> 20) + " MiB"; }
}  // namespace

Result<std::unique_ptr<DiskSpace>> DiskSpace::Open(const Options& opts) {
  std::error_code ec;
  std::filesystem::create_directories(opts.dir, ec);
  if (ec) return Status::Unavailable("cannot create the data directory '" + opts.dir + "': " + ec.message());
  auto d = std::unique_ptr<DiskSpace>(new DiskSpace(opts));
  uint64_t free_bytes = 0, total = 0;
  if (!d->Statfs(&free_bytes, &total))
    return Status::Unavailable("cannot read the free space of '" + opts.dir + "': " + std::strerror(errno));
  std::lock_guard<std::mutex> g(d->mu_);
  if (std::filesystem::exists(d->ballast_path(), ec)) {
    d->ballast_held_ = true;
    // Started on a full disk: give the ballast back at once, so that
    // RocksDB's files at open and the first deletions have room.
    if (free_bytes < opts.reserve_bytes) d->ReleaseBallast();
  } else {
    d->MakeBallast();
  }
  if (opts.reserve_bytes && d->Statfs(&free_bytes, &total) && free_bytes < kRoom) {
    return Status::InsufficientStorage(
        "the data directory's file system ('" + opts.dir + "') has " + std::to_string(free_bytes) +
        " bytes free and no reserve file left to release; RocksDB cannot open its databases without room for "
        "their files: free at least " + Mib(kRoom) + " (other files on that file system), then start again");
  }
  return d;
}

DiskSpace::~DiskSpace() = default;

std::string DiskSpace::ballast_path() const { return opts_.dir + "/" + kBallastName; }

bool DiskSpace::Statfs(uint64_t* free_bytes, uint64_t* total_bytes) const {
  struct statvfs fs {};
  if (statvfs(opts_.dir.c_str(), &fs) != 0) return false;
  *free_bytes = static_cast<uint64_t>(fs.f_bavail) * fs.f_frsize;
  *total_bytes = static_cast<uint64_t>(fs.f_blocks) * fs.f_frsize;
  return true;
}

// The ballast is made when it leaves room for a deletion: writes are
// refused until the reserve is free besides it, so space that returns goes
// to the ballast first.
bool DiskSpace::MakeBallast() {
  if (ballast_held_ || opts_.ballast_bytes == 0 || opts_.reserve_bytes == 0) return ballast_held_;
  uint64_t free_bytes = 0, total = 0;
  if (!Statfs(&free_bytes, &total) || free_bytes < opts_.ballast_bytes + kRoom) return false;
  const std::string path = ballast_path();
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
  if (fd < 0) return false;
  const int err = posix_fallocate(fd, 0, static_cast<off_t>(opts_.ballast_bytes));
  const bool ok = err == 0 && ::fsync(fd) == 0;
  ::close(fd);
  if (!ok) {
    ::unlink(path.c_str());
    return false;
  }
  ballast_held_ = true;
  return true;
}

void DiskSpace::ReleaseBallast() {
  if (!ballast_held_) return;
  ::unlink(ballast_path().c_str());
  ballast_held_ = false;
}

DiskSpace::State DiskSpace::state() const {
  State s;
  Statfs(&s.free_bytes, &s.total_bytes);
  s.ballast_held = ballast_held_;
  s.ballast_bytes = s.ballast_held ? opts_.ballast_bytes : 0;
  s.floor_bytes = opts_.reserve_bytes + (s.ballast_held || opts_.reserve_bytes == 0 ? 0 : opts_.ballast_bytes);
  s.writable = opts_.reserve_bytes == 0 || s.free_bytes >= s.floor_bytes;
  return s;
}

Status DiskSpace::Admit(uint64_t bytes, std::string_view what) const {
  if (opts_.reserve_bytes == 0) return Status::Ok();
  const State s = state();
  if (s.free_bytes >= s.floor_bytes && s.free_bytes - s.floor_bytes >= bytes) return Status::Ok();
  return Status::InsufficientStorage(
      "disk full: " + std::string(what) + " needs about " + Mib(bytes) + ", and " + Mib(s.free_bytes) + " of " +
      Mib(s.total_bytes) + " are free on the data directory '" + opts_.dir + "', which keeps " + Mib(s.floor_bytes) +
      " in reserve (--disk-reserve" + (s.ballast_held ? "" : ", and the released reserve file") +
      "). Free space: delete maps (DELETE /v1/maps/{map}) or staged uploads, or other files on that file system; "
      "writes resume by themselves once space returns");
}

void DiskSpace::BeforeDelete() {
  std::lock_guard<std::mutex> g(mu_);
  uint64_t free_bytes = 0, total = 0;
  if (ballast_held_ && Statfs(&free_bytes, &total) && free_bytes < kRoom) ReleaseBallast();
}

void DiskSpace::Refresh() {
  std::lock_guard<std::mutex> g(mu_);
  MakeBallast();
}

}  // namespace deltamap::storage
