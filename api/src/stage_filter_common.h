// What the dense and the sparse filter stages share: the filter's options
// from a session's, and one estimate written as an answer.
#pragma once

#include "deltamap/index/seq_filter.h"
#include "place_match.h"
#include "sequence_stage.h"

namespace deltamap::api {

// The filter's options for a session: its lag, else the defaults.
inline index::FilterOptions FilterOptionsOf(const StageOptions& o) {
  index::FilterOptions fo;
  if (o.session.lag >= 0) fo.lag = o.session.lag;
  return fo;
}

// The answer for estimate e of the filter whose step 0 was centre
// `first_centre`: e.step's centre, its match and confidence (score and
// ratio are 1 - confidence); a step the filter had no evidence for is
// kStationary and never accepted.
inline FrameAnswer FilterAnswer(const MapSnapshot& map, const StageOptions& o, const StageFrame& f,
                                int64_t first_centre, const index::FilterEstimate& e) {
  FrameAnswer a = StageAnswer(f, SequenceMethod::kFilter);
  a.centre = first_centre + e.step;  // before PlaceMatch, which measures from it
  a.status = e.informative ? FrameStatus::kMatched : FrameStatus::kStationary;
  a.confidence = static_cast<float>(e.confidence);
  a.score = a.ratio = 1.0f - a.confidence;
  a.accepted = e.informative && a.confidence >= o.min_confidence;
  if (e.ref >= 0) PlaceMatch(map, e.ref, static_cast<float>(e.velocity), &a);
  return a;
}

}  // namespace deltamap::api
