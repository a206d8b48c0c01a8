#include "deltamap/api/frame_stream.h"

#include "candidate_search.h"
#include "sequence_stage.h"

namespace deltamap::api {

FrameStream::FrameStream(std::shared_ptr<const MapSnapshot> map, const SessionOptions& opts)
    : map_(std::move(map)), space_(map_->space()), encoder_(space_) {
  const StageOptions so = ResolveStageOptions(*map_, opts);
  method_ = so.method;
  search_ = std::make_unique<CandidateSearch>(*map_, opts);
  stage_ = MakeSequenceStage(*map_, so);
  query_.resize(map_->stored_dim);
}

FrameStream::~FrameStream() = default;

FrameAnswer FrameStream::Push(const float* frame, uint64_t seq) {
  std::vector<FrameAnswer> out;
  PushBatch(index::MatrixView(frame, 1, map_->config.dim), seq, &out);
  return std::move(out[0]);
}

void FrameStream::PushBatch(index::MatrixView frames, uint64_t seq, std::vector<FrameAnswer>* out) {
  // Row-stable projection: a frame's projection never depends on how the
  // vehicle batched it.
  auto projection = encoder_.Project(frames, index::MapSpace::Stream::Projection::kRowStable, &projected_);
  if (!projection.ok()) {  // never for frames of dim() floats: each frame says why it has no answer
    for (size_t r = 0; r < frames.rows(); ++r) {
      StageFrame f;
      f.seq = seq + r;
      out->push_back(FailedAnswer(f, method_, projection.status()));
    }
    if (first_failure_.empty()) first_failure_ = projection.status().ToString();
    return;
  }
  const index::MatrixView projected = *projection;
  for (size_t r = 0; r < projected.rows(); ++r) {
    StageFrame f;
    f.seq = seq + r;
    if (!encoder_.Next(projected.row(r), query_.data(), &f.norm)) {  // warming up
      FrameAnswer a;
      a.seq = f.seq;
      out->push_back(std::move(a));
      continue;
    }
    f.query = query_.data();
    f.centre = static_cast<int64_t>(f.seq) - encoder_.lag();
    const size_t before = out->size();
    stage_->Step(f, *search_, out);
    if (first_failure_.empty()) {
      for (size_t i = before; i < out->size(); ++i) {
        if (!(*out)[i].reason.empty()) first_failure_ = (*out)[i].reason;
      }
    }
  }
}

SearchMode FrameStream::search_mode() const { return search_->mode(); }
bool FrameStream::tracking() const { return search_->tracking(); }
bool FrameStream::sparse_filter() const { return stage_->sparse(); }
uint64_t FrameStream::global_searches() const { return search_->global_searches(); }
uint64_t FrameStream::local_searches() const { return search_->local_searches(); }
const index::Neighbors& FrameStream::last_candidates() const { return search_->candidates(); }

}  // namespace deltamap::api
