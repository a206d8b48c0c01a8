// KvStore: one RocksDB database with the column families of
// docs/storage_format.md. It stores keys and bytes; the key layout is keys.h,
// and what a map is, the map store (api/), which opens one KvStore per map
// plus a catalog, all sharing one Engine (block cache, write-buffer budget,
// Env and its background threads).
//
// A full disk (ENOSPC) is kInsufficientStorage. RocksDB then stops taking
// writes (a background error); the next write or flush first tries
// DB::Resume(), so writes come back by themselves once space is freed, with
// no restart. storage_error() says what is wrong meanwhile.
//
// Every Write() of a Batch is atomic across column families (one WAL).
// Readers see either all of a batch or none of it. Open() takes RocksDB's
// directory lock: a second process (or a second Open in this process) gets
// kUnavailable naming the lock, at once, instead of blocking. Close() (also
// run by the destructor) releases iterators, column family handles and the DB
// in the order Debian's assert-enabled RocksDB requires. All methods are safe
// to call from many threads.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <string_view>

#include "deltamap/base/status.h"

namespace rocksdb {
class Env;
}

namespace deltamap::storage {

// What every KvStore of a process shares. Thread-safe; outlives its stores
// (each holds a reference).
class Engine {
 public:
  struct Options {
    size_t block_cache_bytes = size_t{64} << 20;
    // Memtables of every store together; beyond it they flush early.
    size_t write_buffer_bytes = size_t{256} << 20;
    rocksdb::Env* env = nullptr;  // not owned; null = the default Env (tests inject faults here)
    // Free space a compaction leaves untouched: RocksDB does not start one
    // that would not fit with this much to spare. 0 = RocksDB's default.
    uint64_t compaction_buffer_bytes = 0;
  };
  static std::shared_ptr<Engine> Create(const Options& opts);
  static std::shared_ptr<Engine> Create() { return Create(Options{}); }
  ~Engine();
  // Bytes the shared block cache holds.
  size_t cache_usage() const;
  // Bytes of table files of every store (RocksDB's SstFileManager).
  uint64_t table_bytes() const;
  // Drops every cache entry no reader holds. A closed store's blocks stay in
  // the shared cache until evicted (nothing tells its keys apart), so a
  // caller that closes a store for good (a deleted map) calls this, or
  // every deletion leaves its tables' blocks resident (a few hundred bytes
  // per flushed table) until the cache is full. Other stores lose only their
  // unpinned blocks, which they read again on demand.
  void ReleaseUnusedCache();
  struct Impl;
  Impl& impl() { return *impl_; }

 private:
  Engine();
  std::unique_ptr<Impl> impl_;
};

enum class Cf : int {
  kMeta = 0,     // map records and counters (small, JSON values)
  kVectors = 1,  // reduced, normalised vectors: blocks of consecutive frames
  kBlobs = 2,    // PCA models, index blobs, positions (integrated BlobDB)
  kStaging = 3,  // empty since format 2 (chunk payloads live in staging files); kept so every database has the same set
};

struct StoreOptions {
  std::string path;
  bool create_if_missing = true;
  // fsync the WAL on commit batches (Write(..., sync=true)). Default: true.
  bool sync_commits = true;
  // Memtable budget per column family, bytes. Default: 64 MiB.
  size_t write_buffer_size = size_t{64} << 20;
  // Shared cache, write-buffer budget and Env; null = a private Engine.
  std::shared_ptr<Engine> engine;
};

// One backup of one database in a BackupEngine directory.
struct BackupInfo {
  uint32_t id = 0;
  int64_t timestamp = 0;  // seconds since the epoch
  uint64_t size = 0;      // bytes of every file the backup needs, shared or not
  uint32_t files = 0;
};

class KvStore {
 public:
  class Batch {
   public:
    Batch();
    ~Batch();
    Batch(Batch&&) noexcept;
    Batch& operator=(Batch&&) noexcept;
    void Put(Cf cf, std::string_view key, std::string_view value);
    // The same, taking the strings over (no copy of large values).
    void PutMoved(Cf cf, std::string&& key, std::string&& value);
    void Delete(Cf cf, std::string_view key);
    // Deletes keys in [begin, end).
    void DeleteRange(Cf cf, std::string_view begin, std::string_view end);
    size_t ApproximateBytes() const;
    size_t Count() const;
    void Clear();

   private:
    friend class KvStore;
    struct Impl;
    std::unique_ptr<Impl> impl_;
  };

  static Result<std::unique_ptr<KvStore>> Open(const StoreOptions& opts);
  ~KvStore();
  KvStore(const KvStore&) = delete;
  KvStore& operator=(const KvStore&) = delete;

  Status Write(Batch& batch, bool sync);
  // Write without the WAL: faster for bulk data that a crash may lose and
  // the caller writes again (a commit's vector records, flushed before the
  // commit publishes them). Column families are flushed atomically
  // (atomic_flush), so a batch spanning several of them survives or is lost
  // as a whole.
  Status WriteNoWal(Batch& batch);
  // nullopt when the key does not exist. RocksDB verifies block checksums on
  // every column family but staging (empty since format 2).
  Result<std::optional<std::string>> Get(Cf cf, std::string_view key) const;
  // Same into a caller-owned buffer (its capacity is reused); false = not found.
  Result<bool> GetInto(Cf cf, std::string_view key, std::string* value) const;
  // Visits keys in [begin, end) in byte order; fn returns false to stop.
  // Any engine error (including checksum failures) is returned as kCorruption
  // or kInternal.
  Status Scan(Cf cf, std::string_view begin, std::string_view end,
              const std::function<bool(std::string_view key, std::string_view value)>& fn) const;
  // Consistent on-disk copy (hard links where possible) into a new directory.
  // Opening that directory with Open() restores it.
  Status Checkpoint(const std::string& dir);
  // Adds a backup of this database to the RocksDB BackupEngine directory
  // `backup_dir` (created if missing), after flushing the memtables, so the
  // WAL is not needed. Incremental: table and blob files already in
  // `backup_dir` (same name, size and checksum) are not copied again.
  // Consistent as of the call; writes may go on meanwhile. Staging files
  // live outside the database and are not part of it.
  Result<BackupInfo> Backup(const std::string& backup_dir);
  // Keeps only the backups of `backup_dir` whose ids are in `keep`, deleting
  // the files no kept backup needs (a backup a caller still lists is never
  // touched, however many others there are).
  static Status KeepBackups(const std::string& backup_dir, const std::set<uint32_t>& keep);
  // Restores backup `id` of `backup_dir` into `db_dir` (created; any
  // database files there are replaced), verifying each file's checksum.
  // Another process may be adding backups to `backup_dir` meanwhile;
  // purging the one being restored makes this fail (kNotFound or kCorruption).
  static Status RestoreBackup(const std::string& backup_dir, uint32_t id, const std::string& db_dir);
  Status Flush();
  Status Close();
  const std::string& path() const { return path_; }
  // Empty while writes work; else why they do not (e.g. the disk is full).
  std::string storage_error() const;

 private:
  KvStore();
  Status WriteImpl(Batch& batch, bool sync, bool no_wal);
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::string path_;
};

}  // namespace deltamap::storage
