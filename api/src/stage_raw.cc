// The raw stage: each frame's best candidate alone, no sequence model (the
// "delta descriptors, no sequence" baseline). Its confidence is 1 - the
// distinctiveness ratio, as SeqMatch's; it searches as SeqMatch does, so a
// tracking session searches its window.
#include <algorithm>

#include "deltamap/index/seqmatch.h"
#include "place_match.h"
#include "sequence_stage.h"

namespace deltamap::api {
namespace {

class RawStage final : public SequenceStage {
 public:
  RawStage(const MapSnapshot& map, const StageOptions& o) : map_(map), o_(o) {}

  void Step(const StageFrame& f, CandidateSearch& search, std::vector<FrameAnswer>* out) override {
    if (Status s = search.Find(f.query); !s.ok()) {
      search.Track(index::SeqMatch{});
      out->push_back(FailedAnswer(f, SequenceMethod::kRaw, s));
      return;
    }
    const index::SeqMatch m = index::SingleFrameMatch(search.candidates(), 0, index::SeqMatchOptions{}.ratio_window);
    search.Track(m);
    FrameAnswer a = StageAnswer(f, SequenceMethod::kRaw);
    a.status = FrameStatus::kNoMatch;
    if (m.ref >= 0) {
      PlaceMatch(map_, m.ref, 1.0f, &a);
      a.score = a.single_frame_score = m.score;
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
};

}  // namespace

std::unique_ptr<SequenceStage> MakeRawStage(const MapSnapshot& map, const StageOptions& o) {
  return std::make_unique<RawStage>(map, o);
}

}  // namespace deltamap::api
