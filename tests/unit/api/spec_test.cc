// docs/openapi.yaml against the server: the router and the spec list the
// same routes, every operation has a unique operationId, and real answers of
// every route (successes and errors, driven through RestApi::Handle on a real
// store) match the response schema the spec gives for their status: field
// names, types, required fields, enums, and no field the spec does not list.
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <set>
#include <thread>

#include "deltamap/api/rest.h"
#include "deltamap/index/npy.h"
#include "fake_group.h"
#include "rest_test_util.h"

namespace deltamap::api {
namespace {

using nlohmann::json;
using testing::Pair;
using testing::TempDir;

const YAML::Node& Spec() {
  static const YAML::Node spec = YAML::LoadFile(DELTAMAP_OPENAPI);  // read-only from here on
  return spec;
}

std::string Upper(std::string s) {
  for (char& c : s) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return s;
}

// The node at "a/b/c" under `at`. (yaml-cpp's Node::operator= assigns into
// the tree it refers to, so nodes here are only ever copy-constructed.)
YAML::Node Lookup(const YAML::Node& at, const std::string& path) {
  const size_t slash = path.find('/');
  const YAML::Node next = at[path.substr(0, slash)];
  return slash == std::string::npos ? next : Lookup(next, path.substr(slash + 1));
}

// Follows "$ref": "#/..." until a node without one.
YAML::Node Resolve(const YAML::Node& n) {
  if (n.IsMap() && n["$ref"]) return Resolve(Lookup(Spec(), n["$ref"].as<std::string>().substr(2)));
  return n;
}

// The spec's response for a status, else its default, else an invalid node.
YAML::Node ResponseFor(const YAML::Node& op, int status) {
  const YAML::Node exact = op["responses"][std::to_string(status)];
  return Resolve(exact ? exact : op["responses"]["default"]);
}

bool TypeFits(const std::string& type, const json& v) {
  if (type == "object") return v.is_object();
  if (type == "array") return v.is_array();
  if (type == "string") return v.is_string();
  if (type == "integer") return v.is_number_integer();
  if (type == "number") return v.is_number();
  if (type == "boolean") return v.is_boolean();
  return false;
}

// Appends a line per mismatch of `v` against `schema` at `path`.
void Validate(const YAML::Node& node, const json& v, const std::string& path, std::vector<std::string>* errs) {
  const YAML::Node schema = Resolve(node);
  if (v.is_null()) {
    if (!(schema["nullable"] && schema["nullable"].as<bool>())) errs->push_back(path + ": null but not nullable");
    return;
  }
  if (schema["allOf"]) {
    for (const auto& s : schema["allOf"]) Validate(s, v, path, errs);
  }
  if (schema["type"] && !TypeFits(schema["type"].as<std::string>(), v)) {
    errs->push_back(path + ": " + v.dump() + " is not of type " + schema["type"].as<std::string>());
    return;
  }
  if (schema["enum"] && v.is_string()) {
    bool found = false;
    for (const auto& e : schema["enum"]) found |= e.as<std::string>() == v.get<std::string>();
    if (!found) errs->push_back(path + ": " + v.dump() + " is not in the enum");
  }
  if (v.is_array() && schema["items"]) {
    for (size_t i = 0; i < v.size(); ++i) Validate(schema["items"], v[i], path + "[" + std::to_string(i) + "]", errs);
  }
  if (!v.is_object()) return;
  const YAML::Node props = schema["properties"];
  if (schema["required"]) {
    for (const auto& r : schema["required"]) {
      if (!v.contains(r.as<std::string>())) errs->push_back(path + ": required '" + r.as<std::string>() + "' missing");
    }
  }
  const YAML::Node extra = schema["additionalProperties"];
  for (auto it = v.begin(); it != v.end(); ++it) {
    if (props && props[it.key()]) {
      Validate(props[it.key()], it.value(), path + "." + it.key(), errs);
    } else if (extra && extra.IsMap()) {
      Validate(extra, it.value(), path + "." + it.key(), errs);
    } else if (extra && extra.IsScalar() && !extra.as<bool>()) {
      errs->push_back(path + ": '" + it.key() + "' is not in the spec");
    }
  }
}

struct Seen {
  std::string method, tmpl;
  int status;
  std::string content_type, body;
};

// Validates one answer against the spec's response for its status.
void Check(const Seen& s, std::vector<std::string>* errs) {
  std::string method = s.method;
  for (char& c : method) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  const YAML::Node op = Spec()["paths"][s.tmpl][method];
  const std::string where = s.method + " " + s.tmpl + " " + std::to_string(s.status);
  if (!op) return errs->push_back(where + ": no such operation in the spec");
  const YAML::Node resp = ResponseFor(op, s.status);
  if (!resp) return errs->push_back(where + ": status not in the spec");
  const std::string ct = s.content_type.substr(0, s.content_type.find(';'));
  const YAML::Node content = resp["content"];
  if (!content || !content[ct]) return errs->push_back(where + ": content type " + ct + " not in the spec");
  if (ct != "application/json") return;
  const json body = json::parse(s.body, nullptr, false);
  if (body.is_discarded()) return errs->push_back(where + ": body is not JSON");
  if (!content[ct]["schema"]) return errs->push_back(where + ": no schema for the JSON answer");
  Validate(content[ct]["schema"], body, where + " $", errs);
}

class SpecDriver {
 public:
  explicit SpecDriver(GroupView* group = nullptr) {
    MapStoreOptions so;
    so.path = dir_.path();
    store_ = std::move(MapStore::Open(so)).value();
    sessions_ = std::make_unique<SessionManager>(*store_, SessionLimits{});
    RestOptions ro;
    ro.backup_dir = dir_.path("backups");
    ro.group = group;
    if (group) ro.degraded = [] { return std::string("backups have failed for 700 s: disk full"); };
    api_ = std::make_unique<RestApi>(*store_, *sessions_, ro);
  }
  json Call(const std::string& method, const std::string& path, std::string body = "",
            std::map<std::string, std::string> query = {}, std::map<std::string, std::string> headers = {}) {
    const HttpResponse res =
        api_->Handle(testing::Req(method, path, std::move(body), std::move(query), std::move(headers)));
    seen_.push_back({method, RestApi::RouteOf(method, path), res.status, res.content_type, res.body});
    return json::parse(res.body, nullptr, false);
  }
  void WaitReady(const std::string& map) {
    for (int i = 0; i < 1000; ++i) {
      const json s = Call("GET", "/v1/maps/" + map);
      if (s.value("state", "") == "ready" && s.value("builds_queued", 1) == 0) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    FAIL() << map << " never became ready";
  }
  const std::vector<Seen>& seen() const { return seen_; }

 private:
  TempDir dir_;
  std::unique_ptr<MapStore> store_;
  std::unique_ptr<SessionManager> sessions_;
  std::unique_ptr<RestApi> api_;
  std::vector<Seen> seen_;
};

// Every route, in the order a user meets them, with some errors on the way.
void DriveEveryRoute(SpecDriver& d) {
  const auto pair = Pair(300, 16, 5);
  const std::string npy = index::EncodeNpy(pair.reference.view());
  d.Call("GET", "/livez");
  d.Call("GET", "/version");
  d.Call("GET", "/metrics");
  d.Call("GET", "/v1/maps/none");                                      // 404
  d.Call("PUT", "/v1/maps/m", R"({"dim": 16, "delta_length": 4.5})");  // 400
  d.Call("PUT", "/v1/maps/m", R"({"dim": 16, "delta_length": 4, "pca_components": 8})");
  d.Call("PUT", "/v1/maps/m", R"({"dim": 16, "delta_length": 4, "pca_components": 8})");  // 200: exists
  d.Call("POST", "/v1/maps/m/traverses/ref/chunks", index::EncodeNpy(pair.reference.view().Slice(0, 100)),
         {{"offset", "0"}});
  d.Call("POST", "/v1/maps/m/traverses/ref/chunks", index::EncodeNpy(pair.reference.view().Slice(100, 200)),
         {{"offset", "100"}});
  d.Call("GET", "/readyz");
  d.Call("POST", "/v1/maps/m/traverses/ref/commit");
  d.WaitReady("m");
  d.Call("POST", "/v1/maps/m/traverses/ref/commit");  // 409: committed
  d.Call("PUT", "/v1/maps/m/traverses/second", index::EncodeNpy(pair.query.view()));
  d.WaitReady("m");
  d.Call("PUT", "/v1/maps/m/traverses/ref/positions", index::EncodeNpyDoubles(pair.reference_xy, 300, 2));
  d.Call("GET", "/v1/maps");
  d.Call("GET", "/v1/maps/m/traverses");
  d.Call("POST", "/v1/maps/m/match", index::EncodeNpy(pair.query.view()), {{"ranked", "1"}});
  d.Call("POST", "/v1/maps/m/match", index::EncodeNpy(pair.query.view()), {}, {{"accept", "application/x-npy"}});
  d.Call("POST", "/v1/maps/m/distances", index::EncodeNpy(pair.query.view()));
  d.Call("POST", "/v1/maps/m/match", "[[1]]", {}, {{"content-type", "text/plain"}});  // 415
  const json open = d.Call("POST", "/v1/maps/m/sessions", R"({"search": "global"})");
  const std::string id = open.value("session_id", "");
  const std::string frames = "/v1/sessions/" + id + "/frames";
  d.Call("POST", frames, index::EncodeNpy(pair.query.view().Slice(0, 10)), {{"seq", "0"}});
  d.Call("POST", frames, index::EncodeNpy(pair.query.view().Slice(10, 10)), {{"seq", "30"}});  // 409 + expected_seq
  d.Call("POST", frames, index::EncodeNpy(pair.query.view().Slice(10, 10)), {{"seq", "10"}});
  d.Call("GET", "/v1/sessions/" + id);
  d.Call("GET", "/v1/sessions");
  d.Call("GET", "/v1/sessions/" + id + "/trace", "", {{"since", "5"}});
  // The raw stage's answers and a raw batch match are in the spec too.
  const json raw = d.Call("POST", "/v1/maps/m/sessions", R"({"sequence": "raw"})");
  const json raw_frames = d.Call("POST", "/v1/sessions/" + raw.value("session_id", "") + "/frames",
                                 index::EncodeNpy(pair.query.view().Slice(0, 10)), {{"seq", "0"}});
  EXPECT_EQ(raw_frames["frames"][9].value("method", ""), "raw") << raw_frames.dump();
  d.Call("POST", "/v1/maps/m/match", index::EncodeNpy(pair.query.view()), {{"sequence", "raw"}});
  d.Call("POST", "/v1/admin/backups");
  d.Call("GET", "/v1/admin/backups");
  d.Call("GET", "/v1/admin/backup-files");
  d.Call("GET", "/v1/admin/backup-file", "", {{"path", "manifests/1.json"}, {"length", "64"}});
  d.Call("GET", "/v1/admin/backup-file", "", {{"path", "../etc/passwd"}});  // 400
  d.Call("PUT", "/v1/admin/drain");
  d.Call("GET", "/readyz");  // 503 draining
  d.Call("DELETE", "/v1/admin/drain");
  d.Call("GET", "/v1/maps/m/traverses/ref/positions");
  d.Call("GET", "/v1/maps/m/traverses/second/positions");  // 404: none
  d.Call("DELETE", "/v1/sessions/" + id);
  d.Call("GET", "/v1/sessions/" + id);  // 404
  d.Call("POST", "/v1/maps/m/traverses/staged/chunks", index::EncodeNpy(pair.query.view().Slice(0, 20)),
         {{"offset", "0"}});
  d.Call("DELETE", "/v1/maps/m/traverses/staged");  // 200: staged only
  d.Call("DELETE", "/v1/maps/m/traverses/second");  // 202: rebuild
  d.WaitReady("m");
  d.Call("DELETE", "/v1/maps/m");
}

TEST(SpecTest, RouterAndOpenApiListTheSameRoutesWithUniqueOperationIds) {
  std::set<std::string> spec, ids;
  for (const auto& p : Spec()["paths"]) {
    for (const auto& m : p.second) {
      const std::string method = m.first.as<std::string>();
      if (method == "parameters") continue;
      spec.insert(Upper(method) + " " + p.first.as<std::string>());
      ASSERT_TRUE(m.second["operationId"]) << method << " " << p.first.as<std::string>() << " has no operationId";
      EXPECT_TRUE(ids.insert(m.second["operationId"].as<std::string>()).second)
          << "operationId " << m.second["operationId"].as<std::string>() << " is used twice";
      EXPECT_TRUE(m.second["responses"]) << method << " " << p.first.as<std::string>() << " has no responses";
    }
  }
  ASSERT_FALSE(spec.empty()) << "could not read " << DELTAMAP_OPENAPI;
  std::set<std::string> router;
  for (const auto& [m, p] : RestApi::Routes()) router.insert(m + " " + p);
  for (const auto& r : router) EXPECT_TRUE(spec.count(r)) << r << " is served but not in docs/openapi.yaml";
  for (const auto& r : spec) EXPECT_TRUE(router.count(r)) << r << " is in docs/openapi.yaml but not served";
}

// A replica group member's answers: its view, a write refused naming the
// writer, a map's replicas, a degraded readiness.
void DriveAGroupMember(SpecDriver& d, testing::FakeGroup& g) {
  d.Call("GET", "/v1/admin/group");
  d.Call("PUT", "/v1/maps/g", R"({"dim": 16})");  // 409: not the writer
  g.writer = true;
  d.Call("PUT", "/v1/maps/g", R"({"dim": 16})");
  d.Call("GET", "/v1/maps/g");
  d.Call("GET", "/readyz");  // 200 degraded
}

TEST(SpecTest, RealAnswersOfEveryRouteMatchTheirSchemas) {
  SpecDriver d;
  DriveEveryRoute(d);
  testing::FakeGroup group;
  SpecDriver member(&group);
  DriveAGroupMember(member, group);
  std::vector<Seen> seen = d.seen();
  seen.insert(seen.end(), member.seen().begin(), member.seen().end());
  std::vector<std::string> errs;
  std::set<std::string> ok_routes, statuses;
  for (const auto& s : seen) {
    try {
      Check(s, &errs);
    } catch (const std::exception& e) {
      errs.push_back(s.method + " " + s.tmpl + " " + std::to_string(s.status) +
                     ": the spec could not be read: " + e.what());
    }
    if (s.status < 300) ok_routes.insert(s.method + " " + s.tmpl);
    statuses.insert(std::to_string(s.status));
  }
  for (const auto& e : errs) ADD_FAILURE() << e;
  // Every route answered successfully at least once (except /metrics, which
  // deltamapd serves before the API), and the errors were exercised too.
  for (const auto& [m, p] : RestApi::Routes()) {
    if (p == "/metrics") continue;
    EXPECT_TRUE(ok_routes.count(m + " " + p)) << m << " " << p << " never answered 2xx in the drive";
  }
  for (const char* st : {"200", "201", "202", "400", "404", "409", "415"}) EXPECT_TRUE(statuses.count(st)) << st;
}

TEST(SpecTest, AnUnlistedFieldFailsTheValidator) {
  // The validator itself: a field the spec does not list, a wrong type and a
  // missing required field are each caught.
  std::vector<std::string> errs;
  Validate(Spec()["components"]["schemas"]["ChunkAck"],
           json::parse(R"({"offset": 0, "rows": "ten", "duplicate": false, "surprise": 1})"), "$", &errs);
  ASSERT_EQ(errs.size(), 3u);
  EXPECT_NE(errs[0].find("contiguous"), std::string::npos) << errs[0];
  EXPECT_NE(errs[1].find("rows"), std::string::npos) << errs[1];
  EXPECT_NE(errs[2].find("surprise"), std::string::npos) << errs[2];
}

}  // namespace
}  // namespace deltamap::api
