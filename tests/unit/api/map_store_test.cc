#include "deltamap/api/map_store.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>

#include "deltamap/storage/keys.h"
#include "deltamap/storage/kv_store.h"
#include "store_test_util.h"

namespace deltamap::api {
namespace {

using testing::OpenStore;
using testing::Pair;
using testing::SmallConfig;
using testing::TempDir;
using testing::Upload;

TEST(MapStoreTest, CreateIsIdempotentAndConflictsAreRejected) {
  TempDir d;
  auto s = OpenStore(d.path());
  bool created = false;
  ASSERT_OK(s->CreateMap("nordland", SmallConfig(32), &created));
  EXPECT_TRUE(created);
  ASSERT_OK(s->CreateMap("nordland", SmallConfig(32), &created));
  EXPECT_FALSE(created);
  EXPECT_EQ(s->CreateMap("nordland", SmallConfig(64), &created).code(), StatusCode::kAlreadyExists);
  EXPECT_EQ(s->CreateMap("bad name!", SmallConfig(32), &created).code(), StatusCode::kInvalidArgument);
  MapConfig odd = SmallConfig(32);
  odd.delta_length = 5;
  EXPECT_EQ(s->CreateMap("odd", odd, &created).code(), StatusCode::kInvalidArgument);
  auto st = s->GetStatus("nordland");
  ASSERT_OK(st.status());
  EXPECT_EQ(st->state, MapState::kEmpty);
  EXPECT_EQ(s->GetStatus("nope").status().code(), StatusCode::kNotFound);
}

TEST(MapStoreTest, ChunkedCommitEqualsOfflinePipeline) {
  TempDir d;
  auto s = OpenStore(d.path());
  const auto p = Pair(700, 32, 1);
  ASSERT_OK(s->CreateMap("m", SmallConfig(32), nullptr));
  // Uneven chunks: the delta window must be carried across boundaries.
  const size_t sizes[] = {3, 100, 1, 250, 7};
  size_t off = 0, i = 0;
  while (off < p.reference.rows()) {
    const size_t n = std::min(sizes[i++ % 5], p.reference.rows() - off);
    auto r = s->PutChunk("m", "ref", off, p.reference.view().Slice(off, n));
    ASSERT_OK(r.status());
    EXPECT_FALSE(r->duplicate);
    EXPECT_EQ(r->contiguous, off + n);
    off += n;
  }
  EXPECT_EQ(s->GetStatus("m")->state, MapState::kIngesting);
  std::vector<std::string> phases;
  auto st = s->Commit("m", "ref", [&](const std::string& ph, double) {
    if (phases.empty() || phases.back() != ph) phases.push_back(ph);
  });
  ASSERT_OK(st.status());
  EXPECT_EQ(st->state, MapState::kReady);
  EXPECT_EQ(phases, (std::vector<std::string>{"pca", "project", "index", "commit", "done"}));
  auto snap = s->Snapshot("m");
  ASSERT_TRUE(snap);
  EXPECT_EQ(snap->generation, 1u);
  EXPECT_EQ(snap->stored_dim, 16u);
  ASSERT_EQ(snap->rows(), 700u - 8 + 1);
  EXPECT_EQ(snap->traverses[0].first_centre, 4);
  // Offline: batch deltas, the map's PCA, normalise.
  index::DescriptorOptions dopt;
  dopt.length = 8;
  auto deltas = index::ComputeDescriptors(p.reference.view(), dopt);
  ASSERT_OK(deltas.status());
  index::Matrix want;
  ASSERT_OK(snap->pca->Project(deltas->vectors.view(), &want));
  index::NormalizeRows(&want);
  double worst = 0;
  for (size_t r = 0; r < want.rows(); ++r)
    for (size_t c = 0; c < 16; ++c)
      worst = std::max(worst, std::fabs(double(want.at(r, c)) - snap->index->vectors().at(r, c)));
  EXPECT_LT(worst, 1e-4);
  EXPECT_GT(st->explained_variance, 0.0);
}

TEST(MapStoreTest, ChunkRetriesConflictsAndGaps) {
  TempDir d;
  auto s = OpenStore(d.path());
  const auto p = Pair(300, 16, 2);
  ASSERT_OK(s->CreateMap("m", SmallConfig(16), nullptr));
  const auto c0 = p.reference.view().Slice(0, 100);
  ASSERT_OK(s->PutChunk("m", "t", 0, c0).status());
  auto again = s->PutChunk("m", "t", 0, c0);
  ASSERT_OK(again.status());
  EXPECT_TRUE(again->duplicate);
  EXPECT_EQ(s->PutChunk("m", "t", 0, p.reference.view().Slice(1, 100)).status().code(),
            StatusCode::kFailedPrecondition);
  EXPECT_EQ(s->PutChunk("m", "t", 50, p.reference.view().Slice(50, 100)).status().code(),
            StatusCode::kFailedPrecondition);
  ASSERT_OK(s->PutChunk("m", "t", 200, p.reference.view().Slice(200, 100)).status());
  auto gap = s->Commit("m", "t");
  ASSERT_FALSE(gap.ok());
  EXPECT_EQ(gap.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(gap.status().message().find("gap at frame 100"), std::string::npos) << gap.status().message();
  index::Matrix wrong(10, 15);
  EXPECT_EQ(s->PutChunk("m", "t", 100, wrong.view()).status().code(), StatusCode::kUnprocessable);
  index::Matrix nan = index::Matrix::FromView(p.reference.view().Slice(100, 100));
  nan.at(3, 2) = std::nanf("");
  auto r = s->PutChunk("m", "t", 100, nan.view());
  EXPECT_EQ(r.status().code(), StatusCode::kUnprocessable);
  EXPECT_NE(r.status().message().find("frame 103"), std::string::npos);
  EXPECT_EQ(s->PutChunk("nope", "t", 0, c0).status().code(), StatusCode::kNotFound);
  ASSERT_OK(s->PutChunk("m", "t", 100, p.reference.view().Slice(100, 100)).status());
  ASSERT_OK(s->Commit("m", "t").status());
  EXPECT_EQ(s->Snapshot("m")->rows(), 300u - 7);
  EXPECT_EQ(s->Commit("m", "t").status().code(), StatusCode::kAlreadyExists);
}

TEST(MapStoreTest, RestartServesTheSameGenerationAndResults) {
  for (IndexChoice choice : {IndexChoice::kExact, IndexChoice::kFlann}) {
    TempDir d;
    const auto p = Pair(3000, 32, 3);
    index::Neighbors before, after;
    index::Matrix q = index::NormalizedCopy(::deltamap::testing::Gaussian(50, 16, 4));
    std::vector<float> vectors_before;
    {
      auto s = OpenStore(d.path());
      ASSERT_OK(s->CreateMap("m", SmallConfig(32, choice), nullptr));
      ASSERT_OK(Upload(*s, "m", "ref", p.reference, 512));
      auto snap = s->Snapshot("m");
      ASSERT_OK(snap->index->Search(q.view(), 5, &before));
      vectors_before.assign(snap->index->vectors().data(), snap->index->vectors().data() + snap->rows() * 16);
    }
    std::vector<std::string> events;
    auto s = OpenStore(d.path(), &events);
    auto snap = s->Snapshot("m");
    ASSERT_TRUE(snap);
    EXPECT_EQ(snap->generation, 1u);
    ASSERT_OK(snap->index->Search(q.view(), 5, &after));
    EXPECT_EQ(before.ids, after.ids);
    EXPECT_EQ(std::vector<float>(snap->index->vectors().data(), snap->index->vectors().data() + snap->rows() * 16),
              vectors_before);
    EXPECT_TRUE(events.empty()) << events[0];  // the index came from its blob, no rebuild
    EXPECT_EQ(snap->index->type(),
              choice == IndexChoice::kFlann ? index::IndexType::kFlannKMeans : index::IndexType::kExact);
  }
}

// CRC-32 (reflected, polynomial 0xEDB88320), bit by bit: an implementation
// independent of the zlib one the store uses.
uint32_t BitwiseCrc32(const unsigned char* p, size_t n) {
  uint32_t c = 0xFFFFFFFFu;
  for (size_t i = 0; i < n; ++i) {
    c ^= p[i];
    for (int b = 0; b < 8; ++b) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
  }
  return ~c;
}

TEST(MapStoreTest, ATraverseKeepsTheCrcOfItsFramesWhateverTheChunking) {
  TempDir d;
  const auto p = Pair(1500, 32, 5);
  const uint32_t want = BitwiseCrc32(reinterpret_cast<const unsigned char*>(p.reference.data()),
                                     p.reference.rows() * p.reference.dim() * sizeof(float));
  {
    auto s = OpenStore(d.path());
    ASSERT_OK(s->CreateMap("a", SmallConfig(32), nullptr));
    ASSERT_OK(s->CreateMap("b", SmallConfig(32), nullptr));
    ASSERT_OK(Upload(*s, "a", "ref", p.reference, 512));
    ASSERT_OK(Upload(*s, "b", "ref", p.reference, 1500));
    ASSERT_OK(Upload(*s, "b", "qry", p.query, 700));
    EXPECT_EQ(s->Snapshot("a")->traverses[0].frames_crc32, std::optional<uint32_t>(want));
    EXPECT_EQ(s->Snapshot("b")->traverses[0].frames_crc32, std::optional<uint32_t>(want));
    EXPECT_NE(s->Snapshot("b")->traverses[1].frames_crc32, std::optional<uint32_t>(want));
  }
  auto s = OpenStore(d.path());  // kept in the record
  auto status = s->GetStatus("a");
  ASSERT_OK(status.status());
  ASSERT_EQ(status->traverses.size(), 1u);
  EXPECT_EQ(status->traverses[0].frames_crc32, std::optional<uint32_t>(want));
}

TEST(MapStoreTest, SeveralTraversesShareThePcaAndNeverMix) {
  TempDir d;
  auto s = OpenStore(d.path());
  const auto p = Pair(600, 32, 5);
  ASSERT_OK(s->CreateMap("m", SmallConfig(32), nullptr));
  ASSERT_OK(Upload(*s, "m", "summer", p.reference, 200));
  const auto pca1 = s->Snapshot("m")->pca;
  ASSERT_OK(Upload(*s, "m", "winter", p.query, 150));
  auto snap = s->Snapshot("m");
  EXPECT_EQ(snap->pca, pca1);  // the same model, not refitted
  ASSERT_EQ(snap->traverses.size(), 2u);
  EXPECT_EQ(snap->segment_starts, (std::vector<int64_t>{0, 593}));
  EXPECT_EQ(snap->rows(), 593u + p.query.rows() - 7);
  auto loc = snap->Locate(593);
  EXPECT_EQ(loc.first, 1u);
  EXPECT_EQ(loc.second, 4);
  EXPECT_EQ(snap->generation, 2u);
  ASSERT_OK(s->DeleteTraverse("m", "summer"));
  snap = s->Snapshot("m");
  EXPECT_EQ(snap->traverses.size(), 1u);
  EXPECT_EQ(snap->traverses[0].name, "winter");
  EXPECT_EQ(snap->generation, 3u);
  s.reset();
  s = OpenStore(d.path());
  snap = s->Snapshot("m");
  ASSERT_TRUE(snap);
  EXPECT_EQ(snap->traverses.size(), 1u);
  EXPECT_EQ(snap->rows(), p.query.rows() - 7);
  ASSERT_OK(s->DeleteMap("m"));
  EXPECT_FALSE(s->Snapshot("m"));
  s.reset();
  s = OpenStore(d.path());
  EXPECT_EQ(s->GetStatus("m").status().code(), StatusCode::kNotFound);
  EXPECT_TRUE(s->List().empty());
}

TEST(MapStoreTest, PositionsAndFrameIdsPersist) {
  TempDir d;
  const auto p = Pair(300, 16, 6);
  {
    auto s = OpenStore(d.path());
    ASSERT_OK(s->CreateMap("m", SmallConfig(16), nullptr));
    ASSERT_OK(Upload(*s, "m", "ref", p.reference, 100));
    EXPECT_EQ(s->PutPositions("m", "ref", {1, 2, 3}).code(), StatusCode::kUnprocessable);
    ASSERT_OK(s->PutPositions("m", "ref", p.reference_xy));
    std::vector<double> ids(p.reference.rows());
    for (size_t i = 0; i < ids.size(); ++i) ids[i] = 1.7e9 + 0.1 * static_cast<double>(i);  // timestamps
    EXPECT_EQ(s->PutFrameIds("m", "ref", std::vector<double>(5)).code(), StatusCode::kUnprocessable);
    EXPECT_EQ(s->PutFrameIds("m", "nope", ids).code(), StatusCode::kNotFound);
    ASSERT_OK(s->PutFrameIds("m", "ref", ids));
  }
  auto s = OpenStore(d.path());
  auto snap = s->Snapshot("m");
  ASSERT_TRUE(snap);
  EXPECT_EQ(snap->positions[0], p.reference_xy);
  EXPECT_TRUE(snap->traverses[0].has_positions);
  ASSERT_EQ(snap->frame_ids[0].size(), p.reference.rows());
  EXPECT_DOUBLE_EQ(snap->frame_ids[0][10], 1.7e9 + 1.0);
  EXPECT_EQ(snap->generation, 3u);  // commit, positions, frame ids
}

TEST(MapStoreTest, BackupRestores) {
  TempDir d;
  const auto p = Pair(400, 16, 7);
  auto s = OpenStore(d.path());
  ASSERT_OK(s->CreateMap("m", SmallConfig(16), nullptr));
  ASSERT_OK(Upload(*s, "m", "ref", p.reference, 100));
  ASSERT_OK(s->Backup(d.path("backup")));
  ASSERT_OK(s->DeleteMap("m"));  // the live store changes; the backup must not
  s.reset();
  auto b = OpenStore(d.path("backup"));
  auto snap = b->Snapshot("m");
  ASSERT_TRUE(snap);
  EXPECT_EQ(snap->rows(), 393u);
}

// Damages an index blob between two opens.
void TamperBlob(const std::string& path, uint32_t map_id, const std::function<void(std::string*)>& f) {
  storage::StoreOptions so;
  so.path = path;
  auto kv = storage::KvStore::Open(so);
  ASSERT_OK(kv.status());
  auto blob = (*kv)->Get(storage::Cf::kBlobs, storage::keys::Blob(map_id, storage::BlobKind::kIndex));
  ASSERT_OK(blob.status());
  ASSERT_TRUE(blob->has_value());
  std::string v = **blob;
  f(&v);
  storage::KvStore::Batch b;
  b.Put(storage::Cf::kBlobs, storage::keys::Blob(map_id, storage::BlobKind::kIndex), v);
  ASSERT_OK((*kv)->Write(b, true));
}

TEST(MapStoreTest, DamagedIndexBlobIsRebuiltNotFatal) {
  const std::vector<std::function<void(std::string*)>> damage = {
      [](std::string* v) { v->resize(v->size() / 2); },
      [](std::string* v) { (*v)[v->size() * 2 / 3] ^= 0x20; },
      [](std::string* v) { (*v)[10] ^= 0x01; },
      [](std::string* v) { v->clear(); },
  };
  for (size_t i = 0; i < damage.size(); ++i) {
    TempDir d;
    const auto p = Pair(20000, 16, 8);
    index::Neighbors before, after;
    index::Matrix q = index::NormalizedCopy(::deltamap::testing::Gaussian(20, 16, 9));
    uint32_t id;
    {
      auto s = OpenStore(d.path());
      ASSERT_OK(s->CreateMap("m", SmallConfig(16, IndexChoice::kFlann), nullptr));
      ASSERT_OK(s->CreateMap("other", SmallConfig(16), nullptr));
      ASSERT_OK(Upload(*s, "m", "ref", p.reference, 4096));
      id = s->Snapshot("m")->id;
    }
    TamperBlob(testing::MapDbPath(d.path(), id), id, damage[i]);  // > 64 KiB blobs: FLANN itself would abort on these
    std::vector<std::string> events;
    auto s = OpenStore(d.path(), &events);
    auto snap = s->Snapshot("m");
    ASSERT_TRUE(snap) << "damage " << i;
    ASSERT_EQ(events.size(), 1u);
    EXPECT_EQ(events[0].rfind("index_rebuilt m", 0), 0u) << events[0];
    ASSERT_OK(snap->index->Search(q.view(), 1, &after));
    EXPECT_EQ(s->GetStatus("m")->state, MapState::kReady);
    s.reset();
    events.clear();
    s = OpenStore(d.path(), &events);  // the rebuilt blob was stored
    EXPECT_TRUE(events.empty()) << "damage " << i << ": " << events[0];
  }
}

TEST(MapStoreTest, CorruptVectorRecordFailsOnlyThatMap) {
  TempDir d;
  const auto p = Pair(400, 16, 10);
  uint32_t bad_id = 0;
  {
    auto s = OpenStore(d.path());
    ASSERT_OK(s->CreateMap("bad", SmallConfig(16), nullptr));
    ASSERT_OK(s->CreateMap("good", SmallConfig(16), nullptr));
    ASSERT_OK(Upload(*s, "bad", "ref", p.reference, 100));
    ASSERT_OK(Upload(*s, "good", "ref", p.reference, 100));
    bad_id = s->Snapshot("bad")->id;
  }
  {
    storage::StoreOptions so;
    so.path = testing::MapDbPath(d.path(), bad_id);
    auto kv = storage::KvStore::Open(so);
    ASSERT_OK(kv.status());
    storage::KvStore::Batch b;
    b.Put(storage::Cf::kVectors, storage::keys::Vector(bad_id, 0, 17), "short");
    ASSERT_OK((*kv)->Write(b, true));
  }
  std::vector<std::string> events;
  auto s = OpenStore(d.path(), &events);
  auto bad = s->GetStatus("bad");
  ASSERT_OK(bad.status());
  EXPECT_EQ(bad->state, MapState::kFailed);
  EXPECT_NE(bad->message.find("vector record 17"), std::string::npos) << bad->message;
  EXPECT_FALSE(s->Snapshot("bad"));
  EXPECT_EQ(s->PutChunk("bad", "x", 0, p.reference.view().Slice(0, 10)).status().code(),
            StatusCode::kFailedPrecondition);
  auto good = s->Snapshot("good");
  ASSERT_TRUE(good);
  index::Neighbors nn;
  ASSERT_OK(good->index->Search(good->index->vectors().Slice(0, 5), 1, &nn));
  EXPECT_EQ(nn.id(3, 0), 3);
  // The failed map can be deleted and recreated.
  ASSERT_OK(s->DeleteMap("bad"));
  ASSERT_OK(s->CreateMap("bad", SmallConfig(16), nullptr));
}

// Finding 7: one truncated or missing data file stopped start-up for every
// map (one database held them all). Each map now has its own database: the
// damaged one is failed with the reason, the others serve, and it can be
// deleted and created again.
TEST(MapStoreTest, AMissingOrTruncatedFileFailsOnlyThatMap) {
  namespace fs = std::filesystem;
  const auto p = Pair(400, 16, 12);
  const std::vector<std::pair<std::string, std::function<void(const fs::path&)>>> damage = {
      {"missing table file",
       [](const fs::path& dir) {
         for (const auto& f : fs::directory_iterator(dir))
           if (f.path().extension() == ".sst") fs::remove(f.path());
       }},
      {"truncated MANIFEST",
       [](const fs::path& dir) {
         for (const auto& f : fs::directory_iterator(dir))
           if (f.path().filename().string().rfind("MANIFEST-", 0) == 0) fs::resize_file(f.path(), 20);
       }},
      {"missing directory", [](const fs::path& dir) { fs::remove_all(dir); }},
  };
  for (const auto& [what, harm] : damage) {
    TempDir d;
    uint32_t bad_id = 0;
    {
      auto s = OpenStore(d.path());
      ASSERT_OK(s->CreateMap("bad", SmallConfig(16), nullptr));
      ASSERT_OK(s->CreateMap("good", SmallConfig(16), nullptr));
      ASSERT_OK(Upload(*s, "bad", "ref", p.reference, 100));
      ASSERT_OK(Upload(*s, "good", "ref", p.reference, 100));
      bad_id = s->Snapshot("bad")->id;
    }
    harm(testing::MapDbPath(d.path(), bad_id));
    std::vector<std::string> events;
    auto s = OpenStore(d.path(), &events);
    ASSERT_TRUE(s) << what;
    auto bad = s->GetStatus("bad");
    ASSERT_OK(bad.status());
    EXPECT_EQ(bad->state, MapState::kFailed) << what;
    EXPECT_FALSE(bad->message.empty()) << what;
    ASSERT_FALSE(events.empty()) << what;
    EXPECT_EQ(events[0].rfind("map_failed bad", 0), 0u) << what << ": " << events[0];
    auto good = s->Snapshot("good");
    ASSERT_TRUE(good) << what;
    EXPECT_EQ(s->GetStatus("good")->state, MapState::kReady) << what;
    ASSERT_OK(s->DeleteMap("bad"));
    ASSERT_OK(s->CreateMap("bad", SmallConfig(16), nullptr));
    ASSERT_OK(Upload(*s, "bad", "ref", p.reference, 100));
    EXPECT_TRUE(s->Snapshot("bad")) << what;
  }
}

// An interrupted create (database written, catalog entry not) and an
// interrupted delete (directory renamed, entry still there) are finished at
// the next open.
TEST(MapStoreTest, InterruptedCreatesAndDeletesAreCleanedUpAtOpen) {
  namespace fs = std::filesystem;
  TempDir d;
  uint32_t gone_id = 0;
  {
    auto s = OpenStore(d.path());
    ASSERT_OK(s->CreateMap("keep", SmallConfig(16), nullptr));
    ASSERT_OK(s->CreateMap("going", SmallConfig(16), nullptr));
    gone_id = s->Snapshot("going") ? s->Snapshot("going")->id : *s->MapId("going");
  }
  const std::string going = testing::MapDbPath(d.path(), gone_id);
  fs::rename(going, going + ".gone");
  fs::create_directories(testing::MapDbPath(d.path(), 77));  // a create that never reached the catalog
  std::vector<std::string> events;
  auto s = OpenStore(d.path(), &events);
  EXPECT_EQ(s->GetStatus("going").status().code(), StatusCode::kNotFound);
  EXPECT_OK(s->GetStatus("keep").status());
  EXPECT_FALSE(fs::exists(going + ".gone"));
  EXPECT_FALSE(fs::exists(testing::MapDbPath(d.path(), 77)));
  EXPECT_EQ(events.size(), 2u);
  bool created = false;
  ASSERT_OK(s->CreateMap("new", SmallConfig(16), &created));
  EXPECT_GT(*s->MapId("new"), 77u);  // an id that had a directory is never reused
}

TEST(MapStoreTest, SecondProcessGetsALockErrorNotAHang) {
  TempDir d;
  { auto s = OpenStore(d.path()); }
  int to_child[2], to_parent[2];
  ASSERT_EQ(pipe(to_child), 0);
  ASSERT_EQ(pipe(to_parent), 0);
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    MapStoreOptions o;
    o.path = d.path();
    auto s = MapStore::Open(o);
    char c = s.ok() ? 'k' : 'e';
    (void)!write(to_parent[1], &c, 1);
    (void)!read(to_child[0], &c, 1);  // hold the store until told
    _exit(0);
  }
  char c = 0;
  ASSERT_EQ(read(to_parent[0], &c, 1), 1);
  ASSERT_EQ(c, 'k');
  MapStoreOptions o;
  o.path = d.path();
  const auto t0 = std::chrono::steady_clock::now();
  auto second = MapStore::Open(o);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  (void)!write(to_child[1], "x", 1);
  int status = 0;
  waitpid(pid, &status, 0);
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.status().code(), StatusCode::kUnavailable);
  EXPECT_NE(second.status().message().find("lock"), std::string::npos) << second.status().message();
  EXPECT_LT(secs, 5.0);
}

}  // namespace
}  // namespace deltamap::api

