// DiskSpace: the free space of the data directory's file system, checked
// before every write so that RocksDB never meets a full disk (Debian's
// RocksDB 7.8 aborts on some ENOSPC paths instead of returning an error).
//
// Two margins keep a full disk an answer:
// - the reserve: a write is admitted only if, after its estimated size,
//   at least reserve_bytes stay free. Below it writes are kInsufficientStorage
//   naming what to free, while deletions, RocksDB's flushes and compactions
//   and the WAL go on in the space the reserve leaves;
// - the ballast: a file of ballast_bytes (`.deltamap-reserve` in the data
//   directory) held while space is plentiful. When the disk fills anyway
//   (another process, an estimate too low) it is released before a deletion
//   or at start, so that a deletion, and RocksDB's own files at open, have
//   room. While it is released the reserve counts it too, so space that
//   returns goes to the ballast first; it is made again once that fits.
// Writes resume by themselves when space returns (each write looks again).
// No RocksDB here. Thread-safe.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>

#include "deltamap/base/status.h"

namespace deltamap::storage {

class DiskSpace {
 public:
  struct Options {
    std::string dir;                             // the data directory (created if missing)
    uint64_t reserve_bytes = uint64_t{256} << 20;  // 0 = no checks, no ballast
    uint64_t ballast_bytes = uint64_t{128} << 20;  // 0 = no ballast file
  };
  struct State {
    uint64_t free_bytes = 0;   // available to this process (statvfs f_bavail), the ballast not counted
    uint64_t total_bytes = 0;
    uint64_t floor_bytes = 0;  // free space below which writes are refused (reserve, plus a released ballast)
    bool ballast_held = false;
    uint64_t ballast_bytes = 0;  // held now
    bool writable = true;  // free_bytes >= floor_bytes
  };

  // Looks at the file system, then makes the ballast (when it leaves room
  // for a deletion) or, when free space is already below the reserve,
  // releases it: the store then starts read-only (serves, deletes) until
  // space returns. kInsufficientStorage when even then less than 8 MiB is
  // free (RocksDB could not open its databases), saying what to free.
  static Result<std::unique_ptr<DiskSpace>> Open(const Options& opts);
  ~DiskSpace();

  // Ok when `bytes` more can be written and leave the floor free; else
  // kInsufficientStorage: "disk full: <what> needs ~N bytes, F of T bytes
  // are free on <dir>, below the reserve ..." with what to free.
  Status Admit(uint64_t bytes, std::string_view what) const;
  // Before a deletion: releases the ballast when less than 8 MiB is free,
  // so the deletion's own writes (catalog, WAL) have room.
  void BeforeDelete();
  // Once a second (housekeeping): makes the ballast again when it leaves
  // room for a deletion (a deletion's freed space refills it first).
  void Refresh();
  State state() const;
  const Options& options() const { return opts_; }
  std::string ballast_path() const;

 private:
  explicit DiskSpace(Options opts) : opts_(std::move(opts)) {}
  bool Statfs(uint64_t* free_bytes, uint64_t* total_bytes) const;
  bool MakeBallast();    // REQUIRES mu_
  void ReleaseBallast();  // REQUIRES mu_

  const Options opts_;
  mutable std::mutex mu_;
  std::atomic<bool> ballast_held_{false};
};

}  // namespace deltamap::storage
