// The only translation unit that includes RocksDB.
#include "deltamap/storage/kv_store.h"

#include <rocksdb/cache.h>
#include <rocksdb/db.h>
#include <rocksdb/options.h>
#include <rocksdb/slice_transform.h>
#include <rocksdb/sst_file_manager.h>
#include <rocksdb/table.h>
#include <rocksdb/utilities/backup_engine.h>
#include <rocksdb/utilities/checkpoint.h>
#include <rocksdb/write_batch.h>
#include <rocksdb/write_buffer_manager.h>

#include <atomic>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <mutex>
#include <tuple>
#include <vector>

namespace deltamap::storage {
namespace {

const char* const kCfNames[] = {"meta", "vectors", "blobs", "staging"};
constexpr int kNumCf = 4;

Status FromRocks(const rocksdb::Status& s, const std::string& what) {
  if (s.ok()) return Status::Ok();
  const std::string msg = what + ": " + s.ToString();
  if (s.IsCorruption()) return Status::Corruption(msg);
  if (s.IsNotFound()) return Status::NotFound(msg);
  if (s.IsIOError() && s.ToString().find("lock") != std::string::npos) {
    return Status::Unavailable(msg + " (is another deltamapd using this data directory?)");
  }
  if (s.IsBusy() || s.IsTimedOut() || s.IsTryAgain()) return Status::Unavailable(msg);
  if (s.IsNoSpace() || s.ToString().find("No space left") != std::string::npos) {
    return Status::InsufficientStorage("disk full: " + msg);
  }
  return Status::Internal(msg);
}

// RocksDB's info log, to stderr (warnings and errors only) instead of a LOG
// file in the data directory: on a full disk Debian's RocksDB asserts on
// the LOG file's next append after a failed one (writable_file_writer.h,
// sync_without_flush_called_), even during DB::Close.
class StderrLogger : public rocksdb::Logger {
 public:
  StderrLogger() : rocksdb::Logger(rocksdb::InfoLogLevel::WARN_LEVEL) {}
  using rocksdb::Logger::Logv;
  void Logv(const char* format, va_list ap) override {
    char line[1024];
    std::vsnprintf(line, sizeof(line), format, ap);
    // Every new database logs that its directory did not exist yet.
    if (std::strstr(line, "Error when reading") && std::strstr(line, " dir NotFound")) return;
    std::fprintf(stderr, "rocksdb: %s\n", line);
  }
};

}  // namespace

struct Engine::Impl {
  std::shared_ptr<rocksdb::Cache> cache;
  std::shared_ptr<rocksdb::WriteBufferManager> write_buffers;
  // Every store's table files, so that RocksDB's compactions (which check
  // free space against their size plus this buffer before they start) and
  // the metrics see one figure.
  std::shared_ptr<rocksdb::SstFileManager> sst;
  std::shared_ptr<rocksdb::Logger> log = std::make_shared<StderrLogger>();
  rocksdb::Env* env = nullptr;
};

Engine::Engine() : impl_(std::make_unique<Impl>()) {}
Engine::~Engine() = default;

std::shared_ptr<Engine> Engine::Create(const Options& opts) {
  auto e = std::shared_ptr<Engine>(new Engine());
  e->impl_->cache = rocksdb::NewLRUCache(opts.block_cache_bytes);
  e->impl_->write_buffers = std::make_shared<rocksdb::WriteBufferManager>(opts.write_buffer_bytes);
  e->impl_->env = opts.env;
  e->impl_->sst.reset(rocksdb::NewSstFileManager(opts.env ? opts.env : rocksdb::Env::Default()));
  if (opts.compaction_buffer_bytes) e->impl_->sst->SetCompactionBufferSize(opts.compaction_buffer_bytes);
  return e;
}

size_t Engine::cache_usage() const { return impl_->cache->GetUsage(); }
uint64_t Engine::table_bytes() const { return impl_->sst->GetTotalSize(); }
void Engine::ReleaseUnusedCache() { impl_->cache->EraseUnRefEntries(); }

// Operations are recorded with a column family index and bound to handles at
// Write(), so a Batch can be built without a store.
struct KvStore::Batch::Impl {
  std::vector<std::tuple<char, int, std::string, std::string>> ops;  // 'P', 'D', 'R'
  size_t bytes = 0;
};

KvStore::Batch::Batch() : impl_(std::make_unique<Impl>()) {}
KvStore::Batch::~Batch() = default;
KvStore::Batch::Batch(Batch&&) noexcept = default;
KvStore::Batch& KvStore::Batch::operator=(Batch&&) noexcept = default;

void KvStore::Batch::Put(Cf cf, std::string_view k, std::string_view v) {
  impl_->ops.emplace_back('P', static_cast<int>(cf), std::string(k), std::string(v));
  impl_->bytes += k.size() + v.size();
}
void KvStore::Batch::PutMoved(Cf cf, std::string&& k, std::string&& v) {
  impl_->bytes += k.size() + v.size();
  impl_->ops.emplace_back('P', static_cast<int>(cf), std::move(k), std::move(v));
}
void KvStore::Batch::Delete(Cf cf, std::string_view k) {
  impl_->ops.emplace_back('D', static_cast<int>(cf), std::string(k), std::string());
  impl_->bytes += k.size();
}
void KvStore::Batch::DeleteRange(Cf cf, std::string_view b, std::string_view e) {
  impl_->ops.emplace_back('R', static_cast<int>(cf), std::string(b), std::string(e));
  impl_->bytes += b.size() + e.size();
}
size_t KvStore::Batch::ApproximateBytes() const { return impl_->bytes; }
size_t KvStore::Batch::Count() const { return impl_->ops.size(); }
void KvStore::Batch::Clear() {
  impl_->ops.clear();
  impl_->bytes = 0;
}

struct KvStore::Impl {
  std::shared_ptr<Engine> engine;
  std::mutex close_mu;
  // Set after an I/O error (a full disk): the next write resumes RocksDB first.
  std::atomic<bool> degraded{false};
  mutable std::mutex error_mu;
  std::string error;
  // Records an engine error that stops writes (kept until a resume works).
  Status Failed(const rocksdb::Status& s, const std::string& what) {
    Status st = FromRocks(s, what);
    if (s.IsIOError() || s.IsNoSpace()) {
      std::lock_guard<std::mutex> l(error_mu);
      error = st.message();
      degraded = true;
    }
    return st;
  }
  // Ok when writes work (resuming RocksDB after an earlier error if needed).
  Status Resume() {
    if (!degraded) return Status::Ok();
    const rocksdb::Status s = db->Resume();
    // Busy: RocksDB's own recovery (it polls for free space) is under way.
    if (s.IsBusy()) {
      std::lock_guard<std::mutex> l(error_mu);
      return Status::InsufficientStorage(error + " (writes resume when space returns)");
    }
    if (!s.ok()) return Failed(s, "writes stopped after a storage error and cannot resume yet");
    std::lock_guard<std::mutex> l(error_mu);
    error.clear();
    degraded = false;
    return Status::Ok();
  }
  rocksdb::DB* db = nullptr;
  std::vector<rocksdb::ColumnFamilyHandle*> handles;  // [default, meta, vectors, blobs, staging]
  rocksdb::ColumnFamilyHandle* cf(Cf c) const { return handles[static_cast<size_t>(c) + 1]; }
};

KvStore::KvStore() : impl_(std::make_unique<Impl>()) {}
KvStore::~KvStore() { (void)Close(); }

Result<std::unique_ptr<KvStore>> KvStore::Open(const StoreOptions& opts) {
  if (opts.path.empty()) return Status::InvalidArgument("store path is empty");
  rocksdb::DBOptions dbo;
  dbo.create_if_missing = opts.create_if_missing;
  dbo.create_missing_column_families = true;
  dbo.max_background_jobs = 2;
  dbo.paranoid_checks = true;
  // With several column families, one that is rarely written (meta) would
  // otherwise pin every WAL file since its last flush, and a restart after a
  // large upload would replay gigabytes. Bound the WAL: older logs force a flush.
  dbo.max_total_wal_size = uint64_t{256} << 20;
  // A batch may span CFs (a commit's records and its manifest changes): flush all CFs together.
  dbo.atomic_flush = true;
  // No periodic stats dumps into LOG or a stats column family: /metrics is
  // the place for figures, and every open registers these tasks in
  // RocksDB's process-wide timer, where a closed database's cancelled
  // entries stay until their next due time (600 s): a map churn of a few
  // per second kept ~1 MB of them alive.
  dbo.stats_dump_period_sec = 0;
  dbo.stats_persist_period_sec = 0;
  const std::shared_ptr<Engine> engine = opts.engine ? opts.engine : Engine::Create();
  dbo.write_buffer_manager = engine->impl().write_buffers;
  dbo.sst_file_manager = engine->impl().sst;
  dbo.info_log = engine->impl().log;
  if (engine->impl().env) dbo.env = engine->impl().env;
  rocksdb::BlockBasedTableOptions table;
  table.block_cache = engine->impl().cache;
  rocksdb::ColumnFamilyOptions base;
  base.write_buffer_size = opts.write_buffer_size;
  base.table_factory.reset(rocksdb::NewBlockBasedTableFactory(table));
  std::vector<rocksdb::ColumnFamilyDescriptor> cfs;
  cfs.emplace_back(rocksdb::kDefaultColumnFamilyName, base);
  for (int i = 0; i < kNumCf; ++i) {
    rocksdb::ColumnFamilyOptions o = base;
    if (i == static_cast<int>(Cf::kVectors)) {
      o.compression = rocksdb::kNoCompression;  // float data does not compress
    } else if (i == static_cast<int>(Cf::kStaging)) {
      // Raw chunks are large and short-lived: keep them out of the LSM tree
      // (BlobDB), so compaction moves keys, not gigabytes of floats.
      o.compression = rocksdb::kNoCompression;
      o.enable_blob_files = true;
      o.min_blob_size = 1024;
      o.blob_compression_type = rocksdb::kNoCompression;
      o.enable_blob_garbage_collection = true;
    } else if (i == static_cast<int>(Cf::kBlobs)) {
      o.enable_blob_files = true;  // integrated BlobDB for large values
      o.min_blob_size = 4096;
      o.blob_compression_type = rocksdb::kLZ4Compression;
      o.enable_blob_garbage_collection = true;
    }
    cfs.emplace_back(kCfNames[i], o);
  }
  auto store = std::unique_ptr<KvStore>(new KvStore());
  store->path_ = opts.path;
  store->impl_->engine = engine;
  rocksdb::Status s = rocksdb::DB::Open(dbo, opts.path, cfs, &store->impl_->handles, &store->impl_->db);
  if (!s.ok()) {
    store->impl_->db = nullptr;
    store->impl_->handles.clear();
    return FromRocks(s, "opening store at '" + opts.path + "'");
  }
  return store;
}

Status KvStore::WriteNoWal(Batch& batch) { return WriteImpl(batch, false, true); }
Status KvStore::Write(Batch& batch, bool sync) { return WriteImpl(batch, sync, false); }

Status KvStore::WriteImpl(Batch& batch, bool sync, bool no_wal) {
  if (!impl_->db) return Status::Unavailable("store is closed");
  DELTAMAP_RETURN_IF_ERROR(impl_->Resume());
  rocksdb::WriteBatch wb;
  for (auto& [op, cf, a, b] : batch.impl_->ops) {
    auto* h = impl_->cf(static_cast<Cf>(cf));
    rocksdb::Status s;
    if (op == 'P')
      s = wb.Put(h, a, b);
    else if (op == 'D')
      s = wb.Delete(h, a);
    else
      s = wb.DeleteRange(h, a, b);
    if (!s.ok()) return FromRocks(s, "building write batch");
  }
  rocksdb::WriteOptions wo;
  wo.sync = sync;
  wo.disableWAL = no_wal;
  const rocksdb::Status s = impl_->db->Write(wo, &wb);
  return s.ok() ? Status::Ok() : impl_->Failed(s, "write");
}

Result<std::optional<std::string>> KvStore::Get(Cf cf, std::string_view key) const {
  std::string v;
  DELTAMAP_ASSIGN_OR_RETURN(bool found, GetInto(cf, key, &v));
  if (!found) return std::optional<std::string>();
  return std::optional<std::string>(std::move(v));
}

Result<bool> KvStore::GetInto(Cf cf, std::string_view key, std::string* value) const {
  if (!impl_->db) return Status::Unavailable("store is closed");
  rocksdb::ReadOptions ro;
  // Large staged chunks carry their own 64-bit hash, checked by the caller;
  // RocksDB's per-block checksums stay on for everything else.
  ro.verify_checksums = cf != Cf::kStaging;
  ro.fill_cache = cf != Cf::kStaging;
  rocksdb::Status s = impl_->db->Get(ro, impl_->cf(cf), rocksdb::Slice(key.data(), key.size()), value);
  if (s.IsNotFound()) return false;
  if (!s.ok()) return FromRocks(s, "get");
  return true;
}

Status KvStore::Scan(Cf cf, std::string_view begin, std::string_view end,
                     const std::function<bool(std::string_view, std::string_view)>& fn) const {
  if (!impl_->db) return Status::Unavailable("store is closed");
  rocksdb::ReadOptions ro;
  ro.verify_checksums = true;
  // Bulk scans (loading a map's vectors) would only evict useful blocks.
  ro.fill_cache = cf == Cf::kMeta || cf == Cf::kBlobs;
  rocksdb::Slice upper(end.data(), end.size());
  if (!end.empty()) ro.iterate_upper_bound = &upper;
  std::unique_ptr<rocksdb::Iterator> it(impl_->db->NewIterator(ro, impl_->cf(cf)));
  for (it->Seek(rocksdb::Slice(begin.data(), begin.size())); it->Valid(); it->Next()) {
    const rocksdb::Slice k = it->key(), v = it->value();
    if (!fn(std::string_view(k.data(), k.size()), std::string_view(v.data(), v.size()))) break;
  }
  const rocksdb::Status s = it->status();
  it.reset();  // iterators must die before the DB (docs/architecture.md, "Library traps")
  return FromRocks(s, "scan");
}

Status KvStore::Checkpoint(const std::string& dir) {
  if (!impl_->db) return Status::Unavailable("store is closed");
  rocksdb::Checkpoint* cp = nullptr;
  rocksdb::Status s = rocksdb::Checkpoint::Create(impl_->db, &cp);
  if (!s.ok()) return FromRocks(s, "checkpoint");
  std::unique_ptr<rocksdb::Checkpoint> owned(cp);
  return FromRocks(owned->CreateCheckpoint(dir), "checkpoint into '" + dir + "'");
}

namespace {

// The BackupEngine of `backup_dir` (created if missing), its meta files fsynced.
Result<std::unique_ptr<rocksdb::BackupEngine>> OpenBackupEngine(const std::string& backup_dir, rocksdb::Env* env) {
  rocksdb::BackupEngineOptions bo(backup_dir);
  bo.sync = true;
  rocksdb::BackupEngine* raw = nullptr;
  const rocksdb::IOStatus s = rocksdb::BackupEngine::Open(bo, env, &raw);
  if (!s.ok()) return FromRocks(s, "open backup directory '" + backup_dir + "'");
  return std::unique_ptr<rocksdb::BackupEngine>(raw);
}

Result<BackupInfo> LastBackup(rocksdb::BackupEngine& be, const std::string& dir) {
  std::vector<rocksdb::BackupInfo> all;
  be.GetBackupInfo(&all);
  if (all.empty()) return Status::Internal("backup in '" + dir + "' left no backup behind");
  const rocksdb::BackupInfo& b = all.back();
  return BackupInfo{b.backup_id, b.timestamp, b.size, b.number_files};
}

}  // namespace

Result<BackupInfo> KvStore::Backup(const std::string& backup_dir) {
  if (!impl_->db) return Status::Unavailable("store is closed");
  DELTAMAP_ASSIGN_OR_RETURN(auto be, OpenBackupEngine(backup_dir, impl_->db->GetEnv()));
  rocksdb::CreateBackupOptions co;
  co.flush_before_backup = true;  // the WAL is not copied; nothing acknowledged is left out
  if (auto s = be->CreateNewBackup(co, impl_->db); !s.ok()) return FromRocks(s, "backup into '" + backup_dir + "'");
  return LastBackup(*be, backup_dir);
}

Status KvStore::KeepBackups(const std::string& backup_dir, const std::set<uint32_t>& keep) {
  DELTAMAP_ASSIGN_OR_RETURN(auto be, OpenBackupEngine(backup_dir, rocksdb::Env::Default()));
  std::vector<rocksdb::BackupInfo> all;
  be->GetBackupInfo(&all);
  for (const auto& b : all) {
    if (keep.count(b.backup_id)) continue;
    if (auto s = be->DeleteBackup(b.backup_id); !s.ok())
      return FromRocks(s, "delete backup " + std::to_string(b.backup_id) + " in '" + backup_dir + "'");
  }
  return FromRocks(be->GarbageCollect(), "collect unneeded files in '" + backup_dir + "'");
}

Status KvStore::RestoreBackup(const std::string& backup_dir, uint32_t id, const std::string& db_dir) {
  rocksdb::BackupEngineOptions bo(backup_dir);
  rocksdb::BackupEngineReadOnly* raw = nullptr;
  rocksdb::IOStatus s = rocksdb::BackupEngineReadOnly::Open(bo, rocksdb::Env::Default(), &raw);
  if (!s.ok()) return FromRocks(s, "open backup directory '" + backup_dir + "'");
  std::unique_ptr<rocksdb::BackupEngineReadOnly> be(raw);
  rocksdb::RestoreOptions ro;
  s = be->RestoreDBFromBackup(ro, id, db_dir, db_dir);
  return FromRocks(s, "restore backup " + std::to_string(id) + " of '" + backup_dir + "' into '" + db_dir + "'");
}

Status KvStore::Flush() {
  if (!impl_->db) return Status::Unavailable("store is closed");
  DELTAMAP_RETURN_IF_ERROR(impl_->Resume());
  rocksdb::FlushOptions fo;
  std::vector<rocksdb::ColumnFamilyHandle*> hs(impl_->handles.begin(), impl_->handles.end());
  if (rocksdb::Status s = impl_->db->Flush(fo, hs); !s.ok()) return impl_->Failed(s, "flush");
  if (rocksdb::Status s = impl_->db->FlushWAL(true); !s.ok()) return impl_->Failed(s, "flush WAL");
  return Status::Ok();
}

std::string KvStore::storage_error() const {
  std::lock_guard<std::mutex> l(impl_->error_mu);
  return impl_->error;
}

Status KvStore::Close() {
  std::lock_guard<std::mutex> lock(impl_->close_mu);
  if (!impl_->db) return Status::Ok();
  (void)impl_->db->FlushWAL(true);
  for (auto* h : impl_->handles) (void)impl_->db->DestroyColumnFamilyHandle(h);
  impl_->handles.clear();
  const rocksdb::Status s = impl_->db->Close();
  delete impl_->db;
  impl_->db = nullptr;
  return FromRocks(s, "close");
}

}  // namespace deltamap::storage
