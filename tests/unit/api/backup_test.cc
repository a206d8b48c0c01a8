// Backups of a live store and followers: incremental BackupEngine backups,
// restores that load (never rebuild) indexes, retention, the directory lock,
// a follower's swap without dropping sessions, its restart, and the REST
// surface (read-only follower, /readyz, /v1/admin/backups).
#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <mutex>
#include <set>

#include "deltamap/api/backups.h"
#include "deltamap/api/follower.h"
#include "rest_test_util.h"

namespace deltamap::api {
namespace {

namespace fs = std::filesystem;
using testing::Body;
using testing::Pair;
using testing::Req;
using testing::SmallConfig;
using testing::TempDir;
using testing::Upload;

// Events a store logs, for checking that nothing was rebuilt.
struct EventLog {
  std::mutex mu;
  std::vector<std::string> events;
  std::function<void(const std::string&, const std::string&, const std::string&)> fn() {
    return [this](const std::string& ev, const std::string& map, const std::string&) {
      std::lock_guard<std::mutex> l(mu);
      events.push_back(ev + ":" + map);
    };
  }
  size_t count(const std::string& ev) {
    std::lock_guard<std::mutex> l(mu);
    size_t n = 0;
    for (const auto& e : events) n += e.rfind(ev + ":", 0) == 0;
    return n;
  }
};

std::unique_ptr<MapStore> OpenAt(const std::string& path, EventLog* log = nullptr) {
  MapStoreOptions o;
  o.path = path;
  if (log) o.log = log->fn();
  return std::move(MapStore::Open(o)).value();
}

// Two maps, each with one committed traverse (k-means index: a blob to load).
struct Writer {
  TempDir dir;
  std::unique_ptr<MapStore> store = OpenAt(dir.path("data"));
  index::SyntheticPair a = Pair(700, 32, 5), b = Pair(500, 32, 6);
  Writer() {
    bool created = false;
    EXPECT_OK(store->CreateMap("a", SmallConfig(32, IndexChoice::kFlann), &created));
    EXPECT_OK(store->CreateMap("b", SmallConfig(32), &created));
    EXPECT_OK(Upload(*store, "a", "ref", a.reference, 256));
    EXPECT_OK(Upload(*store, "b", "ref", b.reference, 256));
  }
  BackupManifest Backup(uint32_t keep = 4) {
    auto m = CreateBackup(*store, BackupOptions{dir.path("backups"), keep, "writer-0"});
    EXPECT_OK(m.status());
    return m.ok() ? *m : BackupManifest{};
  }
};

// The ids of the 5 nearest rows to a fixed query, through the map's index.
std::vector<int64_t> FirstNeighbours(const MapStore& s, const std::string& map) {
  auto snap = s.Snapshot(map);
  if (!snap) return {};
  index::Matrix q(1, snap->stored_dim);
  q.data()[0] = 1.0f;
  index::Neighbors nn;
  EXPECT_OK(snap->index->Search(q.view(), 5, &nn));
  return nn.ids;
}

// The table and blob files of every BackupEngine directory under `dir`.
std::set<std::string> SharedFiles(const std::string& dir) {
  std::set<std::string> out;
  for (const auto& f : fs::recursive_directory_iterator(dir)) {
    const std::string p = f.path().string();
    if (f.is_regular_file() && p.find("/shared_checksum/") != std::string::npos) out.insert(p);
  }
  return out;
}

TEST(BackupTest, ABackupRestoresEveryMapAtItsGenerationAndLoadsItsIndexWithoutARebuild) {
  Writer w;
  const BackupManifest m = w.Backup();
  EXPECT_EQ(m.id, 1u);
  EXPECT_EQ(m.node, "writer-0");
  ASSERT_EQ(m.maps.size(), 2u);
  EXPECT_EQ(m.maps[0].name, "a");
  EXPECT_EQ(m.maps[0].generation, 1u);
  EXPECT_EQ(m.maps[0].frames, w.store->GetStatus("a")->frames);
  EXPECT_EQ(m.maps[1].name, "b");
  EXPECT_GT(m.size, 0u);
  EXPECT_GE(m.bytes_added, m.size / 2);

  EventLog log;
  ASSERT_OK(RestoreBackup(w.dir.path("backups"), m, w.dir.path("copy")));
  EXPECT_EQ(RestoreBackup(w.dir.path("backups"), m, w.dir.path("copy")).code(), StatusCode::kAlreadyExists);
  auto copy = OpenAt(w.dir.path("copy"), &log);
  for (const char* map : {"a", "b"}) {
    auto orig = w.store->GetStatus(map), got = copy->GetStatus(map);
    ASSERT_OK(got.status());
    EXPECT_EQ(got->state, MapState::kReady) << map;
    EXPECT_EQ(got->generation, orig->generation) << map;
    EXPECT_EQ(got->frames, orig->frames) << map;
    EXPECT_EQ(got->index_description, orig->index_description) << map;
    EXPECT_EQ(FirstNeighbours(*copy, map), FirstNeighbours(*w.store, map)) << map;
  }
  EXPECT_EQ(log.count("index_rebuilt"), 0u);
  // The copy is a store of its own: it takes writes without touching the writer's.
  bool created = false;
  ASSERT_OK(copy->CreateMap("c", SmallConfig(32), &created));
  EXPECT_FALSE(w.store->GetStatus("c").ok());
}

// Reliability III: a restore that failed half-way left a partial target, so
// a retry was refused as "exists". It now restores beside the target and
// renames at the end.
TEST(BackupTest, AFailedRestoreLeavesNothingBehindAndARetrySucceeds) {
  Writer w;
  const BackupManifest m = w.Backup();
  const std::string map_backup = w.dir.path("backups") + "/maps/" + std::to_string(m.maps[1].id);
  const std::string moved = w.dir.path("moved-away");
  fs::rename(map_backup, moved);  // the second map's backup files are missing: the restore fails after the first
  const std::string target = w.dir.path("copy");
  EXPECT_FALSE(RestoreBackup(w.dir.path("backups"), m, target).ok());
  EXPECT_FALSE(fs::exists(target)) << "a failed restore left its target";
  EXPECT_FALSE(fs::exists(target + kRestoringSuffix));
  fs::rename(moved, map_backup);
  ASSERT_OK(RestoreBackup(w.dir.path("backups"), m, target));
  EXPECT_FALSE(fs::exists(target + kRestoringSuffix));
  EventLog log;
  auto copy = OpenAt(target, &log);
  EXPECT_EQ(copy->GetStatus("b")->state, MapState::kReady);
}

TEST(BackupTest, ABackupCopiesOnlyWhatChangedSinceTheLastOne) {
  Writer w;
  const BackupManifest first = w.Backup();
  const std::set<std::string> tables = SharedFiles(w.dir.path("backups"));
  EXPECT_GE(tables.size(), 2u);
  const BackupManifest same = w.Backup();
  EXPECT_EQ(same.id, 2u);
  EXPECT_EQ(same.size, first.size);
  // Nothing changed: no table or blob file is copied again.
  EXPECT_EQ(SharedFiles(w.dir.path("backups")), tables);
  ASSERT_OK(Upload(*w.store, "b", "second", w.b.query, 256));
  const BackupManifest grown = w.Backup();
  EXPECT_EQ(grown.maps[1].generation, 2u);
  EXPECT_EQ(grown.maps[0].generation, 1u);
  // Only map b's new files are copied.
  const std::string b_dir = "/maps/" + std::to_string(grown.maps[1].id) + "/";
  size_t added = 0;
  for (const auto& f : SharedFiles(w.dir.path("backups"))) {
    if (tables.count(f)) continue;
    ++added;
    EXPECT_NE(f.find(b_dir), std::string::npos) << f;
  }
  EXPECT_GT(added, 0u);
  EXPECT_LT(grown.bytes_added, first.bytes_added);
}

TEST(BackupTest, TheSignatureChangesWhenABackupWouldHoldSomethingElse) {
  Writer w;
  const std::string start = BackupSignature(*w.store);
  EXPECT_EQ(BackupSignature(*w.store), start);  // nothing changed
  ASSERT_OK(Upload(*w.store, "b", "second", w.b.query, 256));
  const std::string committed = BackupSignature(*w.store);
  EXPECT_NE(committed, start);
  // Deleted and created again with the same traverse: the same name,
  // generation and state, but another map (a new id) a backup must hold.
  ASSERT_OK(w.store->DeleteMap("a"));
  bool created = false;
  ASSERT_OK(w.store->CreateMap("a", SmallConfig(32, IndexChoice::kFlann), &created));
  ASSERT_OK(Upload(*w.store, "a", "ref", w.a.reference, 256));
  EXPECT_EQ(w.store->GetStatus("a")->generation, 1u);
  EXPECT_NE(BackupSignature(*w.store), committed);
}

TEST(BackupTest, StagedUploadsAreNotInABackupAndARestoredStoreShowsNoneStaged) {
  Writer w;
  const auto up = Pair(600, 32, 9);
  ASSERT_OK(Upload(*w.store, "a", "upload", up.reference, 200, /*commit=*/false));
  ASSERT_EQ(w.store->GetStatus("a")->staging.size(), 1u);
  const BackupManifest m = w.Backup();
  for (const auto& f : fs::recursive_directory_iterator(w.dir.path("backups")))
    EXPECT_NE(f.path().extension(), ".f32") << f.path();
  EventLog log;
  ASSERT_OK(RestoreBackup(w.dir.path("backups"), m, w.dir.path("copy")));
  {
    auto copy = OpenAt(w.dir.path("copy"), &log);
    EXPECT_TRUE(copy->GetStatus("a")->staging.empty());
    EXPECT_EQ(copy->staged_bytes(), 0u);
    // The upload can start again from frame 0 and commits.
    ASSERT_OK(Upload(*copy, "a", "upload", up.reference, 300));
  }
  EXPECT_EQ(log.count("staging_lost"), 1u);
  EXPECT_TRUE(w.store->GetStatus("a")->staging.size() == 1u);  // the writer's upload is untouched
}

TEST(BackupTest, RetentionKeepsTheNewestBackupsAndDropsDeletedMaps) {
  Writer w;
  for (int i = 0; i < 3; ++i) w.Backup(/*keep=*/2);
  auto list = ListBackups(w.dir.path("backups"));
  ASSERT_OK(list.status());
  ASSERT_EQ(list->size(), 2u);
  EXPECT_EQ((*list)[0].id, 2u);
  EXPECT_EQ((*list)[1].id, 3u);
  const uint32_t b_id = list->back().maps[1].id;
  const std::string b_dir = w.dir.path("backups") + "/maps/" + std::to_string(b_id);
  ASSERT_OK(w.store->DeleteMap("b"));
  w.Backup(2);
  EXPECT_TRUE(fs::exists(b_dir));  // backup 3 still names it
  const BackupManifest last = w.Backup(2);
  EXPECT_FALSE(fs::exists(b_dir));
  ASSERT_EQ(last.maps.size(), 1u);
  ASSERT_OK(RestoreBackup(w.dir.path("backups"), last, w.dir.path("copy")));
  auto copy = OpenAt(w.dir.path("copy"));
  EXPECT_EQ(copy->List().size(), 1u);
  EXPECT_EQ(copy->GetStatus("a")->state, MapState::kReady);
}

TEST(BackupTest, OneBackupAtATimePerDirectoryAndKeepAtLeastTwo) {
  Writer w;
  EXPECT_EQ(CreateBackup(*w.store, BackupOptions{w.dir.path("backups"), 1, "n"}).status().code(),
            StatusCode::kInvalidArgument);
  fs::create_directories(w.dir.path("backups"));
  const int fd = ::open((w.dir.path("backups") + "/LOCK").c_str(), O_RDWR | O_CREAT, 0644);
  ASSERT_GE(fd, 0);
  ASSERT_EQ(::flock(fd, LOCK_EX | LOCK_NB), 0);  // as another writer's backup would
  auto busy = CreateBackup(*w.store, BackupOptions{w.dir.path("backups"), 4, "n"});
  EXPECT_EQ(busy.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(busy.status().message().find("is being written"), std::string::npos);
  ::close(fd);
  EXPECT_OK(CreateBackup(*w.store, BackupOptions{w.dir.path("backups"), 4, "n"}).status());
}

Follower::Options FollowOpts(const Writer& w, const std::string& data) {
  Follower::Options o;
  o.backup_dir = w.dir.path("backups");
  o.data_dir = data;
  return o;
}

TEST(FollowerTest, ItSwapsToEachNewerBackupWithoutDroppingOpenSessions) {
  Writer w;
  auto f = std::move(Follower::Open(FollowOpts(w, w.dir.path("follower")))).value();
  EXPECT_EQ(f->state().serving, 0u);
  EXPECT_FALSE(*f->Poll());  // no backup yet
  EXPECT_TRUE(f->store().List().empty());
  w.Backup();
  ASSERT_TRUE(*f->Poll());
  EXPECT_EQ(f->state().serving, 1u);
  EXPECT_FALSE(*f->Poll());  // nothing newer
  SessionManager sessions(f->store(), SessionLimits{});
  auto old = sessions.Open("b", SessionOptions{});
  ASSERT_OK(old.status());
  EXPECT_EQ(old->generation, 1u);
  ASSERT_OK(sessions.Post(old->id, 0, w.b.query.view().Slice(0, 20)).status());

  ASSERT_OK(Upload(*w.store, "b", "second", w.b.query, 256));
  w.Backup();
  ASSERT_TRUE(*f->Poll());
  EXPECT_EQ(f->state().serving, 2u);
  EXPECT_FALSE(fs::exists(w.dir.path("follower") + "/replica/1"));
  EXPECT_EQ(f->store().GetStatus("b")->generation, 2u);
  // The open session goes on, on the generation it pinned; a new one gets the new one.
  auto more = sessions.Post(old->id, 20, w.b.query.view().Slice(20, 20));
  ASSERT_OK(more.status());
  uint64_t last_seq = 0;
  for (const auto& r : *more) last_seq = std::max(last_seq, r.seq);
  EXPECT_EQ(last_seq, 39u);
  EXPECT_EQ(sessions.Get(old->id)->generation, 1u);
  auto fresh = sessions.Open("b", SessionOptions{});
  ASSERT_OK(fresh.status());
  EXPECT_EQ(fresh->generation, 2u);
}

TEST(FollowerTest, ARestartServesItsLastCopyAtOnceAndRemovesUnfinishedOnes) {
  Writer w;
  w.Backup();
  {
    auto f = std::move(Follower::Open(FollowOpts(w, w.dir.path("follower")))).value();
    ASSERT_TRUE(*f->Poll());
  }
  fs::create_directories(w.dir.path("follower") + "/replica/9/catalog");  // a restore cut short
  auto f = std::move(Follower::Open(FollowOpts(w, w.dir.path("follower")))).value();
  EXPECT_EQ(f->state().serving, 1u);
  EXPECT_EQ(f->store().GetStatus("a")->state, MapState::kReady);
  EXPECT_FALSE(fs::exists(w.dir.path("follower") + "/replica/9"));
  EXPECT_FALSE(*f->Poll());
}

TEST(FollowerTest, AFailedRestoreKeepsServingTheOldCopyAndSaysWhy) {
  Writer w;
  w.Backup();
  auto f = std::move(Follower::Open(FollowOpts(w, w.dir.path("follower")))).value();
  ASSERT_TRUE(*f->Poll());
  ASSERT_OK(Upload(*w.store, "a", "second", w.a.query, 256));  // a changes: the next backup must restore it
  const BackupManifest second = w.Backup();
  fs::remove_all(w.dir.path("backups") + "/maps/" + std::to_string(second.maps[0].id));  // its files are gone
  auto r = f->Poll();
  EXPECT_FALSE(r.ok());
  EXPECT_EQ(f->state().serving, 1u);
  EXPECT_FALSE(f->state().error.empty());
  EXPECT_EQ(f->state().newest, 2u);
  EXPECT_EQ(f->store().GetStatus("a")->generation, 1u);  // still the copy it served
  EXPECT_EQ(f->store().GetStatus("a")->state, MapState::kReady);
  EXPECT_EQ(f->store().GetStatus("b")->state, MapState::kReady);
  for (const auto& e : fs::recursive_directory_iterator(w.dir.path("follower")))
    EXPECT_EQ(e.path().string().find(".incoming"), std::string::npos) << e.path();  // nothing left behind
}

TEST(FollowerTest, ANewerBackupRestoresOnlyTheMapsThatChanged) {
  Writer w;
  w.Backup();
  auto f = std::move(Follower::Open(FollowOpts(w, w.dir.path("follower")))).value();
  ASSERT_TRUE(*f->Poll());
  EXPECT_EQ(f->state().maps_restored, 2u);
  const auto a_before = f->store().Snapshot("a");
  ASSERT_OK(Upload(*w.store, "b", "second", w.b.query, 256));
  bool created = false;
  ASSERT_OK(w.store->CreateMap("c", SmallConfig(32), &created));
  w.Backup();
  ASSERT_TRUE(*f->Poll());
  EXPECT_EQ(f->state().maps_restored, 4u);               // b and c, not a
  EXPECT_EQ(f->store().Snapshot("a"), a_before);          // a's copy untouched: the same snapshot serves
  EXPECT_EQ(f->store().GetStatus("b")->generation, 2u);
  EXPECT_TRUE(f->store().GetStatus("c").ok());
  ASSERT_OK(w.store->DeleteMap("c"));
  w.Backup();
  ASSERT_TRUE(*f->Poll());
  EXPECT_EQ(f->state().maps_restored, 4u);
  EXPECT_FALSE(f->store().GetStatus("c").ok());  // the recorded delete is taken
  // A restart serves the store as it is, with nothing to restore.
  f.reset();
  f = std::move(Follower::Open(FollowOpts(w, w.dir.path("follower")))).value();
  EXPECT_EQ(f->state().serving, 3u);
  EXPECT_FALSE(*f->Poll());
  EXPECT_EQ(f->store().GetStatus("b")->generation, 2u);
  EXPECT_EQ(FirstNeighbours(f->store(), "a"), FirstNeighbours(*w.store, "a"));
}

TEST(BackupRestTest, TheWriterBacksUpOnlyWithTheAdminKeyAndADirectory) {
  RestOptions o;
  o.admin_key = "adm";
  o.vehicle_key = "veh";
  testing::Fixture off(o);
  auto r = off.Call(Req("POST", "/v1/admin/backups", "", {}, testing::Bearer("adm")));
  EXPECT_EQ(r.status, 409);
  EXPECT_NE(r.body.find("--backup-dir"), std::string::npos);

  TempDir bk;
  o.backup_dir = bk.path("b");
  o.node_id = "w0";
  testing::Fixture on(o);
  bool created = false;
  ASSERT_OK(on.store->CreateMap("m", SmallConfig(32), &created));
  ASSERT_OK(Upload(*on.store, "m", "ref", on.pair.reference, 400));
  EXPECT_EQ(on.Call(Req("POST", "/v1/admin/backups", "", {}, testing::Bearer("veh"))).status, 403);
  r = on.Call(Req("POST", "/v1/admin/backups", "", {}, testing::Bearer("adm")));
  ASSERT_EQ(r.status, 201) << r.body;
  EXPECT_EQ(Body(r)["id"], 1);
  EXPECT_EQ(Body(r)["node"], "w0");
  EXPECT_EQ(Body(r)["maps"][0]["name"], "m");
  EXPECT_EQ(Body(r)["maps"][0]["generation"], 1);
  auto list = on.Call(Req("GET", "/v1/admin/backups", "", {}, testing::Bearer("adm")));
  ASSERT_EQ(list.status, 200);
  EXPECT_EQ(Body(list)["backups"].size(), 1u);
  EXPECT_FALSE(Body(list).contains("follower"));
}

TEST(BackupRestTest, AFollowerIsReadOnlyAndReadyOnceItServesABackup) {
  Writer w;
  auto f = std::move(Follower::Open(FollowOpts(w, w.dir.path("follower")))).value();
  SessionManager sessions(f->store(), SessionLimits{});
  RestOptions o;
  o.follower = f.get();
  RestApi api(f->store(), sessions, o);
  auto ready = api.Handle(Req("GET", "/readyz"));
  EXPECT_EQ(ready.status, 503);
  EXPECT_EQ(Body(ready)["status"], "waiting_for_backup");
  w.Backup();
  ASSERT_TRUE(*f->Poll());
  EXPECT_EQ(api.Handle(Req("GET", "/readyz")).status, 200);
  for (const auto& [method, path] :
       std::vector<std::pair<std::string, std::string>>{{"PUT", "/v1/maps/x"},
                                                        {"DELETE", "/v1/maps/a"},
                                                        {"POST", "/v1/maps/a/traverses/t/chunks"},
                                                        {"POST", "/v1/maps/a/traverses/t/commit"},
                                                        {"POST", "/v1/admin/backups"}}) {
    auto r = api.Handle(Req(method, path, R"({"dim": 32})"));
    EXPECT_EQ(r.status, 409) << method << " " << path;
    EXPECT_NE(r.body.find("read-only follower"), std::string::npos) << r.body;
  }
  EXPECT_EQ(f->store().GetStatus("a")->state, MapState::kReady);  // nothing was deleted
  // Draining works on a follower: /readyz 503, sessions still open.
  EXPECT_EQ(api.Handle(Req("PUT", "/v1/admin/drain")).status, 201);
  EXPECT_EQ(api.Handle(Req("PUT", "/v1/admin/drain")).status, 200);
  auto drained = api.Handle(Req("GET", "/readyz"));
  EXPECT_EQ(drained.status, 503);
  EXPECT_EQ(Body(drained)["status"], "draining");
  EXPECT_EQ(api.Handle(Req("POST", "/v1/maps/a/sessions", "{}")).status, 201);
  EXPECT_EQ(api.Handle(Req("DELETE", "/v1/admin/drain")).status, 200);
  EXPECT_EQ(api.Handle(Req("GET", "/readyz")).status, 200);
  auto open = api.Handle(Req("POST", "/v1/maps/a/sessions", "{}"));
  EXPECT_EQ(open.status, 201) << open.body;
  auto list = api.Handle(Req("GET", "/v1/admin/backups"));
  ASSERT_EQ(list.status, 200);
  EXPECT_EQ(Body(list)["follower"]["serving"], 1);
  EXPECT_EQ(Body(list)["backups"].size(), 1u);
}

}  // namespace
}  // namespace deltamap::api
