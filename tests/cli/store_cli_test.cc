// `deltamap store ...` run as a user would, on a real store directory.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <string>

#include "../testing/shell.h"
#include "../testing/temp_dir.h"
#include "../testing/test_util.h"
#include "deltamap/api/backups.h"
#include "deltamap/api/map_store.h"
#include "deltamap/clients/offline.h"

namespace {

namespace fs = std::filesystem;

std::pair<int, std::string> Sh(const std::string& cmd) {
  auto r = deltamap::testing::RunShell(cmd);
  return {r.code, r.out};
}

class StoreCliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto s = Sh(B() + " synth --out-dir " + dir_.string() + " --frames 1200 --dim 64");
    ASSERT_EQ(s.first, 0) << s.second;
  }
  std::string B() const { return DELTAMAP_CLI; }
  std::string P(const std::string& f) const { return (dir_ / f).string(); }
  std::string Store(const std::string& args) const { return B() + " store " + args + " --data-dir " + P("db"); }
  deltamap::testing::TempDir tmp_{"deltamap_store_cli"};
  const fs::path& dir_ = tmp_.root();
};

double Top1At10m(const std::string& b, const std::string& dir, const std::string& csv) {
  auto e = Sh(b + " eval " + csv + " --radius 10 --ref-positions " + dir + "/ref_positions.npy --query-positions " +
              dir + "/query_positions.npy");
  EXPECT_EQ(e.first, 0) << e.second;
  const size_t row = e.second.find("\n10 ");
  return row == std::string::npos ? -1.0 : std::stod(e.second.substr(row + 4));
}

TEST_F(StoreCliTest, CreateIngestStatusMatchBackupDelete) {
  auto c = Sh(Store("create nordic --dim 64 -L 8 --pca 32 --seqmatch 10"));
  ASSERT_EQ(c.first, 0) << c.second;
  EXPECT_NE(c.second.find("created map nordic"), std::string::npos);
  auto i = Sh(Store("ingest nordic summer " + P("ref.npy") + " --chunk 250"));
  ASSERT_EQ(i.first, 0) << i.second;
  EXPECT_NE(i.second.find("committed nordic/summer: 1200 frames"), std::string::npos) << i.second;
  auto st = Sh(Store("status nordic"));
  ASSERT_EQ(st.first, 0) << st.second;
  EXPECT_NE(st.second.find("map nordic: ready, generation 1, 1193 vectors of dim 32"), std::string::npos) << st.second;
  EXPECT_NE(st.second.find("traverse summer: 1200 frames, 1193 vectors (centres 4..1196)"), std::string::npos);
  auto m = Sh(Store("match nordic " + P("query.npy") + " --out " + P("m.csv")));
  ASSERT_EQ(m.first, 0) << m.second;
  EXPECT_GT(Top1At10m(B(), dir_.string(), P("m.csv")), 0.9);
  auto single = Sh(Store("match nordic " + P("query.npy") + " --seqmatch 1 --out " + P("s.csv")));
  ASSERT_EQ(single.first, 0) << single.second;
  EXPECT_LT(Top1At10m(B(), dir_.string(), P("s.csv")), Top1At10m(B(), dir_.string(), P("m.csv")));
  auto pos = Sh(Store("positions nordic summer " + P("ref_positions.npy")));
  ASSERT_EQ(pos.first, 0) << pos.second;
  auto b = Sh(Store("backup " + P("bak")));
  ASSERT_EQ(b.first, 0) << b.second;
  auto d = Sh(Store("delete nordic"));
  ASSERT_EQ(d.first, 0) << d.second;
  EXPECT_NE(Sh(Store("status")).second.find("no maps"), std::string::npos);
  auto restored = Sh(B() + " store status --data-dir " + P("bak"));
  EXPECT_NE(restored.second.find("traverse summer: 1200 frames, 1193 vectors (centres 4..1196), positions"),
            std::string::npos)
      << restored.second;
}

