// The wire format of deltamapd's REST API: every JSON body the server reads
// or writes, as structs and their codec. The server (api/ handlers) encodes
// with these functions and the C++ clients (clients/) decode with them, so a
// field name lives in exactly one place; docs/openapi.yaml describes the
// same shapes and spec_test checks real responses of every route against it.
//
// Decoders are strict about types and lenient about absent optional fields
// (they keep the struct's defaults). A malformed body or a field of the
// wrong type is kInvalidArgument naming the field. Encoders never fail.
// Floats are written with float precision (about 9 significant digits).
// Pure functions; safe from any thread. nlohmann/json stays inside wire.cc.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "deltamap/api/map_types.h"
#include "deltamap/api/session_types.h"
#include "deltamap/base/status.h"
#include "deltamap/index/matrix.h"

namespace deltamap::api::wire {

// ---- Errors: {"error": {"code", "message", "request_id"[, "expected_seq"]}}.
struct ErrorBody {
  std::string code;  // StatusCodeName(), e.g. "NotFound"
  std::string message;
  std::string request_id;
  std::optional<uint64_t> expected_seq;  // on a session sequence gap
  // On a write sent to a replica group's follower: who takes it.
  std::optional<std::string> writer, writer_address;
};
std::string EncodeError(const ErrorBody& e);
Result<ErrorBody> DecodeError(std::string_view body);

// ---- Maps.
// PUT /v1/maps/{map} body, and "config" of a map status. "dim" is required;
// other fields default as MapConfig does. "flann" is an optional object
// {"branching", "iterations", "trees", "checks"}.
std::string EncodeMapConfig(const MapConfig& c);
Result<MapConfig> DecodeMapConfig(std::string_view body);

// GET /v1/maps/{map}; also the 200/201 answer of PUT /v1/maps/{map}.
std::string EncodeMapStatus(const MapStatus& s);
Result<MapStatus> DecodeMapStatus(std::string_view body);
// GET /v1/maps: {"maps": [status, ...]}.
std::string EncodeMapList(const std::vector<MapStatus>& maps);
Result<std::vector<MapStatus>> DecodeMapList(std::string_view body);
// GET /v1/maps/{map}/traverses: {"traverses": [...]}.
std::string EncodeTraverseList(const std::vector<TraverseInfo>& traverses);

// ---- Uploads.
// POST .../chunks answer.
std::string EncodeChunkAck(const ChunkResult& r);
// 202 answer of a whole-traverse PUT, a commit and a traverse deletion.
struct BuildAccepted {
  std::string map, traverse;
  std::optional<uint64_t> frames;  // frames received (whole-traverse PUT only)
  std::string state = "building";
  uint64_t queued = 0;  // builds ahead of this one
};
std::string EncodeBuildAccepted(const BuildAccepted& b);

// ---- Sessions.
// POST /v1/maps/{map}/sessions body; an empty body is all defaults.
std::string EncodeSessionOptions(const SessionOptions& o);
Result<SessionOptions> DecodeSessionOptions(std::string_view body);
// Its 201 answer: session_id, expires_in_s, map, generation, search.
std::string EncodeSessionOpened(const SessionInfo& s);
Result<SessionInfo> DecodeSessionOpened(std::string_view body);
// GET /v1/sessions/{id}.
std::string EncodeSessionState(const SessionInfo& s);
// {"sessions": [SessionState...]} (GET /v1/sessions).
std::string EncodeSessionList(const std::vector<SessionInfo>& sessions);
// {"session_id", "next_seq", "trace": [{seq, centre, traverse, frame, status,
// confidence, accepted, revised}...]}; traverse: an index into the map's
// traverses, -1 (and frame -1) without a match.
std::string EncodeTrace(const SessionInfo& s, const std::vector<FrameAnswer>& trace);
// {"map", "traverse", "positions": [[x, y]...]} of frames x 2 values.
std::string EncodePositions(std::string_view map, std::string_view traverse, const std::vector<double>& xy);

// ---- Frame answers: {"frames": [frame, ...]} of a session batch and of a
// batch match, one FrameAnswer (session_types.h) each. A frame: seq, status,
// centre, match (null or {traverse: its name, frame, score,
// single_frame_score, ratio, position}), current_frame_estimate (null
// without a match); with a method: method, confidence, accepted, velocity
// and (a revision) revised; "reason" when a failure left it without a
// match; "ranked" for ranked batch matches. Decoded answers have traverse
// -1 (the wire carries the traverse's name).
std::string EncodeFrames(const std::vector<FrameAnswer>& frames);
// The same through a JSON tree (the reference the tests hold EncodeFrames to).
std::string EncodeFramesTree(const std::vector<FrameAnswer>& frames);
Result<std::vector<FrameAnswer>> DecodeFrames(std::string_view body);

// A JSON descriptor body: {"<key>": [[...], ...], "seq": N}. `dim` 0 takes
// any width (then every row must match row 0); otherwise a different width
// is kUnprocessable. *seq is set when the body has "seq".
Result<index::Matrix> DecodeDescriptorsJson(std::string_view body, const char* key, uint32_t dim,
                                            std::optional<uint64_t>* seq);

// A JSON body indented for people (the body itself if it is not JSON).
std::string PrettyJson(std::string_view body);

// ---- Small answers.
// {"<key>": "<value>"}, e.g. {"deleted": "summer"}, {"closed": "m~node~..."}.
std::string EncodeNamed(std::string_view key, std::string_view value);
// {"map": m, "traverse": t}: the answer of a positions upload.
std::string EncodeMapTraverse(std::string_view map, std::string_view traverse);
// GET /livez {"status": "ok"}; GET /version {"version", "api"}.
std::string EncodeLiveness();
std::string EncodeVersion(std::string_view version);
// GET /readyz: {"status": "ready"|"degraded"|"loading"|"shutting_down"|..., "maps": {name: state}}
// and, when there is one, "reason".
std::string EncodeReadiness(std::string_view status, const std::vector<std::pair<std::string, std::string>>& maps,
                            std::string_view reason = {});

}  // namespace deltamap::api::wire
