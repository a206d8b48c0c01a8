// The REST surface without sockets: RestApi::Handle on plain structs.
#include "deltamap/api/rest.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <cmath>
#include <cstring>
#include <thread>

#include "deltamap/api/matcher.h"
#include "deltamap/index/npy.h"
#include "rest_test_util.h"

namespace deltamap::api {
namespace {

using nlohmann::json;
using testing::Body;
using testing::Fixture;
using testing::Pair;
using testing::Req;
using testing::TempDir;

TEST(RestTest, MapLifecycleAndIdempotentCreate) {
  Fixture f;
  f.CreateAndUpload();
  auto again = f.Call(Req("PUT", "/v1/maps/m", R"({"dim": 32, "delta_length": 8, "pca_components": 16})"));
  EXPECT_EQ(again.status, 200);
  auto conflict = f.Call(Req("PUT", "/v1/maps/m", R"({"dim": 64})"));
  EXPECT_EQ(conflict.status, 409);
  auto st = f.Call(Req("GET", "/v1/maps/m"));
  ASSERT_EQ(st.status, 200);
  const json s = Body(st);
  EXPECT_EQ(s["state"], "ready");
  EXPECT_EQ(s["frames"], 793);
  EXPECT_EQ(s["traverses"][0]["name"], "ref");
  EXPECT_EQ(s["config"]["delta_length"], 8);
  EXPECT_GT(s["explained_variance"].get<double>(), 0.0);
  EXPECT_EQ(Body(f.Call(Req("GET", "/v1/maps")))["maps"].size(), 1u);
  EXPECT_EQ(f.Call(Req("DELETE", "/v1/maps/m")).status, 200);
  EXPECT_EQ(f.Call(Req("GET", "/v1/maps/m")).status, 404);
}

// Reliability III: a whole-traverse PUT refused for the staging quota
// part-way left its first chunks staged, holding quota. It now leaves
// nothing staged and the quota free.
TEST(RestTest, AWholeUploadRefusedForTheStagingQuotaLeavesNothingStaged) {
  TempDir dir;
  MapStoreOptions so;
  so.path = dir.path();
  so.max_staging_bytes = 200000;  // one staged chunk of a whole upload (4,096 rows x 8-D floats), not two
  auto store = std::move(MapStore::Open(so)).value();
  SessionManager sessions(*store, SessionLimits{});
  RestApi api(*store, sessions, RestOptions{});
  ASSERT_EQ(api.Handle(Req("PUT", "/v1/maps/q", R"({"dim": 8, "delta_length": 4, "pca_components": 4})")).status,
            201);
  const index::Matrix frames = Pair(12000, 8, 3).reference;  // staged as chunks of 4,096 rows: the second is refused
  const std::map<std::string, std::string> npy = {{"content-type", "application/x-npy"}};
  auto big = api.Handle(Req("PUT", "/v1/maps/q/traverses/big", index::EncodeNpy(frames.view()), {}, npy));
  EXPECT_EQ(big.status, 507) << big.body;
  const json st = Body(api.Handle(Req("GET", "/v1/maps/q")));
  EXPECT_TRUE(st["staging"].empty()) << st.dump();
  auto fits =
      api.Handle(Req("PUT", "/v1/maps/q/traverses/small", index::EncodeNpy(frames.view().Slice(0, 4000)), {}, npy));
  EXPECT_EQ(fits.status, 202) << fits.body << ": the quota is free again";
  for (int i = 0; i < 600 && store->GetStatus("q")->state != MapState::kReady; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

TEST(RestTest, ChunkedUploadWithRetryThenCommit) {
  Fixture f;
  ASSERT_EQ(f.Call(Req("PUT", "/v1/maps/m", R"({"dim": 32, "delta_length": 8, "pca_components": 16})")).status, 201);
  for (size_t off = 0; off < 800; off += 300) {
    const std::string body = index::EncodeNpy(f.pair.reference.view().Slice(off, std::min<size_t>(300, 800 - off)));
    auto r = f.Call(Req("POST", "/v1/maps/m/traverses/ref/chunks", body, {{"offset", std::to_string(off)}}));
    ASSERT_EQ(r.status, 200) << r.body;
    EXPECT_FALSE(Body(r)["duplicate"].get<bool>());
    if (off == 300) {  // a retried chunk is acknowledged, not stored twice
      auto dup = f.Call(Req("POST", "/v1/maps/m/traverses/ref/chunks", body, {{"offset", "300"}}));
      EXPECT_TRUE(Body(dup)["duplicate"].get<bool>());
    }
  }
  EXPECT_EQ(f.Call(Req("POST", "/v1/maps/m/traverses/ref/commit")).status, 202);
  f.WaitReady("m");
  EXPECT_EQ(Body(f.Call(Req("GET", "/v1/maps/m")))["frames"], 793);
}

// Scale-out contract: a session id names its map and node, so a proxy can
// route on it; path segments are percent-decoded ("%7E" is "~").
TEST(RestTest, SessionIdsNameMapAndNodeAndPathSegmentsArePercentDecoded) {
  TempDir dir;
  MapStoreOptions so;
  so.path = dir.path();
  auto store = std::move(MapStore::Open(so)).value();
  SessionLimits lim;
  lim.node_id = "node-b.2";
  SessionManager sessions(*store, lim);
  RestApi api(*store, sessions, RestOptions{});
  const auto pair = Pair(400, 32, 3);
  ASSERT_EQ(api.Handle(Req("PUT", "/v1/maps/route-7", R"({"dim": 32, "delta_length": 4, "pca_components": 0})")).status,
            201);
  ASSERT_EQ(api.Handle(Req("PUT", "/v1/maps/route-7/traverses/ref", index::EncodeNpy(pair.reference.view()), {},
                           {{"content-type", "application/x-npy"}}))
                .status,
            202);
  for (int i = 0; i < 600 && store->GetStatus("route-7")->state != MapState::kReady; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  auto open = api.Handle(Req("POST", "/v1/maps/route%2D7/sessions", "{}"));  // %2D is '-'
  ASSERT_EQ(open.status, 201) << open.body;
  const std::string id = Body(open)["session_id"];
  SessionIdParts parts;
  ASSERT_TRUE(ParseSessionId(id, &parts)) << id;
  EXPECT_EQ(parts.map, "route-7");
  EXPECT_EQ(parts.node, "node-b.2");
  EXPECT_EQ(parts.random.size(), 32u);
  // The same session under its escaped id.
  std::string escaped = id;
  for (size_t p = escaped.find('~'); p != std::string::npos; p = escaped.find('~', p)) escaped.replace(p, 1, "%7E");
  EXPECT_EQ(api.Handle(Req("POST", "/v1/sessions/" + escaped + "/frames",
                           index::EncodeNpy(pair.query.view().Slice(0, 10)), {{"seq", "0"}}))
                .status,
            200);
  auto state = api.Handle(Req("GET", "/v1/sessions/" + id));
  ASSERT_EQ(state.status, 200);
  EXPECT_EQ(Body(state)["next_seq"], 10);
  // The id's map must be the session's: the random part under another map is no session.
  EXPECT_EQ(api.Handle(Req("GET", "/v1/sessions/other~node-b.2~" + parts.random)).status, 404);
  // Malformed ids and escapes name nothing; they are 404s, not crashes.
  for (const char* bad : {"nope", "a~b", "a~~c", "~b~c", "a~b~c~d", "%7", "%GG", "%"}) {
    EXPECT_EQ(api.Handle(Req("GET", std::string("/v1/sessions/") + bad)).status, 404) << bad;
    EXPECT_FALSE(ParseSessionId(bad, &parts)) << bad;
  }
}

TEST(RestTest, SessionStreamsAndRetries) {
  Fixture f;
  f.CreateAndUpload();
  auto open = f.Call(Req("POST", "/v1/maps/m/sessions", R"({"sequence": "seqmatch", "seqmatch_length": 10})"));
  ASSERT_EQ(open.status, 201) << open.body;
  const std::string id = Body(open)["session_id"];
  json all = json::array();
  for (size_t off = 0; off < 100; off += 10) {
    auto r = f.Call(Req("POST", "/v1/sessions/" + id + "/frames", index::EncodeNpy(f.pair.query.view().Slice(off, 10)),
                        {{"seq", std::to_string(off)}}));
    ASSERT_EQ(r.status, 200) << r.body;
    const json b = Body(r);
    for (const auto& fr : b["frames"]) all.push_back(fr);
  }
  EXPECT_EQ(all[0]["status"], "warming_up");
  EXPECT_EQ(all[50]["status"], "matched");
  EXPECT_EQ(all[50]["centre"], 47);
  EXPECT_TRUE(all[50]["match"].contains("single_frame_score"));
  // JSON batch with seq in the body.
  json batch = {{"seq", 100}, {"descriptors", json::array()}};
  for (size_t r = 100; r < 103; ++r) {
    json row = json::array();
    for (size_t c = 0; c < 32; ++c) row.push_back(f.pair.query.at(r, c));
    batch["descriptors"].push_back(row);
  }
  EXPECT_EQ(
      f.Call(Req("POST", "/v1/sessions/" + id + "/frames", batch.dump(), {}, {{"content-type", "application/json"}}))
          .status,
      200);
  auto gap = f.Call(Req("POST", "/v1/sessions/" + id + "/frames", index::EncodeNpy(f.pair.query.view().Slice(110, 5)),
                        {{"seq", "110"}}));
  EXPECT_EQ(gap.status, 409);
  EXPECT_EQ(Body(gap)["error"]["expected_seq"], 103);
  EXPECT_EQ(Body(f.Call(Req("GET", "/v1/sessions/" + id)))["next_seq"], 103);
  EXPECT_EQ(f.Call(Req("DELETE", "/v1/sessions/" + id)).status, 200);
  EXPECT_EQ(f.Call(Req("GET", "/v1/sessions/" + id)).status, 404);
}

// Raw bodies in any NumPy dtype (X-Dtype), ranked candidates on a batch
// match, and the distance matrix route.
TEST(RestTest, RawDtypesRankedMatchesAndDistances) {
  Fixture f;
  f.CreateAndUpload();
  const auto q = f.pair.query.view().Slice(0, 200);
  // The same frames as raw float64 and as a .npy give the same answer.
  std::string f64(q.rows() * q.dim() * 8, '\0');
  for (size_t r = 0; r < q.rows(); ++r) {
    for (size_t c = 0; c < q.dim(); ++c) {
      const double v = q.at(r, c);
      std::memcpy(&f64[(r * q.dim() + c) * 8], &v, 8);
    }
  }
  auto raw = f.Call(Req("POST", "/v1/maps/m/match", f64, {{"ranked", "1"}},
                        {{"x-shape", "200,32"}, {"x-dtype", "<f8"}, {"content-type", "application/octet-stream"}}));
  ASSERT_EQ(raw.status, 200) << raw.body;
  auto npy = f.Call(Req("POST", "/v1/maps/m/match", index::EncodeNpy(q), {{"ranked", "1"}}));
  ASSERT_EQ(npy.status, 200) << npy.body;
  const json a = Body(raw), b = Body(npy);
  ASSERT_EQ(a["frames"].size(), 200u);
  size_t with_match = 0;
  for (size_t j = 0; j < 200; ++j) {
    EXPECT_EQ(a["frames"][j]["match"], b["frames"][j]["match"]) << j;
    if (b["frames"][j]["match"].is_null()) continue;
    ++with_match;
    const json& ranked = b["frames"][j]["ranked"];
    ASSERT_TRUE(ranked.is_array());
    ASSERT_GE(ranked.size(), 1u);
    EXPECT_EQ(ranked[0], b["frames"][j]["match"]["frame"]) << "the best candidate is the match";
  }
  EXPECT_GT(with_match, 150u);
  // A wrong size for the dtype, and an unknown dtype.
  auto short_body =
      f.Call(Req("POST", "/v1/maps/m/match", f64.substr(8), {}, {{"x-shape", "200,32"}, {"x-dtype", "<f8"}}));
  EXPECT_EQ(short_body.status, 400) << short_body.body;
  auto bad_dtype = f.Call(Req("POST", "/v1/maps/m/match", f64, {}, {{"x-shape", "200,32"}, {"x-dtype", "|O"}}));
  EXPECT_EQ(bad_dtype.status, 415) << bad_dtype.body;
  // Distances: query frames x reference frames, NaN at the boundary, the
  // single-frame match at the row minimum.
  MatchParams p;
  p.seqmatch_length = 1;
  auto single = MatchQuery(*f.store->Snapshot("m"), q, p);
  ASSERT_OK(single.status());
  auto d = f.Call(Req("POST", "/v1/maps/m/distances", index::EncodeNpy(q)));
  ASSERT_EQ(d.status, 200) << d.body;
  auto m = index::ParseNpyMatrix(d.body);
  ASSERT_OK(m.status());
  ASSERT_EQ(m->rows(), 200u);
  ASSERT_EQ(m->dim(), f.pair.reference.rows());
  EXPECT_TRUE(std::isnan(m->at(0, 0)));  // boundary frames have no delta
  size_t argmin_ok = 0, compared = 0;
  for (size_t j = 0; j < 200; ++j) {
    if (!(*single)[j].has_match) continue;
    ++compared;
    size_t best = 0;
    for (size_t r = 0; r < m->dim(); ++r) {
      if (!std::isnan(m->at(j, r)) && (std::isnan(m->at(j, best)) || m->at(j, r) < m->at(j, best))) best = r;
    }
    argmin_ok += static_cast<int64_t>(best) == (*single)[j].frame;
  }
  EXPECT_GT(compared, 180u);
  EXPECT_EQ(argmin_ok, compared);
  EXPECT_EQ(f.Call(Req("POST", "/v1/maps/m/distances", index::EncodeNpy(q), {{"traverse", "nope"}})).status, 404);
  RestOptions tiny;
  tiny.max_distance_entries = 1000;
  Fixture g(tiny);
  g.CreateAndUpload();
  EXPECT_EQ(g.Call(Req("POST", "/v1/maps/m/distances", index::EncodeNpy(q))).status, 422);
}

TEST(RestTest, BadInputGetsItsStatusAndAJsonError) {
  Fixture f;
  f.CreateAndUpload();
  const std::string sid = Body(f.Call(Req("POST", "/v1/maps/m/sessions")))["session_id"];
  index::Matrix nan = index::Matrix::FromView(f.pair.query.view().Slice(0, 4));
  nan.at(1, 1) = std::nanf("");
  std::string truncated = index::EncodeNpy(f.pair.query.view().Slice(0, 4));
  truncated.resize(truncated.size() - 7);
  std::string object_npy = index::EncodeNpy(f.pair.query.view().Slice(0, 2));
  object_npy.replace(object_npy.find("'<f4'"), 5, "'|O' ");  // same header length, pickled dtype
  struct Case {
    HttpRequest req;
    int status;
    const char* code;
  };
  const std::vector<Case> cases = {
      {Req("POST", "/v1/sessions/" + sid + "/frames", index::EncodeNpy(nan.view()), {{"seq", "0"}}), 422,
       "Unprocessable"},
      {Req("POST", "/v1/sessions/" + sid + "/frames", index::EncodeNpy(index::Matrix(3, 31).view()), {{"seq", "0"}}),
       422, "Unprocessable"},
      {Req("POST", "/v1/sessions/" + sid + "/frames", "", {{"seq", "0"}}), 400, "InvalidArgument"},
      {Req("POST", "/v1/sessions/" + sid + "/frames", truncated, {{"seq", "0"}}), 400, "InvalidArgument"},
      {Req("POST", "/v1/sessions/" + sid + "/frames", object_npy, {{"seq", "0"}}), 415, "Unsupported"},
      {Req("POST", "/v1/sessions/" + sid + "/frames", "{not json", {{"seq", "0"}},
           {{"content-type", "application/json"}}),
       400, "InvalidArgument"},
      {Req("PUT", "/v1/maps/x", "{\"dim\": "), 400, "InvalidArgument"},
      {Req("GET", "/v1/maps/nope"), 404, "NotFound"},
      {Req("POST", "/v1/sessions/nope/frames", index::EncodeNpy(f.pair.query.view().Slice(0, 2)), {{"seq", "0"}}), 404,
       "NotFound"},
      {Req("POST", "/v1/maps/nope/sessions"), 404, "NotFound"},
      {Req("GET", "/v1/nothing"), 404, "NotFound"},
      {Req("POST", "/v1/maps/m/traverses/t/chunks", index::EncodeNpy(f.pair.query.view().Slice(0, 2))), 400,
       "InvalidArgument"},
      {Req("POST", "/v1/maps/m/traverses/t/chunks", "abc", {{"offset", "0"}}, {{"content-type", "text/plain"}}), 415,
       "Unsupported"},
  };
  for (const auto& c : cases) {
    auto r = f.Call(c.req);
    EXPECT_EQ(r.status, c.status) << c.req.method << " " << c.req.path << ": " << r.body;
    const json b = Body(r);
    ASSERT_TRUE(b.contains("error")) << r.body;
    EXPECT_EQ(b["error"]["code"], c.code) << r.body;
    EXPECT_EQ(b["error"]["request_id"], "req-1");
    EXPECT_FALSE(b["error"]["message"].get<std::string>().empty());
  }
  // A session on a map still building.
  ASSERT_EQ(f.Call(Req("PUT", "/v1/maps/b", R"({"dim": 32})")).status, 201);
  EXPECT_EQ(f.Call(Req("POST", "/v1/maps/b/sessions")).status, 409);
  // The server still serves and the stored map is unchanged.
  EXPECT_EQ(Body(f.Call(Req("GET", "/v1/maps/m")))["frames"], 793);
  EXPECT_EQ(f.Call(Req("GET", "/livez")).status, 200);
}

TEST(RestTest, KeysSeparateAdminAndVehicle) {
  RestOptions o;
  o.admin_key = "adm";
  o.vehicle_key = "veh";
  Fixture f(o);
  auto h = [](const std::string& k) { return std::map<std::string, std::string>{{"authorization", "Bearer " + k}}; };
  EXPECT_EQ(f.Call(Req("PUT", "/v1/maps/m", R"({"dim": 32})")).status, 401);
  EXPECT_EQ(f.Call(Req("PUT", "/v1/maps/m", R"({"dim": 32})", {}, h("wrong"))).status, 401);
  EXPECT_EQ(f.Call(Req("PUT", "/v1/maps/m", R"({"dim": 32})", {}, h("veh"))).status, 403);
  EXPECT_EQ(f.Call(Req("PUT", "/v1/maps/m", R"({"dim": 32})", {}, h("adm"))).status, 201);
  EXPECT_EQ(f.Call(Req("GET", "/v1/maps/m", "", {}, h("veh"))).status, 200);
  EXPECT_EQ(f.Call(Req("GET", "/livez")).status, 200);  // probes stay open
  EXPECT_EQ(f.Call(Req("GET", "/readyz")).status, 200);
}

TEST(RestTest, RoutesAndBodyLimits) {
  Fixture f;
  EXPECT_EQ(RestApi::RouteOf("POST", "/v1/sessions/abc/frames"), "/v1/sessions/{id}/frames");
  EXPECT_EQ(RestApi::RouteOf("GET", "/v1/x"), "unmatched");
  EXPECT_GT(f.api->BodyLimit("PUT", "/v1/maps/m/traverses/t"), f.api->BodyLimit("POST", "/v1/sessions/s/frames"));
  EXPECT_EQ(f.Call(Req("DELETE", "/livez")).status, 405);
  EXPECT_GE(RestApi::Routes().size(), 19u);
}

}  // namespace
}  // namespace deltamap::api

namespace deltamap::api {
namespace {

using testing::Body;
using testing::Fixture;
using testing::Req;

TEST(RestTest, CommitsThatCannotSucceedAreRefusedAtTheRequest) {
  Fixture f;
  ASSERT_EQ(f.Call(Req("PUT", "/v1/maps/m", R"({"dim": 32, "delta_length": 8, "pca_components": 16})")).status, 201);
  const std::string chunks = "/v1/maps/m/traverses/t/chunks";
  auto chunk = [&](size_t off, size_t n) {
    return f.Call(Req("POST", chunks, index::EncodeNpy(f.pair.reference.view().Slice(off, n)),
                      {{"offset", std::to_string(off)}}));
  };
  // Nothing staged.
  auto none = f.Call(Req("POST", "/v1/maps/m/traverses/t/commit"));
  EXPECT_EQ(none.status, 404) << none.body;
  // A gap: frames 0..100 and 200..300.
  ASSERT_EQ(chunk(0, 100).status, 200);
  ASSERT_EQ(chunk(200, 100).status, 200);
  auto gap = f.Call(Req("POST", "/v1/maps/m/traverses/t/commit"));
  EXPECT_EQ(gap.status, 409) << gap.body;
  EXPECT_NE(gap.body.find("gap at frame 100"), std::string::npos) << gap.body;
  // Fewer frames than L (a whole-traverse upload of 5 frames with L = 8).
  auto few = f.Call(Req("PUT", "/v1/maps/m/traverses/short", index::EncodeNpy(f.pair.reference.view().Slice(0, 5))));
  EXPECT_EQ(few.status, 422) << few.body;
  EXPECT_NE(few.body.find("fewer than L=8"), std::string::npos) << few.body;
  const json staging = Body(f.Call(Req("GET", "/v1/maps/m")))["staging"];
  EXPECT_EQ(staging.size(), 1u) << staging.dump();  // only "t"
  for (const auto& st : staging) EXPECT_EQ(st["traverse"], "t") << "a refused whole upload left its frames staged";
  // Fill the gap: the commit is accepted, then refused once committed.
  ASSERT_EQ(chunk(100, 100).status, 200);
  auto ok = f.Call(Req("POST", "/v1/maps/m/traverses/t/commit"));
  ASSERT_EQ(ok.status, 202) << ok.body;
  EXPECT_EQ(Body(ok)["queued"], 0);
  f.WaitReady("m");
  auto again = f.Call(Req("POST", "/v1/maps/m/traverses/t/commit"));
  EXPECT_EQ(again.status, 409) << again.body;
  EXPECT_NE(again.body.find("already committed"), std::string::npos) << again.body;
  auto reupload = f.Call(Req("PUT", "/v1/maps/m/traverses/t", index::EncodeNpy(f.pair.reference.view())));
  EXPECT_EQ(reupload.status, 409) << reupload.body;
  EXPECT_NE(reupload.body.find("already committed"), std::string::npos) << reupload.body;
}

TEST(RestTest, DeletingACommittedTraverseRebuildsInTheBackground) {
  Fixture f;
  f.CreateAndUpload();
  auto second = f.Call(Req("PUT", "/v1/maps/m/traverses/q", index::EncodeNpy(f.pair.query.view())));
  ASSERT_EQ(second.status, 202) << second.body;
  // Until its build has run, the map reads as building (never as the previous generation).
  for (int i = 0; i < 600; ++i) {
    const json s = Body(f.Call(Req("GET", "/v1/maps/m")));
    if (s["traverses"].size() == 2) break;
    EXPECT_EQ(s["state"], "building") << s.dump();
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  f.WaitReady("m");
  auto del = f.Call(Req("DELETE", "/v1/maps/m/traverses/ref"));
  ASSERT_EQ(del.status, 202) << del.body;
  EXPECT_EQ(Body(del)["state"], "deleting");
  json s;
  for (int i = 0; i < 600; ++i) {
    s = Body(f.Call(Req("GET", "/v1/maps/m")));
    if (s["traverses"].size() == 1 && s["state"] == "ready") break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_EQ(s["traverses"].size(), 1u) << s.dump();
  EXPECT_EQ(s["traverses"][0]["name"], "q");
  EXPECT_EQ(s["state"], "ready");
  EXPECT_EQ(f.Call(Req("DELETE", "/v1/maps/m/traverses/ref")).status, 404);
  // A staged-only traverse is dropped at once.
  ASSERT_EQ(f.Call(Req("POST", "/v1/maps/m/traverses/s/chunks", index::EncodeNpy(f.pair.query.view().Slice(0, 50)),
                       {{"offset", "0"}}))
                .status,
            200);
  auto staged = f.Call(Req("DELETE", "/v1/maps/m/traverses/s"));
  EXPECT_EQ(staged.status, 200) << staged.body;
  EXPECT_EQ(Body(f.Call(Req("GET", "/v1/maps/m")))["staging"].size(), 0u);
}

TEST(RestTest, EveryRouteOfTheTableIsDispatchedToItsHandler) {
  Fixture f;
  for (const auto& [method, tmpl] : RestApi::Routes()) {
    std::string path;  // every {parameter} segment becomes "x"
    for (size_t i = 0; i < tmpl.size(); ++i) {
      if (tmpl[i] != '{') {
        path.push_back(tmpl[i]);
        continue;
      }
      path.push_back('x');
      i = tmpl.find('}', i);
    }
    EXPECT_EQ(RestApi::RouteOf(method, path), tmpl);
    const HttpResponse r = f.Call(Req(method, path));
    EXPECT_NE(r.status, 405) << method << " " << path;
    EXPECT_LT(r.status, 500) << method << " " << path << ": " << r.body;
    EXPECT_EQ(r.body.find("route without a handler"), std::string::npos);
  }
  EXPECT_EQ(f.Call(Req("PATCH", "/v1/maps/x")).status, 405);
  EXPECT_EQ(f.Call(Req("GET", "/v2/nothing")).status, 404);
}

}  // namespace
}  // namespace deltamap::api
