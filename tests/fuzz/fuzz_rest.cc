// libFuzzer target: the whole request path. RestApi on a real store in a
// temp directory with one small ready map "m" (dim 8), an admin key "a" and
// a vehicle key "v". Input: "METHOD TARGET" on the first line, then
// "name: value" header lines, an empty line, and the body. Every answer must
// be a status in 200..599, never 500 (an unexpected exception), with a JSON
// body when it is an error; the process must survive.
#include <stdlib.h>
#include <unistd.h>

#include <cctype>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <memory>
#include <string>
#include <string_view>
#include <thread>

#include "deltamap/api/map_store.h"
#include "deltamap/api/rest.h"
#include "deltamap/api/session.h"
#include "deltamap/index/npy.h"
#include "deltamap/index/synthetic.h"

namespace {

using namespace deltamap;
using namespace deltamap::api;

struct World {
  std::unique_ptr<MapStore> store;
  std::unique_ptr<SessionManager> sessions;
  std::unique_ptr<RestApi> api;
  std::string reference_npy;
};

World* MakeWorld() {
  char tmpl[] = "/tmp/deltamap-fuzz-rest-XXXXXX";
  if (!mkdtemp(tmpl)) std::abort();
  auto* w = new World;
  MapStoreOptions so;
  so.path = tmpl;
  so.sync = false;
  w->store = std::move(MapStore::Open(so)).value();
  w->sessions = std::make_unique<SessionManager>(*w->store, SessionLimits{});
  RestOptions ro;
  ro.admin_key = "a";
  ro.vehicle_key = "v";
  ro.max_body_bytes = 1 << 20;
  ro.log_error = [](const std::string&, const std::string&) {};
  w->api = std::make_unique<RestApi>(*w->store, *w->sessions, ro);
  index::SyntheticOptions o;
  o.reference_frames = 60;
  o.dim = 8;
  o.seed = 7;
  w->reference_npy = index::EncodeNpy(index::MakeSyntheticPair(o).reference.view());
  return w;
}

HttpResponse Admin(World& w, const std::string& method, const std::string& path, std::string body) {
  HttpRequest r;
  r.method = method;
  r.path = path;
  r.body = std::move(body);
  r.headers["authorization"] = "Bearer a";
  r.headers["content-type"] = "application/x-npy";
  return w.api->Handle(r);
}

// Puts back the ready map "m" if an input deleted or broke it.
void EnsureReadyMap(World& w) {
  auto s = w.store->GetStatus("m");
  if (s.ok() && s->state == MapState::kReady) return;
  Admin(w, "DELETE", "/v1/maps/m", "");
  Admin(w, "PUT", "/v1/maps/m", R"({"dim": 8, "delta_length": 4, "pca_components": 4})");
  Admin(w, "PUT", "/v1/maps/m/traverses/ref", w.reference_npy);
  for (int i = 0; i < 2000; ++i) {
    s = w.store->GetStatus("m");
    if (s.ok() && s->state == MapState::kReady) return;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
}

std::string_view NextLine(std::string_view* in) {
  const size_t nl = in->find('\n');
  std::string_view line = in->substr(0, nl);
  in->remove_prefix(nl == std::string_view::npos ? in->size() : nl + 1);
  return line;
}

void ParseQuery(std::string_view q, HttpRequest* r) {
  while (!q.empty()) {
    const size_t amp = q.find('&');
    const std::string_view kv = q.substr(0, amp);
    const size_t eq = kv.find('=');
    r->query[std::string(kv.substr(0, eq))] = eq == std::string_view::npos ? "" : std::string(kv.substr(eq + 1));
    q.remove_prefix(amp == std::string_view::npos ? q.size() : amp + 1);
  }
}

HttpRequest ParseInput(std::string_view in) {
  HttpRequest r;
  r.request_id = "fuzz";
  const std::string_view first = NextLine(&in);
  const size_t sp = first.find(' ');
  r.method = std::string(first.substr(0, sp));
  std::string_view target = sp == std::string_view::npos ? std::string_view() : first.substr(sp + 1);
  const size_t qm = target.find('?');
  r.path = std::string(target.substr(0, qm));
  if (qm != std::string_view::npos) ParseQuery(target.substr(qm + 1), &r);
  for (std::string_view line = NextLine(&in); !line.empty(); line = NextLine(&in)) {
    const size_t colon = line.find(':');
    std::string name(line.substr(0, colon));
    for (char& ch : name) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
    std::string_view value = colon == std::string_view::npos ? std::string_view() : line.substr(colon + 1);
    while (!value.empty() && value.front() == ' ') value.remove_prefix(1);
    r.headers[name] = std::string(value);
  }
  r.body = std::string(in);
  return r;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static World* world = MakeWorld();
  EnsureReadyMap(*world);
  const HttpRequest req = ParseInput(std::string_view(reinterpret_cast<const char*>(data), size));
  const HttpResponse res = world->api->Handle(req);
  if (res.status < 200 || res.status > 599) std::abort();
  if (res.status == 500) std::abort();  // an exception no handler expected: a bug
  if (res.status >= 400 && (res.body.empty() || res.body[0] != '{')) std::abort();
  return 0;
}
