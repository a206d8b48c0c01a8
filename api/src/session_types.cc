#include "deltamap/api/session_types.h"

namespace deltamap::api {

const char* FrameStatusName(FrameStatus s) {
  switch (s) {
    case FrameStatus::kWarmingUp: return "warming_up";
    case FrameStatus::kMatched: return "matched";
    case FrameStatus::kNoMatch: return "no_match";
  }
  return "?";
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

}  // namespace deltamap::api
