// Where a matched stored row is, written into a frame's answer.
#pragma once

#include <cstdint>

#include "deltamap/api/map_store.h"
#include "deltamap/api/session_types.h"

namespace deltamap::api {

// Sets a's match to stored row `row` of `map` (traverse, frame, position)
// and where the vehicle is now: the centre's match advanced by the frames
// from a->centre to a->seq at `velocity`, within the traverse. REQUIRES
// a->centre set, 0 <= row < map.rows().
void PlaceMatch(const MapSnapshot& map, int64_t row, float velocity, FrameAnswer* a);

}  // namespace deltamap::api
