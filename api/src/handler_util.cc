#include "handler_util.h"

#include <cstdio>

#include "deltamap/api/wire.h"
#include "deltamap/index/npy.h"

namespace deltamap::api {

HttpResponse JsonResponse(int status, std::string body) {
  HttpResponse r;
  r.status = status;
  r.body = std::move(body);
  return r;
}

HttpResponse Fail(const Call& c, const Status& s, int http_status) { return ErrorResponse(s, c.rid(), http_status); }

bool QueryFlag(const HttpRequest& req, const std::string& name) {
  const auto it = req.query.find(name);
  return it != req.query.end() && it->second != "0" && it->second != "false";
}

Result<uint64_t> QueryInt(const HttpRequest& req, const std::string& name, bool required, uint64_t fallback) {
  auto it = req.query.find(name);
  if (it == req.query.end()) {
    if (required) return Status::InvalidArgument("query parameter '" + name + "' is required");
    return fallback;
  }
  const std::string& v = it->second;
  if (v.empty() || v.size() > 19 || v.find_first_not_of("0123456789") != std::string::npos) {
    return Status::InvalidArgument("query parameter '" + name + "' must be a non-negative integer, got '" + v + "'");
  }
  return static_cast<uint64_t>(std::stoull(v));
}

namespace {

Status CheckDim(uint32_t want, size_t got, const char* what) {
  if (want && got != want) {
    return Status::Unprocessable("dimension mismatch: expected " + std::to_string(want) + " columns, " + what +
                                 " has " + std::to_string(got));
  }
  return Status::Ok();
}

// One decimal field of X-Shape: 1-10 digits, no sign, no leading zero.
bool ParseShapeField(std::string_view f, uint64_t* out) {
  if (f.empty() || f.size() > 10 || f[0] == '0') return false;
  uint64_t v = 0;
  for (char c : f) {
    if (c < '0' || c > '9') return false;
    v = v * 10 + static_cast<uint64_t>(c - '0');
  }
  *out = v;
  return true;
}

// X-Shape is exactly "N,D" with positive decimal N and D.
Status ParseShape(const std::string& shape, uint64_t* n, uint64_t* d) {
  const size_t comma = shape.find(',');
  if (comma == std::string::npos || !ParseShapeField(std::string_view(shape).substr(0, comma), n) ||
      !ParseShapeField(std::string_view(shape).substr(comma + 1), d)) {
    return Status::InvalidArgument("X-Shape must be 'N,D' (two positive integers), got '" + shape + "'");
  }
  return Status::Ok();
}

// Raw values with X-Shape: N,D and X-Dtype (so a shell script can send the
// data part of any .npy it slices). The shape must account for the body
// exactly, so nothing is allocated beyond what the body holds.
Status ParseRawInto(const HttpRequest& req, const std::string& shape, uint32_t dim, index::Matrix* out) {
  uint64_t n = 0, d = 0;
  DELTAMAP_RETURN_IF_ERROR(ParseShape(shape, &n, &d));
  const std::string descr = req.header("x-dtype").empty() ? "<f4" : req.header("x-dtype");
  auto raw = index::RawArrayHeader(descr, n, d);
  if (!raw.ok())
    return Status(raw.status().code(), "X-Dtype '" + descr + "', X-Shape '" + shape + "': " + raw.status().message());
  const index::NpyHeader& h = *raw;
  // n <= 2^34 and d <= 2^34 (10 digits), item <= 8: the product fits in 128 bits; check it in 64.
  uint64_t need = 0;
  if (__builtin_mul_overflow(n, d, &need) || __builtin_mul_overflow(need, h.item_size, &need) ||
      req.body.size() != need) {
    return Status::InvalidArgument("raw body has " + std::to_string(req.body.size()) + " bytes, which X-Shape " +
                                   shape + " of " + h.descr + " does not account for exactly");
  }
  DELTAMAP_RETURN_IF_ERROR(CheckDim(dim, d, "X-Shape"));
  index::ConvertNpyRows(h, req.body.data(), n, out);
  return Status::Ok();
}

}  // namespace

Status ParseDescriptorsInto(const HttpRequest& req, uint32_t dim, index::Matrix* out, const char* key,
                            std::optional<uint64_t>* json_seq) {
  if (req.body.empty()) return Status::InvalidArgument("empty body: send .npy, JSON or raw float32 descriptors");
  if (index::LooksLikeNpy(req.body)) {
    DELTAMAP_RETURN_IF_ERROR(index::ParseNpyMatrixInto(req.body, index::NpyLimits{}, out));
    return CheckDim(dim, out->dim(), "the .npy");
  }
  const std::string shape = req.header("x-shape");
  if (!shape.empty()) return ParseRawInto(req, shape, dim, out);
  if (req.header("content-type").find("json") == std::string::npos && req.body[0] != '{') {
    return Status::Unsupported(
        "unsupported body: send .npy (application/x-npy or application/octet-stream), "
        "JSON (application/json) or raw float32 with an X-Shape header");
  }
  DELTAMAP_ASSIGN_OR_RETURN(*out, wire::DecodeDescriptorsJson(req.body, key, dim, json_seq));
  return Status::Ok();
}

Result<index::Matrix> ParseDescriptors(const HttpRequest& req, uint32_t dim, const char* key,
                                       std::optional<uint64_t>* json_seq) {
  index::Matrix m;
  DELTAMAP_RETURN_IF_ERROR(ParseDescriptorsInto(req, dim, &m, key, json_seq));
  return m;
}

Result<std::shared_ptr<const MapSnapshot>> ReadySnapshot(const MapStore& store, const std::string& map) {
  auto snap = store.Snapshot(map);
  if (snap) return snap;
  DELTAMAP_ASSIGN_OR_RETURN(MapStatus s, store.GetStatus(map));
  return Status::FailedPrecondition("map '" + map + "' is " + MapStateName(s.state) + ", not ready");
}

void ObserveFrames(const RestOptions& opts, MatchKind kind, const FrameOutcomes& frames, double seconds) {
  if (opts.observer) opts.observer->OnFrames(kind, frames, seconds);
}

FrameOutcomes CountOutcomes(const std::vector<FrameAnswer>& frames) {
  FrameOutcomes o;
  for (const FrameAnswer& f : frames) {
    if (f.revised) continue;
    switch (f.status) {
      case FrameStatus::kWarmingUp: ++o.warming_up; break;
      case FrameStatus::kStationary: ++o.stationary; break;
      case FrameStatus::kNoMatch: ++o.no_match; break;
      case FrameStatus::kMatched: ++(f.accepted ? o.matched : o.low_confidence); break;
    }
  }
  return o;
}

}  // namespace deltamap::api
