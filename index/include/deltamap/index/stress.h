// Stress streams: a query traverse replayed as a fleet would drive it.
//
// All start from a traverse whose frame j shows reference frame j (Nordland's
// seasons, or any query with identity ground truth) and say which source
// row each stream frame shows, so the ground truth of stream frame t is
// rows[t]:
//  - constant:  frame t shows round(t * ratio) (frames dropped or repeated);
//  - piecewise: segments of segment_min..segment_max frames, each at a ratio
//               drawn from U(ratio_min, ratio_max), positions continuous;
//  - kidnap:    blocks of block_min..block_max frames at ratio 1, each
//               starting at a random place (a relocalisation test);
//  - stops:     the traverse at ratio 1 with stops inserted at random
//               places: one frame repeated stop_min..stop_max times.
// Deterministic for a seed on every platform (its own SplitMix64 generator).
#pragma once

#include <cstdint>
#include <string_view>
#include <vector>

#include "deltamap/base/status.h"

namespace deltamap::index {

enum class StressKind { kConstant, kPiecewise, kKidnap, kStops };
Result<StressKind> ParseStressKind(std::string_view name);
const char* StressKindName(StressKind k);

struct StressOptions {
  StressKind kind = StressKind::kPiecewise;
  double ratio = 1.25;                        // constant. Default: 1.25.
  double ratio_min = 0.75, ratio_max = 1.33;  // piecewise. Default: U(0.75, 1.33).
  int segment_min = 150, segment_max = 300;   // piecewise segment lengths. Default: 150-300.
  int block_min = 60, block_max = 250;        // kidnap block lengths. Default: 60-250.
  int stop_min = 20, stop_max = 100;          // stop lengths. Default: 20-100.
  double stops_per_1000 = 4.0;                // stops per 1,000 source frames. Default: 4.
  uint64_t seed = 1;
};

Status ValidateStressOptions(const StressOptions& o);

struct StressStream {
  std::vector<int64_t> rows;     // source row shown by each stream frame
  std::vector<int64_t> jumps;    // kidnap: stream frames where a block starts (after the first)
  std::vector<uint8_t> stopped;  // stops: 1 for the repeated frames of a stop
};

// REQUIRES ValidateStressOptions(o).ok(). kUnprocessable when the source is
// too short for the kind (fewer than 2 rows, or shorter than a block).
Result<StressStream> MakeStressStream(size_t source_rows, const StressOptions& o);

}  // namespace deltamap::index
