// RestApi::Estimate: what a heavy request will cost, decided before its
// body is parsed.
#include <algorithm>
#include <cstdlib>

#include "deltamap/api/rest.h"
#include "deltamap/index/npy.h"
#include "router.h"

namespace deltamap::api {
namespace {

// Bytes per query frame besides its descriptor: its answer (FrameAnswer,
// its JSON or .npy row, the trace-free batch path), measured in
// docs/reliability.md ("Memory you can count").
constexpr uint64_t kAnswerBytes = 640;

// Frames of a descriptor body: exact for .npy and X-Shape bodies; for JSON
// the '[' that open rows (all but the outer one), at most one row per two
// bytes per value (a number and its separator).
uint64_t FramesOf(const HttpRequest& req, uint32_t dim, bool* json) {
  *json = false;
  if (index::LooksLikeNpy(req.body)) {
    auto h = index::ParseNpyHeader(req.body);
    return h.ok() && !h->shape.empty() ? h->shape[0] : 0;
  }
  const std::string shape = req.header("x-shape");
  if (!shape.empty()) return std::strtoull(shape.c_str(), nullptr, 10);
  *json = true;
  const uint64_t brackets = static_cast<uint64_t>(std::count(req.body.begin(), req.body.end(), '['));
  return std::min<uint64_t>(brackets > 0 ? brackets - 1 : 0, req.body.size() / (2 * std::max<uint64_t>(dim, 1)) + 1);
}

uint64_t QueryU64(const HttpRequest& req, const char* name, uint64_t fallback) {
  auto it = req.query.find(name);
  return it == req.query.end() ? fallback : std::strtoull(it->second.c_str(), nullptr, 10);
}

}  // namespace

WorkEstimate RestApi::Estimate(const HttpRequest& req) const {
  WorkEstimate e;
  const RouteMatch m = FindRoute(req.method, req.path);
  if (!m.route || m.route->lane != Lane::kHeavy || !m.params.count("map")) return e;
  const auto snap = store_.Snapshot(m.params.at("map"));
  if (!snap || !snap->index) return e;
  const uint64_t dim = snap->config.dim, stored = snap->stored_dim;
  bool json = false;
  e.frames = FramesOf(req, snap->config.dim, &json);
  e.map_rows = snap->rows();
  const bool distances = m.route->tmpl.find("/distances") != std::string::npos;
  e.candidates = distances ? e.map_rows : std::min<uint64_t>(QueryU64(req, "candidates", 10), 1000);
  // The body, its frames parsed (and a JSON body's DOM, 16 bytes a number),
  // the encoded query (vectors and deltas), the candidate lists (or the
  // distance matrix and its .npy), and each frame's answer.
  uint64_t per_frame = dim * 4 + stored * 8 + kAnswerBytes + (json ? dim * 16 : 0);
  per_frame += distances ? e.map_rows * 8 : e.candidates * (req.query.count("ranked") ? 24 : 16);
  e.peak_bytes = req.body.size() + e.frames * per_frame + e.map_rows * 64;
  e.work = static_cast<double>(e.frames) * static_cast<double>(e.candidates) * static_cast<double>(e.map_rows);
  return e;
}

}  // namespace deltamap::api