namespace deltamap::api {
namespace {

// Finding 10: staging had no quota.
TEST(MapStoreTest, StagingQuotaRefusesChunksBeyondItAndFreesOnCommitAndDelete) {
  TempDir d;
  const auto p = testing::Pair(400, 16, 21);
  const uint64_t chunk_bytes = 100 * 16 * sizeof(float);
  auto open = [&] {
    MapStoreOptions o;
    o.path = d.path();
    o.max_staging_bytes = 3 * chunk_bytes;
    return std::move(MapStore::Open(o)).value();
  };
  {
    auto s = open();
    ASSERT_OK(s->CreateMap("m", testing::SmallConfig(16), nullptr));
    for (uint64_t off = 0; off < 300; off += 100)
      ASSERT_OK(s->PutChunk("m", "a", off, p.reference.view().Slice(off, 100)).status());
    EXPECT_EQ(s->staged_bytes(), 3 * chunk_bytes);
    auto over = s->PutChunk("m", "b", 0, p.reference.view().Slice(0, 100));
    ASSERT_FALSE(over.ok());
    EXPECT_EQ(over.status().code(), StatusCode::kInsufficientStorage);
    EXPECT_NE(over.status().message().find("staging is full"), std::string::npos) << over.status().message();
    // The same chunk again is a retry, not new bytes.
    auto again = s->PutChunk("m", "a", 100, p.reference.view().Slice(100, 100));
    ASSERT_OK(again.status());
    EXPECT_TRUE(again->duplicate);
  }
  {
    auto s = open();  // the count survives a restart
    EXPECT_EQ(s->staged_bytes(), 3 * chunk_bytes);
    EXPECT_FALSE(s->PutChunk("m", "b", 0, p.reference.view().Slice(0, 100)).ok());
    ASSERT_OK(s->Commit("m", "a").status());
    EXPECT_EQ(s->staged_bytes(), 0u);
    ASSERT_OK(s->PutChunk("m", "b", 0, p.reference.view().Slice(0, 100)).status());
    ASSERT_OK(s->DeleteTraverse("m", "b"));
    EXPECT_EQ(s->staged_bytes(), 0u);
    ASSERT_OK(s->PutChunk("m", "c", 0, p.reference.view().Slice(0, 100)).status());
    ASSERT_OK(s->DeleteMap("m"));
    EXPECT_EQ(s->staged_bytes(), 0u);
  }
}

// A deleted map's database leaves nothing in the shared block cache: before,
// each create/commit/delete left its tables' blocks resident (the soak's RSS
// grew a few hundred bytes per cycle until the 64 MiB cache would be full).
TEST(MapStoreTest, DeletedMapsLeaveNothingInTheSharedCache) {
  TempDir d;
  MapStoreOptions o;
  o.path = d.path();
  o.engine = storage::Engine::Create();
  auto s = std::move(MapStore::Open(o)).value();
  const auto p = testing::Pair(300, 16, 5);
  size_t after_first = 0;
  for (int cycle = 0; cycle < 25; ++cycle) {
    ASSERT_OK(s->CreateMap("churn", testing::SmallConfig(16), nullptr));
    ASSERT_OK(Upload(*s, "churn", "t", p.reference, 100));
    ASSERT_OK(s->GetStatus("churn").status());
    ASSERT_OK(s->DeleteMap("churn"));
    if (cycle == 0) after_first = o.engine->cache_usage();
  }
  EXPECT_LE(o.engine->cache_usage(), after_first);
}

}  // namespace
}  // namespace deltamap::api
