#include "place_match.h"

#include <algorithm>
#include <cmath>

namespace deltamap::api {

void PlaceMatch(const MapSnapshot& map, int64_t row, float velocity, FrameAnswer* a) {
  auto [t, fr] = map.Locate(static_cast<uint64_t>(row));
  const TraverseInfo& ti = map.traverses[t];
  a->has_match = true;
  a->traverse = static_cast<int64_t>(t);
  a->traverse_name = ti.name;
  a->frame = fr;
  a->velocity = velocity;
  if (t < map.positions.size() && !map.positions[t].empty()) {
    a->has_position = true;
    a->x = map.positions[t][2 * static_cast<size_t>(fr)];
    a->y = map.positions[t][2 * static_cast<size_t>(fr) + 1];
  }
  const int64_t behind = static_cast<int64_t>(a->seq) - a->centre;  // frames from the centre to the newest
  const int64_t ahead = static_cast<int64_t>(std::lround(static_cast<double>(behind) * velocity));
  a->current_frame_estimate = std::min<int64_t>(fr + ahead, static_cast<int64_t>(ti.frames) - 1);
}

}  // namespace deltamap::api
