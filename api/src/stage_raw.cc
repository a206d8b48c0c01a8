// The raw stage: each frame's best candidate alone, no sequence model (the
// "delta descriptors, no sequence" baseline). Its confidence is 1 - the
// distinctiveness ratio, as SeqMatch's; it searches as SeqMatch does, so a
// tracking session searches its window.
#include "deltamap/index/seqmatch.h"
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
    // No motion model: velocity 1, so the current frame is the match advanced at unit speed.
    const index::SeqMatch m = index::SingleFrameMatch(search.candidates(), 0, index::SeqMatchOptions{}.ratio_window);
    search.Track(m);
    out->push_back(CandidateAnswer(map_, o_, f, SequenceMethod::kRaw, m));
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
