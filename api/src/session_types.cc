#include "deltamap/api/session_types.h"

#include <string>

namespace deltamap::api {

const char* FrameStatusName(FrameStatus s) {
  switch (s) {
    case FrameStatus::kWarmingUp: return "warming_up";
    case FrameStatus::kMatched: return "matched";
    case FrameStatus::kNoMatch: return "no_match";
    case FrameStatus::kStationary: return "stationary";
  }
  return "?";
}

Result<FrameStatus> ParseFrameStatus(const std::string& s) {
  for (FrameStatus f : {FrameStatus::kWarmingUp, FrameStatus::kMatched, FrameStatus::kNoMatch, FrameStatus::kStationary}) {
    if (s == FrameStatusName(f)) return f;
  }
  return Status::InvalidArgument("unknown frame status \"" + s + "\"");
}

const char* SearchModeName(SearchMode m) {
  switch (m) {
    case SearchMode::kAuto: return "auto";
    case SearchMode::kGlobal: return "global";
    case SearchMode::kTracking: return "tracking";
  }
  return "?";
}

Result<SearchMode> ParseSearchMode(const std::string& s) {
  if (s == "auto") return SearchMode::kAuto;
  if (s == "global") return SearchMode::kGlobal;
  if (s == "tracking") return SearchMode::kTracking;
  return Status::InvalidArgument("search must be \"auto\", \"global\" or \"tracking\", got \"" + s + "\"");
}

const char* SequenceMethodName(SequenceMethod m) {
  switch (m) {
    case SequenceMethod::kFilter: return "filter";
    case SequenceMethod::kSeqMatch: return "seqmatch";
    case SequenceMethod::kRaw: return "raw";
  }
  return "?";
}

Result<SequenceMethod> ParseSequenceMethod(const std::string& s) {
  if (s == "filter") return SequenceMethod::kFilter;
  if (s == "seqmatch") return SequenceMethod::kSeqMatch;
  if (s == "raw") return SequenceMethod::kRaw;
  return Status::InvalidArgument("sequence must be \"filter\", \"seqmatch\" or \"raw\", got \"" + s + "\"");
}

Status CheckVelocities(const std::vector<double>& v) {
  if (v.size() > kMaxSessionVelocities) {
    return Status::InvalidArgument("at most " + std::to_string(kMaxSessionVelocities) + " velocities");
  }
  for (double x : v) {
    if (!(x > 0.0 && x <= 4.0)) return Status::InvalidArgument("velocities must be in (0, 4]");
  }
  return Status::Ok();
}

bool ParseSessionId(const std::string& id, SessionIdParts* out) {
  const size_t a = id.find('~');
  if (a == std::string::npos) return false;
  const size_t b = id.find('~', a + 1);
  if (b == std::string::npos || id.find('~', b + 1) != std::string::npos) return false;
  out->map = id.substr(0, a);
  out->node = id.substr(a + 1, b - a - 1);
  out->random = id.substr(b + 1);
  return !out->map.empty() && !out->node.empty() && !out->random.empty();
}

}  // namespace deltamap::api
