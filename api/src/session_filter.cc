// FrameStream's filter path: method resolution and one frame through the
// velocity-state filter (the SeqMatch path is in session.cc).
#include <algorithm>
#include <string>

#include "deltamap/api/session.h"

namespace deltamap::api {

SequenceMethod FrameStream::ResolveMethod(const MapSnapshot& map, const SessionOptions& opts) {
  return opts.sequence.value_or(map.config.sequence);
}

FrameResult FrameStream::FilterAnswer(const index::FilterEstimate& e, FrameResult f) const {
  f.centre = filter_first_centre_ + e.step;  // before Place, which measures from it
  f.status = e.informative ? FrameStatus::kMatched : FrameStatus::kStationary;
  f.confidence = static_cast<float>(e.confidence);
  f.score = f.ratio = 1.0f - f.confidence;
  f.accepted = e.informative && f.confidence >= min_confidence_;
  if (e.ref >= 0) Place(e.ref, static_cast<float>(e.velocity), &f);
  return f;
}

// The sparse filter: seeds from a search of the whole map every frame
// while the last answer's confidence is below one half (not localised, with
// search_checks_), else every global_every frames (with
// global_checks, as a tracking SeqMatch session).
void FrameStream::SparseFrame(const FrameResult& r, float norm, std::vector<FrameResult>* out) {
  if (filter_first_centre_ < 0) filter_first_centre_ = r.centre;
  const bool localised = sparse_->bands() > 0 && sparse_confidence_ >= 0.5;
  const bool search = !localised || ++since_global_ >= opts_.global_every;
  std::span<const int64_t> seeds;
  if (search) {
    since_global_ = 0;
    ++global_searches_;
    const index::MatrixView q(out_.data(), 1, map_->stored_dim);
    const int checks = localised ? opts_.global_checks : search_checks_;
    if (map_->index->Search(q, static_cast<size_t>(opts_.candidates), &nn_, checks).ok()) seeds = nn_.ids;
  }
  const index::FilterEstimate e = sparse_->Push(out_.data(), norm, seeds);
  sparse_confidence_ = e.confidence;
  FrameResult now = FilterAnswer(e, r);
  if (search && !nn_.distances.empty()) now.single_frame_score = nn_.distances[0];
  out->push_back(now);
}

void FrameStream::FilterFrame(const FrameResult& r, float norm, std::vector<FrameResult>* out) {
  if (filter_first_centre_ < 0) filter_first_centre_ = r.centre;
  const index::MatrixView ref = map_->index->vectors();
  index::Matrix d;
  (void)index::CosineDistanceMatrix(index::MatrixView(out_.data(), 1, ref.dim()), ref, &d);
  column_.assign(d.data(), d.data() + ref.rows());
  const index::FilterStep step = filter_->Push(column_, norm);
  const float single = column_.empty() ? 0.0f : *std::min_element(column_.begin(), column_.end());
  FrameResult now = FilterAnswer(step.now, r);
  now.single_frame_score = single;
  out->push_back(now);
  if (step.revised) {
    FrameResult rev = FilterAnswer(*step.revised, r);
    rev.revised = true;
    out->push_back(rev);
  }
}

}  // namespace deltamap::api
