// FrameStream's filter path: method resolution and one frame through the
// velocity-state filter (the SeqMatch path is in session.cc).
#include <algorithm>
#include <string>

#include "deltamap/api/session.h"

namespace deltamap::api {

Result<SequenceMethod> FrameStream::ResolveMethod(const MapSnapshot& map, const SessionOptions& opts) {
  const SequenceMethod want = opts.sequence.value_or(map.config.sequence);
  if (want != SequenceMethod::kFilter || map.rows() <= kMaxDenseFilterRows) return want;
  if (!opts.sequence) return SequenceMethod::kSeqMatch;
  return Status::Unprocessable("the filter runs on maps of up to " + std::to_string(kMaxDenseFilterRows) +
                               " stored rows; map '" + map.name + "' has " + std::to_string(map.rows()) +
                               ": open the session with \"sequence\": \"seqmatch\"");
}

void FrameStream::FilterFrame(const FrameResult& r, float norm, std::vector<FrameResult>* out) {
  if (filter_first_centre_ < 0) filter_first_centre_ = r.centre;
  const index::MatrixView ref = map_->index->vectors();
  index::Matrix d;
  (void)index::CosineDistanceMatrix(index::MatrixView(out_.data(), 1, ref.dim()), ref, &d);
  column_.assign(d.data(), d.data() + ref.rows());
  const index::FilterStep step = filter_->Push(column_, norm);
  const float single = column_.empty() ? 0.0f : *std::min_element(column_.begin(), column_.end());
  auto answer = [&](const index::FilterEstimate& e, FrameResult f) {
    f.centre = filter_first_centre_ + e.step;  // before Place, which measures from it
    f.status = e.informative ? FrameStatus::kMatched : FrameStatus::kStationary;
    f.confidence = static_cast<float>(e.confidence);
    f.score = f.ratio = 1.0f - f.confidence;
    f.accepted = e.informative && f.confidence >= min_confidence_;
    if (e.ref >= 0) Place(e.ref, static_cast<float>(e.velocity), &f);
    return f;
  };
  FrameResult now = answer(step.now, r);
  now.single_frame_score = single;
  out->push_back(now);
  if (step.revised) {
    FrameResult rev = answer(*step.revised, r);
    rev.revised = true;
    out->push_back(rev);
  }
}

}  // namespace deltamap::api