TEST_F(StoreCliTest, RestoreTurnsAServerBackupIntoADataDirectory) {
  ASSERT_EQ(Sh(Store("create m --dim 64 -L 8 --pca 32")).first, 0);
  ASSERT_EQ(Sh(Store("ingest m ref " + P("ref.npy"))).first, 0);
  {  // what POST /v1/admin/backups does, twice: the map at generation 1, then 2
    deltamap::api::MapStoreOptions o;
    o.path = P("db");
    auto store = std::move(deltamap::api::MapStore::Open(o)).value();
    ASSERT_TRUE(deltamap::api::CreateBackup(*store, {P("bk"), 4, "w"}).ok());
    ASSERT_TRUE(store->DeleteTraverse("m", "ref").ok());
    ASSERT_TRUE(deltamap::api::CreateBackup(*store, {P("bk"), 4, "w"}).ok());
  }
  auto newest = Sh(B() + " store restore " + P("bk") + " --data-dir " + P("new"));
  ASSERT_EQ(newest.first, 0) << newest.second;
  EXPECT_NE(newest.second.find("m: generation 2, 0 frames"), std::string::npos) << newest.second;
  EXPECT_NE(newest.second.find("backup 2 of"), std::string::npos) << newest.second;
  auto first = Sh(B() + " store restore " + P("bk") + " --id 1 --data-dir " + P("old"));
  ASSERT_EQ(first.first, 0) << first.second;
  EXPECT_NE(first.second.find("m: generation 1, 1193 frames, ready"), std::string::npos) << first.second;
  auto st = Sh(B() + " store status --data-dir " + P("old"));
  EXPECT_NE(st.second.find("map m: ready, generation 1, 1193 vectors"), std::string::npos) << st.second;
  auto again = Sh(B() + " store restore " + P("bk") + " --data-dir " + P("old"));
  EXPECT_NE(again.first, 0);
  EXPECT_NE(again.second.find("exists"), std::string::npos) << again.second;
  auto missing = Sh(B() + " store restore " + P("bk") + " --id 9 --data-dir " + P("x"));
  EXPECT_NE(missing.first, 0);
  EXPECT_NE(missing.second.find("no backup 9"), std::string::npos) << missing.second;
}

TEST_F(StoreCliTest, IngestResumesAfterTheStagedPrefix) {
  ASSERT_EQ(Sh(Store("create m --dim 64 -L 8 --pca 32")).first, 0);
  {  // an upload that died after 500 frames
    deltamap::api::MapStoreOptions o;
    o.path = P("db");
    auto s = deltamap::api::MapStore::Open(o);
    ASSERT_TRUE(s.ok()) << s.status().ToString();
    auto ref = deltamap::clients::ReadNpyFile(P("ref.npy"));
    ASSERT_TRUE(ref.ok());
    ASSERT_TRUE((*s)->PutChunk("m", "t", 0, ref->view().Slice(0, 500)).ok());
  }
  auto i = Sh(Store("ingest m t " + P("ref.npy") + " --chunk 300"));
  ASSERT_EQ(i.first, 0) << i.second;
  EXPECT_NE(i.second.find("resuming m/t at frame 500"), std::string::npos) << i.second;
  EXPECT_NE(Sh(Store("status m")).second.find("1193 vectors"), std::string::npos);
}

TEST_F(StoreCliTest, ClearErrors) {
  ASSERT_EQ(Sh(Store("create m --dim 64")).first, 0);
  const std::pair<std::string, std::string> cases[] = {
      {Store("create m --dim 32"), "different configuration"},
      {Store("ingest m t " + P("missing.npy")), "cannot open"},
      {Store("ingest nope t " + P("ref.npy")), "does not exist"},
      {Store("match m " + P("query.npy")), "not ready"},
      {Store("create x --dim 64 -L 3"), "even"},
      {B() + " store status", "--data-dir"},
  };
  for (const auto& [cmd, msg] : cases) {
    auto r = Sh(cmd);
    EXPECT_NE(r.first, 0) << cmd;
    EXPECT_NE(r.second.find(msg), std::string::npos) << cmd << " -> " << r.second;
  }
}

}  // namespace
