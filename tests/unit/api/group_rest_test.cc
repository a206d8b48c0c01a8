// The REST surface of a replica group's member (api/group.h): writes only on
// the writer, a 409 that names it, "replicas" in map status, GET
// /v1/admin/group, and backups of the writer's term.
#include <fstream>
#include <iterator>

#include "fake_group.h"
#include "rest_test_util.h"

namespace deltamap::api {
namespace {

using testing::Body;
using testing::Req;

using testing::FakeGroup;

TEST(GroupRestTest, AFollowerSendsWritesToTheWriterByNameAndAddress) {
  FakeGroup g;
  RestOptions o;
  o.group = &g;
  testing::Fixture f(o);
  for (const auto& [method, path] : std::vector<std::pair<std::string, std::string>>{
           {"PUT", "/v1/maps/x"}, {"DELETE", "/v1/maps/x"}, {"POST", "/v1/maps/x/traverses/t/commit"},
           {"POST", "/v1/admin/backups"}}) {
    auto r = f.Call(Req(method, path, R"({"dim": 32})"));
    ASSERT_EQ(r.status, 409) << method << " " << path;
    EXPECT_EQ(Body(r)["error"]["writer"], "n0");
    EXPECT_EQ(Body(r)["error"]["writer_address"], "10.0.0.7:8080");
    EXPECT_NE(Body(r)["error"]["message"].get<std::string>().find("follower of replica group 'g1'"), std::string::npos);
    bool header = false;
    for (const auto& [k, v] : r.headers) header |= k == "X-Deltamap-Writer" && v == "10.0.0.7:8080";
    EXPECT_TRUE(header) << method << " " << path;
  }
  EXPECT_FALSE(f.store->GetStatus("x").ok());  // nothing was written
  EXPECT_EQ(f.Call(Req("GET", "/v1/maps")).status, 200);  // reads go on
  g.writer = true;
  auto made = f.Call(Req("PUT", "/v1/maps/m", R"({"dim": 32})"));
  ASSERT_EQ(made.status, 201) << made.body;
  EXPECT_EQ(Body(made)["replicas"], 1);  // generation 0: the fake's count is generation + 1
}

TEST(GroupRestTest, TheGroupRouteSaysWhoWritesAndWhatIsServed) {
  FakeGroup g;
  RestOptions o;
  o.group = &g;
  testing::Fixture f(o);
  auto r = f.Call(Req("GET", "/v1/admin/group"));
  ASSERT_EQ(r.status, 200) << r.body;
  const auto j = Body(r);
  EXPECT_EQ(j["group"], "g1");
  EXPECT_EQ(j["node"], "n1");
  EXPECT_EQ(j["role"], "follower");
  EXPECT_EQ(j["term"], 42);
  EXPECT_EQ(j["writer"], "n0");
  EXPECT_EQ(j["writer_address"], "10.0.0.7:8080");
  EXPECT_EQ(j["serving_backup"], 9);
  EXPECT_EQ(j["maps"]["m"], 3);
  testing::Fixture alone;
  auto none = alone.Call(Req("GET", "/v1/admin/group"));
  EXPECT_EQ(none.status, 404);
  EXPECT_NE(none.body.find("--group"), std::string::npos);
  alone.CreateAndUpload();
  EXPECT_FALSE(Body(alone.Call(Req("GET", "/v1/maps/m"))).contains("replicas"));  // outside a group: absent
}

TEST(GroupRestTest, ABackupOnTheWriterIsOfItsTerm) {
  FakeGroup g;
  g.writer = true;
  RestOptions o;
  o.group = &g;
  testing::Fixture f(o);
  auto r = f.Call(Req("POST", "/v1/admin/backups"));
  ASSERT_EQ(r.status, 201) << r.body;
  EXPECT_EQ(Body(r)["term"], 42);
  EXPECT_EQ(g.backups, 1);
}

TEST(GroupRestTest, BackupFilesAreListedAndReadInBoundedPiecesOnlyUnderTheDirectory) {
  testing::TempDir bk;
  RestOptions o;
  o.backup_dir = bk.path("b");
  testing::Fixture f(o);
  f.CreateAndUpload();
  ASSERT_EQ(f.Call(Req("POST", "/v1/admin/backups")).status, 201);
  auto list = f.Call(Req("GET", "/v1/admin/backup-files"));
  ASSERT_EQ(list.status, 200) << list.body;
  bool manifest = false;
  const auto files = Body(list);
  for (const auto& e : files["files"]) {
    EXPECT_NE(e["path"].get<std::string>(), "LOCK");
    if (e["path"] == "manifests/1.json") manifest = e.contains("hash") && e["hash"].is_string();  // small: hashed
  }
  ASSERT_TRUE(manifest) << list.body.substr(0, 3000);
  std::ifstream in(bk.path("b") + "/manifests/1.json", std::ios::binary);
  const std::string whole((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  auto piece = f.Call(Req("GET", "/v1/admin/backup-file", "", {{"path", "manifests/1.json"}, {"offset", "5"},
                                                              {"length", "20"}}));
  ASSERT_EQ(piece.status, 200) << piece.body;
  EXPECT_EQ(piece.content_type, "application/octet-stream");
  EXPECT_EQ(piece.body, whole.substr(5, 20));
  for (const char* bad : {"../b/manifests/1.json", "/etc/passwd", "manifests/../../x", "manifests//1.json", ""}) {
    EXPECT_EQ(f.Call(Req("GET", "/v1/admin/backup-file", "", {{"path", bad}})).status, 400) << bad;
  }
  EXPECT_EQ(f.Call(Req("GET", "/v1/admin/backup-file", "", {{"path", "manifests/9.json"}})).status, 404);
  EXPECT_EQ(f.Call(Req("GET", "/v1/admin/backup-file", "", {{"path", "manifests/1.json"}, {"length", "9000000"}}))
                .status,
            400);  // more than 8 MiB at once
}

}  // namespace
}  // namespace deltamap::api
