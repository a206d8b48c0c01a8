// Hostile requests through RestApi::Handle: each finding of the hardening
// review has a test here that failed (or crashed) before its fix.
#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fstream>
#include <regex>
#include <set>

#include "rest_test_util.h"

namespace deltamap::api {
namespace {

using testing::Bearer;
using testing::Body;
using testing::Fixture;
using testing::Req;

std::map<std::string, std::string> Raw(const std::string& shape, const std::string& dtype = "") {
  std::map<std::string, std::string> h{{"x-shape", shape}, {"content-type", "application/octet-stream"}};
  if (!dtype.empty()) h["x-dtype"] = dtype;
  return h;
}

// Found by fuzz_rest: an error message quoting a name that is not UTF-8
// (PUT /v1/maps/%FF%FE) made the JSON encoder throw outside every handler:
// std::terminate. Invalid bytes are now replaced, and the answer is a 400.
TEST(HardeningTest, NamesThatAreNotUtf8GetA400NotACrash) {
  Fixture f;
  for (const std::string path : {"/v1/maps/\xff\xfe", "/v1/maps/a\xc3", "/v1/maps/m/traverses/\x80"}) {
    auto r = f.Call(Req("PUT", path, R"({"dim": 8})", {}, {{"content-type", "application/json"}}));
    EXPECT_GE(r.status, 400) << r.body;
    EXPECT_LT(r.status, 500) << r.body;
    EXPECT_FALSE(Body(r).is_discarded()) << r.body;
  }
}

// Finding 1: a 64-256 byte request whose X-Shape claims 2^60 rows killed the
// server (N*D*itemsize wrapped). Now every shape must account for the body.
TEST(HardeningTest, XShapeThatDoesNotAccountForTheBodyIsRefused) {
  Fixture f;
  f.CreateAndUpload();  // dim 32
  auto open = f.Call(Req("POST", "/v1/maps/m/sessions", R"({"search": "global"})"));
  ASSERT_EQ(open.status, 201) << open.body;
  const std::string frames = "/v1/sessions/" + Body(open)["session_id"].get<std::string>() + "/frames";
  const std::string body(256, '\0');
  for (const std::string shape :
       {"1152921504606846976,32", "2305843009213693952,32", "8,18446744073709551615", "4611686018427387904,4",
        "2,32,99", "2,", ",32", "-2,32", "+2,32", "02,32", "2 ,32", "2,32 ", "0,32", "2,0", "99999999999,32"}) {
    for (const std::string& target : {frames, std::string("/v1/maps/m/match"), std::string("/v1/maps/m/distances")}) {
      auto r = f.Call(Req("POST", target, body, {{"seq", "0"}}, Raw(shape)));
      EXPECT_GE(r.status, 400) << shape << " " << target;
      EXPECT_LT(r.status, 500) << shape << " " << target << ": " << r.body;
      EXPECT_TRUE(Body(r).contains("error")) << r.body;
    }
  }
  // A shape that fits the body exactly still works: 2 frames x 32 floats = 256 bytes.
  auto ok = f.Call(Req("POST", frames, body, {{"seq", "0"}}, Raw("2,32")));
  EXPECT_EQ(ok.status, 200) << ok.body;
  auto u8 = f.Call(Req("POST", frames, std::string(64, '\1'), {{"seq", "2"}}, Raw("2,32", "|u1")));
  EXPECT_EQ(u8.status, 200) << u8.body;
}

// Finding 2: nested JSON cost ~80 bytes per level before anything checked it.
TEST(HardeningTest, DeeplyNestedJsonIsRefusedBeforeParsing) {
  Fixture f;
  const std::string deep = R"({"dim": 16, "x": )" + std::string(100, '[') + std::string(100, ']') + "}";
  auto r = f.Call(Req("PUT", "/v1/maps/m", deep));
  EXPECT_EQ(r.status, 400) << r.body;
  EXPECT_NE(r.body.find("nests deeper than 64"), std::string::npos) << r.body;
  // 64 levels are fine; brackets inside strings do not count.
  const std::string ok = R"({"dim": 16, "note": "[[[[[[", "x": )" + std::string(60, '[') + std::string(60, ']') + "}";
  EXPECT_EQ(f.Call(Req("PUT", "/v1/maps/m", ok)).status, 201);
}

// Finding 2: a batch match sized its memory as frames x candidates.
TEST(HardeningTest, BatchMatchCandidatesAreBoundedByTheRequestBudget) {
  RestOptions o;
  o.max_match_entries = 10000;
  Fixture f(o);
  f.CreateAndUpload();
  const std::string q = index::EncodeNpy(f.pair.query.view());  // ~800 frames
  auto big = f.Call(Req("POST", "/v1/maps/m/match", q, {{"candidates", "1000"}}));
  EXPECT_EQ(big.status, 413) << big.body;
  EXPECT_NE(big.body.find("candidates exceeds the limit"), std::string::npos) << big.body;
  EXPECT_EQ(f.Call(Req("POST", "/v1/maps/m/match", q, {{"candidates", "10"}})).status, 200);
  EXPECT_EQ(f.Call(Req("POST", "/v1/maps/m/match", q, {{"candidates", "1001"}})).status, 400);
}

// Finding 2: an allocation failure inside a handler ended the process. In a
// child with a small address-space limit, a request whose frames cannot be
// allocated (a 24 MiB uint8 body is 96 MiB of floats) gets a 503 JSON error
// and the API goes on answering.
TEST(HardeningTest, AllocationFailureInAHandlerIsA503NotACrash) {
#if defined(DELTAMAP_ASAN)
  GTEST_SKIP() << "AddressSanitizer reserves terabytes of address space; RLIMIT_AS cannot model memory here";
#endif
  Fixture f;
  ASSERT_EQ(f.Call(Req("PUT", "/v1/maps/wide", R"({"dim": 4096})")).status, 201);
  const HttpRequest put =
      Req("PUT", "/v1/maps/wide/traverses/t", std::string(size_t{6144} * 4096, '\1'), {}, Raw("6144,4096", "|u1"));
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    std::ifstream statm("/proc/self/statm");
    size_t pages = 0;
    statm >> pages;
    rlimit lim{};
    getrlimit(RLIMIT_AS, &lim);
    lim.rlim_cur = pages * static_cast<size_t>(sysconf(_SC_PAGESIZE)) + (size_t{48} << 20);
    setrlimit(RLIMIT_AS, &lim);
    const HttpResponse r = f.Call(put);
    const bool oom = r.status == 503 && r.body.find("out of memory") != std::string::npos;
    const HttpResponse live = f.Call(Req("GET", "/livez"));
    _exit(oom && live.status == 200 ? 0 : r.status < 300 ? 2 : 1);
  }
  int ws = 0;
  ASSERT_EQ(waitpid(child, &ws, 0), child);
  ASSERT_TRUE(WIFEXITED(ws)) << "the handler crashed the process (signal " << WTERMSIG(ws) << ")";
  EXPECT_EQ(WEXITSTATUS(ws), 0) << "2: the request fit the limit (test setup); 1: no 503";
}

TEST(HardeningTest, JsonBodiesAreBoundedInValues) {
  Fixture f;
  std::string body = R"({"dim": 16, "x": [)";
  for (int i = 0; i < (1 << 22) + 10; ++i) body += "0,";
  body += "0]}";
  auto r = f.Call(Req("PUT", "/v1/maps/m", body));
  EXPECT_EQ(r.status, 400) << r.body.substr(0, 200);
  EXPECT_NE(r.body.find("more than 4194304 values"), std::string::npos) << r.body.substr(0, 200);
}

// Finding 3: with only a vehicle key configured, any Bearer string could
// create and delete maps.
TEST(HardeningTest, AVehicleOnlyConfigurationClosesAdminRoutes) {
  RestOptions o;
  o.vehicle_key = "veh";
  Fixture f(o);
  for (const std::string key : {"", "anything", "veh"}) {
    auto r = f.Call(Req("PUT", "/v1/maps/m", R"({"dim": 16})", {},
                        key.empty() ? std::map<std::string, std::string>{} : Bearer(key)));
    EXPECT_EQ(r.status, 403) << key << ": " << r.body;
    EXPECT_NE(r.body.find("no admin key configured"), std::string::npos) << r.body;
  }
  EXPECT_EQ(f.Call(Req("DELETE", "/v1/maps/m", "", {}, Bearer("x"))).status, 403);
  EXPECT_EQ(f.Call(Req("GET", "/v1/maps", "", {}, Bearer("veh"))).status, 200);
  EXPECT_EQ(f.Call(Req("GET", "/v1/maps", "", {}, Bearer("nope"))).status, 401);
}

TEST(HardeningTest, KeysCompareWholly) {
  EXPECT_TRUE(KeyEquals("secret-key", "secret-key"));
  EXPECT_FALSE(KeyEquals("secret-ke", "secret-key"));
  EXPECT_FALSE(KeyEquals("secret-keyy", "secret-key"));
  EXPECT_FALSE(KeyEquals("secret-kez", "secret-key"));
  EXPECT_FALSE(KeyEquals("", "secret-key"));
  EXPECT_FALSE(KeyEquals("anything", ""));
  EXPECT_FALSE(KeyEquals("", ""));
}

// Finding 10: /readyz listed every map's name to anyone.
TEST(HardeningTest, ReadinessListsMapsOnlyToACallerWithAKey) {
  RestOptions o;
  o.admin_key = "adm";
  o.vehicle_key = "veh";
  Fixture f(o);
  ASSERT_EQ(f.Call(Req("PUT", "/v1/maps/secret-site", R"({"dim": 16})", {}, Bearer("adm"))).status, 201);
  auto open = f.Call(Req("GET", "/readyz"));
  EXPECT_EQ(open.status, 200);
  EXPECT_EQ(open.body.find("secret-site"), std::string::npos) << open.body;
  EXPECT_EQ(Body(open)["status"], "ready");
  auto keyed = f.Call(Req("GET", "/readyz", "", {}, Bearer("veh")));
  EXPECT_NE(keyed.body.find("secret-site"), std::string::npos) << keyed.body;
}

// Finding 10: session ids were 64 bits plus a counter.
TEST(HardeningTest, SessionIdsCarry128RandomBits) {
  Fixture f;
  f.CreateAndUpload();
  const std::regex shape("m~local~[0-9a-f]{32}");  // {map}~{node}~{random}
  std::set<std::string> ids;
  for (int i = 0; i < 200; ++i) {
    auto r = f.Call(Req("POST", "/v1/maps/m/sessions", "{}"));
    ASSERT_EQ(r.status, 201) << r.body;
    const std::string id = Body(r)["session_id"];
    EXPECT_TRUE(std::regex_match(id, shape)) << id;
    ids.insert(id);
    f.Call(Req("DELETE", "/v1/sessions/" + id));
  }
  EXPECT_EQ(ids.size(), 200u);
}

// Finding 10: "." and ".." were accepted as names.
TEST(HardeningTest, NamesAreBoundedAndNeverDotOrDotDot) {
  Fixture f;
  for (const std::string& bad : std::vector<std::string>{".", "..", std::string(129, 'a'), "a b", "é", "a%"}) {
    auto r = f.Call(Req("PUT", "/v1/maps/" + bad, R"({"dim": 16})"));
    EXPECT_EQ(r.status, 400) << bad << ": " << r.body;
  }
  EXPECT_EQ(f.Call(Req("PUT", "/v1/maps/" + std::string(128, 'a'), R"({"dim": 16})")).status, 201);
  EXPECT_EQ(f.Call(Req("PUT", "/v1/maps/...", R"({"dim": 16})")).status, 201);
  ASSERT_EQ(f.Call(Req("PUT", "/v1/maps/m", R"({"dim": 32})")).status, 201);
  auto dots = f.Call(
      Req("POST", "/v1/maps/m/traverses/../chunks", index::EncodeNpy(f.pair.reference.view()), {{"offset", "0"}}));
  EXPECT_EQ(dots.status, 400) << dots.body;
}

// Finding 10: JSON integers were silently truncated ("dim": 4294967312 made a
// dim-16 map, "delta_length": 4.9 became 4).
TEST(HardeningTest, IntegersAreNeverTruncated) {
  Fixture f;
  for (const std::string cfg : {R"({"dim": 4294967312})", R"({"dim": 16, "delta_length": 4.9})", R"({"dim": 16.0})",
                                R"({"dim": 16, "pca_components": 1e2})"}) {
    auto r = f.Call(Req("PUT", "/v1/maps/m", cfg));
    EXPECT_EQ(r.status, 400) << cfg << ": " << r.body;
  }
  EXPECT_EQ(f.Call(Req("GET", "/v1/maps/m")).status, 404) << "no map was made from a truncated config";
}

// Finding 8: a deleted map stayed served to open sessions.
TEST(HardeningTest, SessionsOnADeletedMapGet410) {
  Fixture f;
  f.CreateAndUpload();
  auto open = f.Call(Req("POST", "/v1/maps/m/sessions", R"({"search": "global"})"));
  const std::string id = Body(open)["session_id"];
  const std::string frames = "/v1/sessions/" + id + "/frames";
  const std::string batch = index::EncodeNpy(f.pair.query.view().Slice(0, 10));
  ASSERT_EQ(f.Call(Req("POST", frames, batch, {{"seq", "0"}})).status, 200);
  ASSERT_EQ(f.Call(Req("DELETE", "/v1/maps/m")).status, 200);
  f.CreateAndUpload();  // a new map of the same name
  auto gone = f.Call(Req("POST", frames, index::EncodeNpy(f.pair.query.view().Slice(10, 10)), {{"seq", "10"}}));
  EXPECT_EQ(gone.status, 410) << gone.body;
  EXPECT_EQ(Body(gone)["error"]["code"], "Gone");
  EXPECT_NE(gone.body.find("was deleted"), std::string::npos) << gone.body;
  EXPECT_EQ(f.Call(Req("GET", "/v1/sessions/" + id)).status, 404) << "the session is closed";
}

}  // namespace
}  // namespace deltamap::api
