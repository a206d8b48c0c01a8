// The SeqMatch stage: each frame's top-K (the session's candidate search)
// fed to a causal SeqMatch whose window ends at the newest delta
// (index/seqmatch.h). Memory: Ls query vectors and Ls top-K lists.
#include "deltamap/index/seqmatch.h"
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
    out->push_back(CandidateAnswer(map_, o_, f, SequenceMethod::kSeqMatch, m));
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
