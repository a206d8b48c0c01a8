// A RestApi on a real store in a temp dir, and request helpers, for the
// REST tests.
#pragma once

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <map>
#include <memory>
#include <string>
#include <thread>

#include "deltamap/api/rest.h"
#include "deltamap/index/npy.h"
#include "store_test_util.h"

namespace deltamap::api::testing {

using nlohmann::json;

inline HttpRequest Req(const std::string& method, const std::string& path, std::string body = "",
                       std::map<std::string, std::string> query = {}, std::map<std::string, std::string> headers = {}) {
  HttpRequest r;
  r.method = method;
  r.path = path;
  r.body = std::move(body);
  r.query = std::move(query);
  r.headers = std::move(headers);
  r.request_id = "req-1";
  return r;
}

inline json Body(const HttpResponse& r) { return json::parse(r.body, nullptr, false); }

struct Fixture {
  TempDir dir;
  std::unique_ptr<MapStore> store;
  std::unique_ptr<SessionManager> sessions;
  std::unique_ptr<RestApi> api;
  index::SyntheticPair pair = Pair(800, 32, 41);
  explicit Fixture(RestOptions o = {}) {
    MapStoreOptions so;
    so.path = dir.path();
    store = std::move(MapStore::Open(so)).value();
    sessions = std::make_unique<SessionManager>(*store, SessionLimits{});
    api = std::make_unique<RestApi>(*store, *sessions, o);
  }
  HttpResponse Call(const HttpRequest& r) { return api->Handle(r); }
  void WaitReady(const std::string& map) {
    for (int i = 0; i < 600; ++i) {
      auto s = store->GetStatus(map);
      if (s.ok() && s->state == MapState::kReady) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    FAIL() << "map " << map << " never became ready";
  }
  void CreateAndUpload() {
    auto c = Call(Req("PUT", "/v1/maps/m", R"({"dim": 32, "delta_length": 8, "pca_components": 16})"));
    ASSERT_EQ(c.status, 201) << c.body;
    auto u = Call(Req("PUT", "/v1/maps/m/traverses/ref", index::EncodeNpy(pair.reference.view()), {},
                      {{"content-type", "application/x-npy"}}));
    ASSERT_EQ(u.status, 202) << u.body;
    WaitReady("m");
  }
};

inline std::map<std::string, std::string> Bearer(const std::string& key) {
  return {{"authorization", "Bearer " + key}};
}

}  // namespace deltamap::api::testing
