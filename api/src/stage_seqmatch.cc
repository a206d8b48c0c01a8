// The SeqMatch stage: each frame's top-K (the session's candidate search)
// fed to a causal SeqMatch whose window ends at the newest delta
// (index/seqmatch.h). Memory: Ls query vectors and Ls top-K lists.
#include <algorithm>

#include "deltamap/index/seqmatch.h"
#include "place_match.h"
#include "sequence_stage.h"

namespace deltamap::api {
namespace {

class SeqMatchStage final : public SequenceStage {
 public:
  SeqMatchStage(const MapSnapshot& map, const StageOptions& o) : map_(map), o_(o) {
    index::SeqMatchOptions so;
    so.length = o.session.seqmatch_length > 0 ? o.session.seqmatch_length : map.config.seqmatch_length;
    so.alignment = index::SeqAlignment::kCausal;
    so.top_k = 1;
    so.velocities = o.session.velocities;
    matcher_ = std::make_unique<index::CausalSeqMatcher>(map.index->vectors(), so, map.segment_starts);
  }

  void Step(const StageFrame& f, CandidateSearch& search, std::vector<FrameAnswer>* out) override {
    if (Status s = search.Find(f.query); !s.ok()) {
      search.Track(index::SeqMatch{});
      out->push_back(FailedAnswer(f, SequenceMethod::kSeqMatch, s));
      return;
    }
    const index::Neighbors& nn = search.candidates();
    const index::SeqMatch m = matcher_->Push(f.query, nn.ids, nn.distances);
    search.Track(m);
    FrameAnswer a = StageAnswer(f, SequenceMethod::kSeqMatch);
    a.status = FrameStatus::kNoMatch;
    if (m.ref >= 0) {
      PlaceMatch(map_, m.ref, m.velocity, &a);
      a.score = m.score;
      a.single_frame_score = m.single_frame_score;
      a.ratio = m.ratio;
      a.status = m.ratio <= o_.session.max_ratio ? FrameStatus::kMatched : FrameStatus::kNoMatch;
      a.confidence = std::clamp(1.0f - m.ratio, 0.0f, 1.0f);
      a.accepted = a.status == FrameStatus::kMatched && a.confidence >= o_.min_confidence;
    }
    out->push_back(std::move(a));
  }

 private:
  const MapSnapshot& map_;
  StageOptions o_;
  std::unique_ptr<index::CausalSeqMatcher> matcher_;
};

}  // namespace

std::unique_ptr<SequenceStage> MakeSeqMatchStage(const MapSnapshot& map, const StageOptions& o) {
  return std::make_unique<SeqMatchStage>(map, o);
}

}  // namespace deltamap::api
