// Backups that may not follow one another: a store started empty, a writer of
// an older term, a map lost without a recorded delete, a generation that goes
// back; followers refuse them and report it; damaged manifests are skipped;
// retention never deletes what a listed backup needs.
#include <filesystem>
#include <fstream>

#include "deltamap/api/backups.h"
#include "deltamap/api/follower.h"
#include "rest_test_util.h"

namespace deltamap::api {
namespace {

namespace fs = std::filesystem;
using testing::Pair;
using testing::SmallConfig;
using testing::TempDir;
using testing::Upload;

std::unique_ptr<MapStore> OpenAt(const std::string& path) {
  MapStoreOptions o;
  o.path = path;
  return std::move(MapStore::Open(o)).value();
}

// A writer with maps "a" and "b", backing up into <tmp>/backups.
struct Group {
  TempDir dir;
  std::string backups = dir.path("backups");
  std::unique_ptr<MapStore> store = OpenAt(dir.path("data"));
  index::SyntheticPair a = Pair(300, 32, 5), b = Pair(300, 32, 6);
  Group() {
    bool created = false;
    EXPECT_OK(store->CreateMap("a", SmallConfig(32), &created));
    EXPECT_OK(store->CreateMap("b", SmallConfig(32), &created));
    EXPECT_OK(Upload(*store, "a", "ref", a.reference, 300));
    EXPECT_OK(Upload(*store, "b", "ref", b.reference, 300));
  }
  Result<BackupManifest> Backup(MapStore& s, uint64_t term = 0, uint32_t keep = 4) {
    return CreateBackup(s, BackupOptions{backups, keep, "w", term});
  }
  std::unique_ptr<Follower> Follow(const std::string& name) {
    Follower::Options o;
    o.backup_dir = backups;
    o.data_dir = dir.path(name);
    return std::move(Follower::Open(o)).value();
  }
};

BackupManifest::Map M(const std::string& name, uint32_t id, uint64_t gen) { return {name, id, gen, 10, 1, 1}; }

BackupManifest Manifest(uint64_t id, uint64_t term, std::vector<BackupManifest::Map> maps,
                        std::vector<uint32_t> deleted = {}) {
  BackupManifest m;
  m.id = id;
  m.term = term;
  m.maps = std::move(maps);
  m.deleted = std::move(deleted);
  return m;
}

TEST(SuccessionTest, IdsAndTermsGoForwardAndMapsGoOnlyByARecordedDelete) {
  const BackupManifest prev = Manifest(4, 7, {M("a", 1, 3), M("b", 2, 1)});
  EXPECT_OK(CheckSuccession(prev, Manifest(5, 7, {M("a", 1, 3), M("b", 2, 2)})));
  EXPECT_OK(CheckSuccession(prev, Manifest(5, 9, {M("a", 1, 4), M("b", 2, 1), M("c", 3, 1)})));
  EXPECT_OK(CheckSuccession(prev, Manifest(9, 7, {M("a", 1, 3)}, {2})));            // b deleted on purpose
  EXPECT_OK(CheckSuccession(prev, Manifest(9, 7, {M("a", 1, 3), M("b", 3, 1)}, {2})));  // and made again
  const struct {
    BackupManifest next;
    const char* says;
  } refused[] = {
      {Manifest(4, 7, {M("a", 1, 3), M("b", 2, 1)}), "not newer"},
      {Manifest(5, 6, {M("a", 1, 3), M("b", 2, 1)}), "older term"},
      {Manifest(5, 7, {M("a", 1, 3)}), "lacks map 'b'"},
      {Manifest(5, 7, {}), "lacks map 'a'"},
      {Manifest(5, 7, {M("a", 1, 3), M("b", 3, 1)}), "lacks map 'b' (id 2)"},  // same name, another map
      {Manifest(5, 7, {M("a", 1, 2), M("b", 2, 1)}), "at generation 2, older than the 3"},
  };
  for (const auto& r : refused) {
    const Status s = CheckSuccession(prev, r.next);
    EXPECT_EQ(s.code(), StatusCode::kFailedPrecondition) << r.says;
    EXPECT_NE(s.message().find(r.says), std::string::npos) << s.message();
  }
}

TEST(SuccessionTest, AWriterStartedEmptyNeverPublishesABackupThatDropsTheMaps) {
  Group g;
  ASSERT_OK(g.Backup(*g.store).status());
  auto empty = OpenAt(g.dir.path("empty"));  // the writer restarted on a new disk
  auto r = g.Backup(*empty);
  EXPECT_EQ(r.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(r.status().message().find("lacks map 'a'"), std::string::npos) << r.status().message();
  EXPECT_NE(r.status().message().find("restore the newest backup first"), std::string::npos);
  auto list = ListBackups(g.backups);
  ASSERT_EQ(list->size(), 1u);  // no manifest was written
  EXPECT_EQ(list->back().maps.size(), 2u);
  auto f = g.Follow("follower");
  ASSERT_TRUE(*f->Poll());
  EXPECT_EQ(f->store().List().size(), 2u);
}

TEST(SuccessionTest, ADeleteIsRecordedSoTheNextBackupMayLackTheMap) {
  Group g;
  const BackupManifest first = *g.Backup(*g.store);
  const uint32_t b_id = first.maps[1].id;
  ASSERT_OK(g.store->DeleteMap("b"));
  auto second = g.Backup(*g.store);
  ASSERT_OK(second.status());
  EXPECT_EQ(second->deleted, std::vector<uint32_t>{b_id});
  // The tombstone is in the catalog: a copy restored from it says so too.
  ASSERT_OK(RestoreBackup(g.backups, *second, g.dir.path("copy")));
  auto copy = OpenAt(g.dir.path("copy"));
  ASSERT_OK(g.store->Close());
  auto third = CreateBackup(*copy, BackupOptions{g.backups, 4, "w2", 0});
  ASSERT_OK(third.status());
  EXPECT_EQ(third->deleted, std::vector<uint32_t>{b_id});
}

TEST(SuccessionTest, AWriterOfAnOlderTermCannotPublishAndFollowersRefuseItsManifests) {
  Group g;
  auto f = g.Follow("follower");
  ASSERT_OK(g.Backup(*g.store, /*term=*/5).status());
  ASSERT_TRUE(*f->Poll());
  EXPECT_EQ(f->state().serving_term, 5u);
  auto stale = g.Backup(*g.store, /*term=*/3);  // a deposed writer
  EXPECT_EQ(stale.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(stale.status().message().find("older term"), std::string::npos) << stale.status().message();
  // One written behind CreateBackup's back (another version, a copied file):
  // the follower refuses it, counts it once, says why, and keeps serving.
  BackupManifest forged = ListBackups(g.backups)->back();
  forged.id = 2;
  forged.term = 4;
  { std::ofstream(g.backups + "/manifests/2.json") << BackupManifestJson(forged); }
  EXPECT_FALSE(*f->Poll());
  EXPECT_FALSE(*f->Poll());
  EXPECT_EQ(f->state().serving, 1u);
  EXPECT_EQ(f->state().refused, 1u);
  EXPECT_NE(f->state().refusal.find("older term"), std::string::npos) << f->state().refusal;
  // A newer one of the right term is taken past it.
  ASSERT_OK(g.Backup(*g.store, 5).status());
  ASSERT_TRUE(*f->Poll());
  EXPECT_EQ(f->state().serving, 3u);
}

TEST(SuccessionTest, AFollowerRefusesAManifestThatLosesAMapAndKeepsServingIt) {
  Group g;
  auto f = g.Follow("follower");
  const BackupManifest first = *g.Backup(*g.store);
  ASSERT_TRUE(*f->Poll());
  BackupManifest lossy = first;
  lossy.id = 2;
  lossy.maps.pop_back();
  { std::ofstream(g.backups + "/manifests/2.json") << BackupManifestJson(lossy); }
  EXPECT_FALSE(*f->Poll());
  EXPECT_EQ(f->state().refused, 1u);
  EXPECT_NE(f->state().refusal.find("lacks map 'b'"), std::string::npos) << f->state().refusal;
  EXPECT_EQ(f->store().List().size(), 2u);
  // A restart keeps what it served: the marker is the manifest.
  f.reset();
  f = g.Follow("follower");
  EXPECT_EQ(f->state().serving, 1u);
  EXPECT_EQ(f->serving_manifest().maps.size(), 2u);
  EXPECT_FALSE(*f->Poll());
  EXPECT_EQ(f->store().List().size(), 2u);
}

TEST(SuccessionTest, ADamagedManifestIsSkippedAndReportedNeverFatal) {
  Group g;
  ASSERT_OK(g.Backup(*g.store).status());
  { std::ofstream(g.backups + "/manifests/2.json") << "{\"format\": 1, \"id\": 2"; }
  std::vector<std::string> damaged;
  auto list = ListBackups(g.backups, &damaged);
  ASSERT_OK(list.status());
  EXPECT_EQ(list->size(), 1u);
  ASSERT_EQ(damaged.size(), 1u);
  EXPECT_NE(damaged[0].find("2.json"), std::string::npos) << damaged[0];
  // The next backup goes on (id 3) and answers its manifest; followers take it.
  auto next = g.Backup(*g.store);
  ASSERT_OK(next.status());
  EXPECT_EQ(next->id, 3u);
  auto f = g.Follow("follower");
  ASSERT_TRUE(*f->Poll());
  EXPECT_EQ(f->state().serving, 3u);
  EXPECT_EQ(f->state().damaged.size(), 1u);
}

TEST(SuccessionTest, RetentionNeverDeletesAFileAListedBackupNeeds) {
  Group g;
  ASSERT_OK(g.Backup(*g.store, 0, /*keep=*/2).status());
  ASSERT_OK(Upload(*g.store, "a", "second", g.a.query, 300));
  ASSERT_OK(g.Backup(*g.store, 0, 2).status());
  // Backups that died half-way: BackupEngine backups of every database, no
  // manifest (as a kill between the databases and the manifest leaves).
  for (int i = 0; i < 3; ++i) {
    ASSERT_OK(g.store->VisitDatabases([&](const MapStore::DatabaseRef& db) -> Status {
      const std::string to = db.id == 0 ? g.backups + "/catalog" : g.backups + "/maps/" + std::to_string(db.id);
      return db.kv->Backup(to).status();
    }));
  }
  ASSERT_OK(Upload(*g.store, "b", "second", g.b.query, 300));
  ASSERT_OK(g.Backup(*g.store, 0, 2).status());
  auto list = ListBackups(g.backups);
  ASSERT_EQ(list->size(), 2u);
  for (const auto& m : *list) {
    const std::string to = g.dir.path("restore-" + std::to_string(m.id));
    ASSERT_OK(RestoreBackup(g.backups, m, to));
    auto copy = OpenAt(to);
    for (const auto& e : m.maps) EXPECT_EQ(copy->GetStatus(e.name)->generation, e.generation);
  }
}

TEST(SuccessionTest, ABuildHoldsUpOnlyItsOwnMapsBackup) {
  Group g;
  const BackupManifest first = *g.Backup(*g.store);
  ASSERT_OK(Upload(*g.store, "b", "second", g.b.query, 300));  // b changes: it must be backed up anew
  // Stage a second traverse of a and back up while its build runs.
  for (uint64_t off = 0; off < g.a.query.rows(); off += 300) {
    const size_t n = std::min<size_t>(300, g.a.query.rows() - off);
    ASSERT_OK(g.store->PutChunk("a", "second", off, g.a.query.view().Slice(off, n)).status());
  }
  Result<BackupManifest> during = Status::Internal("no backup ran during the build");
  bool once = false;
  ASSERT_OK(g.store
                ->Commit("a", "second",
                         [&](const std::string&, double) {
                           if (!once) during = g.Backup(*g.store);
                           once = true;
                         })
                .status());
  ASSERT_OK(during.status());
  ASSERT_EQ(during->maps.size(), 2u);
  EXPECT_EQ(during->maps[0].name, "a");
  EXPECT_EQ(during->maps[0].generation, first.maps[0].generation);  // the generation a serves during its build
  EXPECT_EQ(during->maps[0].backup, first.maps[0].backup);          // its last copy, not a new one
  EXPECT_EQ(during->maps[1].generation, first.maps[1].generation + 1);
  EXPECT_NE(during->maps[1].backup, first.maps[1].backup);
  // It restores, and the next backup takes a's new generation.
  ASSERT_OK(RestoreBackup(g.backups, *during, g.dir.path("copy")));
  EXPECT_EQ(OpenAt(g.dir.path("copy"))->GetStatus("a")->generation, first.maps[0].generation);
  const BackupManifest after = *g.Backup(*g.store);
  EXPECT_EQ(after.maps[0].generation, first.maps[0].generation + 1);
}

TEST(SuccessionTest, ABuildingCommitIsKeptWithTheBackupsUntilItIsPublished) {
  Group g;
  ASSERT_OK(g.Backup(*g.store).status());
  for (uint64_t off = 0; off < g.a.query.rows(); off += 128) {
    const size_t n = std::min<size_t>(128, g.a.query.rows() - off);
    ASSERT_OK(g.store->PutChunk("a", "second", off, g.a.query.view().Slice(off, n)).status());
  }
  Result<BackupManifest> during = Status::Internal("no backup ran during the build");
  bool once = false;
  ASSERT_OK(g.store->Commit("a", "second", [&](const std::string&, double) {
                     if (!once) during = g.Backup(*g.store);
                     once = true;
                   })
                .status());
  ASSERT_OK(during.status());
  ASSERT_EQ(during->pending.size(), 1u);
  const auto& p = during->pending[0];
  EXPECT_EQ(p.map, "a");
  EXPECT_EQ(p.traverse, "second");
  EXPECT_EQ(p.frames, g.a.query.rows());
  // The file holds the staged frames, in order, as raw float32 rows.
  std::ifstream in(g.backups + "/" + p.file, std::ios::binary);
  std::vector<float> got(g.a.query.rows() * g.a.query.dim());
  ASSERT_TRUE(in.read(reinterpret_cast<char*>(got.data()), static_cast<std::streamsize>(got.size() * sizeof(float))));
  EXPECT_TRUE(std::equal(got.begin(), got.end(), g.a.query.data()));
  EXPECT_EQ(ParseBackupManifest(BackupManifestJson(*during))->pending[0].file, p.file);  // the manifest keeps it
  // Once the build is published, later backups list no pending commit, and
  // retention removes its file when no kept backup names it.
  for (int i = 0; i < 4; ++i) {
    ASSERT_OK(Upload(*g.store, "b", "t" + std::to_string(i), g.b.query, 300));
    auto m = g.Backup(*g.store, 0, /*keep=*/2);
    ASSERT_OK(m.status());
    EXPECT_TRUE(m->pending.empty());
  }
  EXPECT_FALSE(fs::exists(g.backups + "/" + p.file));
}

}  // namespace
}  // namespace deltamap::api
