#include "sequence_stage.h"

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

}  // namespace deltamap::api
