#include "sequence_stage.h"

#include <algorithm>

#include "place_match.h"

namespace deltamap::api {

StageOptions ResolveStageOptions(const MapSnapshot& map, const SessionOptions& opts) {
  StageOptions o;
  o.method = opts.sequence.value_or(map.config.sequence);
  o.min_confidence = opts.min_confidence >= 0             ? opts.min_confidence
                     : o.method == SequenceMethod::kFilter ? 0.9f
                                                           : 0.5f;
  o.session = opts;
  return o;
}

std::unique_ptr<SequenceStage> MakeSequenceStage(const MapSnapshot& map, const StageOptions& o) {
  switch (o.method) {
    case SequenceMethod::kFilter:
      return map.rows() > o.session.dense_filter_max_rows ? MakeSparseFilterStage(map, o)
                                                          : MakeDenseFilterStage(map, o);
    case SequenceMethod::kSeqMatch: return MakeSeqMatchStage(map, o);
    case SequenceMethod::kRaw: return MakeRawStage(map, o);
  }
  return MakeRawStage(map, o);  // unreachable: every method has a case
}

FrameAnswer StageAnswer(const StageFrame& f, SequenceMethod m) {
  FrameAnswer a;
  a.seq = f.seq;
  a.centre = f.centre;
  a.method = m;
  return a;
}

FrameAnswer FailedAnswer(const StageFrame& f, SequenceMethod m, const Status& why) {
  FrameAnswer a = StageAnswer(f, m);
  a.status = FrameStatus::kNoMatch;
  a.reason = why.ToString();
  return a;
}

FrameAnswer CandidateAnswer(const MapSnapshot& map, const StageOptions& o, const StageFrame& f, SequenceMethod method,
                            const index::SeqMatch& m) {
  FrameAnswer a = StageAnswer(f, method);
  a.status = FrameStatus::kNoMatch;
  if (m.ref < 0) return a;
  PlaceMatch(map, m.ref, m.velocity, &a);
  a.score = m.score;
  a.single_frame_score = m.single_frame_score;
  a.ratio = m.ratio;
  a.status = m.ratio <= o.session.max_ratio ? FrameStatus::kMatched : FrameStatus::kNoMatch;
  a.confidence = std::clamp(1.0f - m.ratio, 0.0f, 1.0f);
  a.accepted = a.status == FrameStatus::kMatched && a.confidence >= o.min_confidence;
  return a;
}

}  // namespace deltamap::api
