// Finding 6: a full disk made the store read-only until a restart, and the
// DELETE that would free space failed too. Here RocksDB runs on a file
// system whose disk holds a fixed number of bytes (appends beyond it fail
// with NoSpace, as ENOSPC does), shared by every database of the store.
#include <gtest/gtest.h>
#include <rocksdb/env.h>
#include <rocksdb/file_system.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <thread>

#include "deltamap/api/map_store.h"
#include "deltamap/index/nn_index.h"
#include "store_test_util.h"

namespace deltamap::api {
namespace {

using testing::Pair;
using testing::SmallConfig;
using testing::TempDir;
using testing::Upload;

uint64_t DirBytes(const std::string& root) {
  uint64_t n = 0;
  std::error_code ec;
  for (const auto& f : std::filesystem::recursive_directory_iterator(root, ec)) {
    if (f.is_regular_file(ec)) n += f.file_size(ec);
  }
  return n;
}

// A disk of `limit` bytes under `root` (0 = unlimited).
class SmallDisk : public rocksdb::FileSystemWrapper {
 public:
  explicit SmallDisk(std::string root) : FileSystemWrapper(rocksdb::FileSystem::Default()), root_(std::move(root)) {}
  const char* Name() const override { return "SmallDisk"; }
  void set_limit(uint64_t bytes) { limit_ = bytes; }
  bool Fits(size_t more) const { return limit_ == 0 || DirBytes(root_) + more <= limit_; }

  rocksdb::IOStatus NewWritableFile(const std::string& f, const rocksdb::FileOptions& o,
                                    std::unique_ptr<rocksdb::FSWritableFile>* r, rocksdb::IODebugContext* d) override {
    rocksdb::IOStatus s = target()->NewWritableFile(f, o, r, d);
    if (s.ok()) *r = std::make_unique<File>(std::move(*r), this);
    return s;
  }

 private:
  class File : public rocksdb::FSWritableFileOwnerWrapper {
   public:
    File(std::unique_ptr<rocksdb::FSWritableFile>&& t, const SmallDisk* disk)
        : FSWritableFileOwnerWrapper(std::move(t)), disk_(disk) {}
    rocksdb::IOStatus Append(const rocksdb::Slice& data, const rocksdb::IOOptions& o,
                             rocksdb::IODebugContext* d) override {
      if (!disk_->Fits(data.size())) return rocksdb::IOStatus::NoSpace("No space left on device");
      return FSWritableFileOwnerWrapper::Append(data, o, d);
    }
    rocksdb::IOStatus Append(const rocksdb::Slice& data, const rocksdb::IOOptions& o,
                             const rocksdb::DataVerificationInfo& v, rocksdb::IODebugContext* d) override {
      if (!disk_->Fits(data.size())) return rocksdb::IOStatus::NoSpace("No space left on device");
      return FSWritableFileOwnerWrapper::Append(data, o, v, d);
    }

   private:
    const SmallDisk* disk_;
  };
  std::string root_;
  std::atomic<uint64_t> limit_{0};
};

TEST(DiskFullTest, WritesAnswerInsufficientStorageReadsGoOnAndADeleteResumesThem) {
  TempDir d;
  auto disk = std::make_shared<SmallDisk>(d.path());
  const std::unique_ptr<rocksdb::Env> env = rocksdb::NewCompositeEnv(disk);
  storage::Engine::Options eo;
  eo.env = env.get();
  MapStoreOptions o;
  o.path = d.path();
  o.engine = storage::Engine::Create(eo);
  const auto pair = Pair(20000, 32, 21);
  uint64_t acked = 0;
  {
    auto s = std::move(MapStore::Open(o)).value();
    ASSERT_OK(s->CreateMap("keep", SmallConfig(32), nullptr));
    ASSERT_OK(s->CreateMap("big", SmallConfig(32), nullptr));
    ASSERT_OK(Upload(*s, "keep", "ref", index::Matrix::FromView(pair.reference.view().Slice(0, 400)), 100));
    ASSERT_OK(Upload(*s, "big", "ref", pair.reference, 4096));
    ASSERT_OK(Upload(*s, "big", "more", pair.query, 4096, /*commit=*/false));
    const uint64_t used = DirBytes(d.path());
    disk->set_limit(used + (64 << 10));

    // Fill the disk: a chunk is refused with 507's code and a clear message.
    Status refused;
    for (uint64_t off = 0; off < 20000 && refused.ok(); off += 100) {
      auto r = s->PutChunk("keep", "new", off, pair.query.view().Slice(off, 100));
      if (r.ok()) acked = off + 100;
      refused = r.status();
    }
    ASSERT_EQ(refused.code(), StatusCode::kInsufficientStorage) << refused.ToString();
    EXPECT_NE(refused.message().find("disk full"), std::string::npos) << refused.message();
    EXPECT_NE(s->GetStatus("keep")->storage_error.find("disk full"), std::string::npos);
    EXPECT_GE(s->storage_errors(), 1u);
    // Still refused while the disk is full (the store does not pretend).
    EXPECT_EQ(s->PutChunk("keep", "new", acked, pair.query.view().Slice(acked, 100)).status().code(),
              StatusCode::kInsufficientStorage);

    // Reads go on.
    auto snap = s->Snapshot("keep");
    ASSERT_TRUE(snap);
    index::Neighbors nn;
    ASSERT_OK(snap->index->Search(snap->index->vectors().Slice(0, 3), 1, &nn));
    EXPECT_EQ(nn.id(2, 0), 2);

    // Deleting the big map works on the full disk and gives its space back.
    ASSERT_OK(s->DeleteMap("big"));
    EXPECT_LT(DirBytes(d.path()) + (1 << 20), used) << "the deletion freed less than 1 MiB";

    // Writes resume by themselves, no restart (RocksDB's recovery polls for
    // free space every few seconds; until then a write is still 507).
    Status resumed;
    const auto t0 = std::chrono::steady_clock::now();
    do {
      resumed = s->PutChunk("keep", "new", acked, pair.query.view().Slice(acked, 100)).status();
      if (!resumed.ok()) {
        EXPECT_EQ(resumed.code(), StatusCode::kInsufficientStorage) << resumed.ToString();
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
    } while (!resumed.ok() && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(60));
    ASSERT_OK(resumed);
    std::printf("writes resumed %.1f s after the deletion\n",
                std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    acked += 100;
    EXPECT_EQ(s->GetStatus("keep")->storage_error, "");
    EXPECT_EQ(s->storage_errors(), 0u);
  }
  // Nothing acknowledged was lost, and the deletion held.
  disk->set_limit(0);
  auto s = std::move(MapStore::Open(o)).value();
  EXPECT_EQ(s->GetStatus("big").status().code(), StatusCode::kNotFound);
  auto keep = s->GetStatus("keep");
  ASSERT_OK(keep.status());
  ASSERT_EQ(keep->staging.size(), 1u);
  EXPECT_EQ(keep->staging[0].second, acked);
  EXPECT_EQ(s->Snapshot("keep")->traverses.size(), 1u);
}

}  // namespace
}  // namespace deltamap::api
