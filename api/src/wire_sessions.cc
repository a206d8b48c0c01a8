// The session part of the wire codec: session options, the open answer
// and the session state (wire.h declares them).
#include <limits>
#include <string>

#include "deltamap/api/wire.h"
#include "wire_json.h"

namespace deltamap::api::wire {
namespace {

constexpr int64_t kIntMax = std::numeric_limits<int32_t>::max();
constexpr int64_t kIntMin = std::numeric_limits<int32_t>::min();

}  // namespace

std::string EncodeSessionOptions(const SessionOptions& o) {
  return Dump(OJson{{"seqmatch_length", o.seqmatch_length},
                    {"candidates", o.candidates},
                    {"max_ratio", o.max_ratio},
                    {"search", SearchModeName(o.search)},
                    {"track_window", o.track_window},
                    {"global_every", o.global_every},
                    {"global_checks", o.global_checks},
                    {"search_checks", o.search_checks},
                    {"track_max_ratio", o.track_max_ratio},
                    {"sequence", o.sequence ? OJson(SequenceMethodName(*o.sequence)) : OJson()},
                    {"min_confidence", o.min_confidence},
                    {"lag", o.lag},
                    {"velocities", o.velocities}});
}

Result<SessionOptions> DecodeSessionOptions(std::string_view body) {
  SessionOptions o;
  if (body.empty()) return o;
  DELTAMAP_ASSIGN_OR_RETURN(Json j, ParseObject(body));
  std::string search = SearchModeName(o.search);
  DELTAMAP_RETURN_IF_ERROR(ReadIntAs(j, "seqmatch_length", kIntMin, kIntMax, &o.seqmatch_length));
  DELTAMAP_RETURN_IF_ERROR(ReadIntAs(j, "candidates", kIntMin, kIntMax, &o.candidates));
  DELTAMAP_RETURN_IF_ERROR(ReadFloat(j, "max_ratio", &o.max_ratio));
  DELTAMAP_RETURN_IF_ERROR(ReadString(j, "search", &search));
  DELTAMAP_ASSIGN_OR_RETURN(o.search, ParseSearchMode(search));
  DELTAMAP_RETURN_IF_ERROR(ReadIntAs(j, "track_window", kIntMin, kIntMax, &o.track_window));
  DELTAMAP_RETURN_IF_ERROR(ReadIntAs(j, "global_every", kIntMin, kIntMax, &o.global_every));
  DELTAMAP_RETURN_IF_ERROR(ReadIntAs(j, "global_checks", kIntMin, kIntMax, &o.global_checks));
  DELTAMAP_RETURN_IF_ERROR(ReadIntAs(j, "search_checks", kIntMin, kIntMax, &o.search_checks));
  DELTAMAP_RETURN_IF_ERROR(ReadFloat(j, "track_max_ratio", &o.track_max_ratio));
  if (j.contains("sequence") && !j["sequence"].is_null()) {
    std::string seq;
    DELTAMAP_RETURN_IF_ERROR(ReadString(j, "sequence", &seq));
    DELTAMAP_ASSIGN_OR_RETURN(o.sequence, ParseSequenceMethod(seq));
  }
  DELTAMAP_RETURN_IF_ERROR(ReadFloat(j, "min_confidence", &o.min_confidence));
  DELTAMAP_RETURN_IF_ERROR(ReadIntAs(j, "lag", kIntMin, kIntMax, &o.lag));
  if (j.contains("velocities")) {
    const Json& v = j["velocities"];
    if (!v.is_array() || v.size() > kMaxSessionVelocities) {
      return Status::InvalidArgument("'velocities' must be an array of at most " +
                                     std::to_string(kMaxSessionVelocities) + " numbers");
    }
    for (const Json& x : v) {
      if (!x.is_number()) return Status::InvalidArgument("'velocities' must hold numbers");
      o.velocities.push_back(x.get<double>());
    }
  }
  return o;
}

std::string EncodeSessionOpened(const SessionInfo& s) {
  return Dump(OJson{{"session_id", s.id},
                    {"expires_in_s", static_cast<float>(s.expires_in_s)},
                    {"map", s.map},
                    {"generation", s.generation},
                    {"search", SearchModeName(s.search)},
                    {"memory_bytes", s.memory_bytes}});
}

Result<SessionInfo> DecodeSessionOpened(std::string_view body) {
  DELTAMAP_ASSIGN_OR_RETURN(Json j, ParseObject(body));
  SessionInfo s;
  float expires = 0;
  std::string search = SearchModeName(s.search);
  DELTAMAP_RETURN_IF_ERROR(ReadString(j, "session_id", &s.id));
  if (s.id.empty()) return Status::InvalidArgument("no 'session_id'");
  DELTAMAP_RETURN_IF_ERROR(ReadFloat(j, "expires_in_s", &expires));
  DELTAMAP_RETURN_IF_ERROR(ReadString(j, "map", &s.map));
  DELTAMAP_RETURN_IF_ERROR(ReadUint(j, "generation", &s.generation));
  DELTAMAP_RETURN_IF_ERROR(ReadString(j, "search", &search));
  DELTAMAP_ASSIGN_OR_RETURN(s.search, ParseSearchMode(search));
  DELTAMAP_RETURN_IF_ERROR(ReadUint(j, "memory_bytes", &s.memory_bytes));
  s.expires_in_s = expires;
  return s;
}

namespace {

OJson SessionStateJson(const SessionInfo& s) {
  return OJson{{"session_id", s.id},
               {"map", s.map},
               {"generation", s.generation},
               {"next_seq", s.next_seq},
               {"expires_in_s", static_cast<float>(s.expires_in_s)},
               {"search", SearchModeName(s.search)},
               {"tracking", s.tracking},
               {"global_searches", s.global_searches},
               {"local_searches", s.local_searches},
               {"memory_bytes", s.memory_bytes}};
}

}  // namespace

std::string EncodeSessionState(const SessionInfo& s) { return Dump(SessionStateJson(s)); }

std::string EncodeSessionList(const std::vector<SessionInfo>& sessions) {
  OJson list = OJson::array();
  for (const SessionInfo& s : sessions) list.push_back(SessionStateJson(s));
  return Dump(OJson{{"sessions", list}});
}

std::string EncodePositions(std::string_view map, std::string_view traverse, const std::vector<double>& xy) {
  OJson rows = OJson::array();
  for (size_t i = 0; i + 1 < xy.size(); i += 2) rows.push_back({xy[i], xy[i + 1]});
  return Dump(OJson{{"map", map}, {"traverse", traverse}, {"positions", rows}});
}

}  // namespace deltamap::api::wire
