// The sparse filter stage: the velocity-state filter on a sparse support
// (index/sparse_filter.h) for maps of more than dense_filter_max_rows rows,
// seeded by a search of the whole map every frame while its confidence is
// below one half (with the session's search_checks), else every
// global_every frames (with global_checks, as a tracking SeqMatch session
// searches). No revisions.
#include "deltamap/index/sparse_filter.h"
#include "stage_filter_common.h"

namespace deltamap::api {
namespace {

index::SparseFilterOptions SparseOptionsOf(const StageOptions& o) {
  index::SparseFilterOptions so;
  so.filter = FilterOptionsOf(o);
  return so;
}

class SparseFilterStage final : public SequenceStage {
 public:
  SparseFilterStage(const MapSnapshot& map, const StageOptions& o)
      : map_(map), o_(o), filter_(map.index->vectors(), SparseOptionsOf(o), map.segment_starts, map.delta_norm) {}

  void Step(const StageFrame& f, CandidateSearch& search, std::vector<FrameAnswer>* out) override {
    if (first_centre_ < 0) first_centre_ = f.centre;
    const bool localised = filter_.bands() > 0 && confidence_ >= 0.5;
    const bool searched = !localised || search.GlobalDue();
    std::span<const int64_t> seeds;
    Status failed;
    if (searched) {
      failed = search.Global(f.query, localised ? search.global_checks() : search.search_checks());
      if (failed.ok()) seeds = search.candidates().ids;
    }
    const index::FilterEstimate e = filter_.Push(f.query, f.norm, seeds);
    confidence_ = e.confidence;
    FrameAnswer now = FilterAnswer(map_, o_, f, first_centre_, e);
    if (searched && failed.ok() && !search.candidates().distances.empty()) {
      now.single_frame_score = search.candidates().distances[0];
    }
    // A failed seeding search leaves the filter to its support: the answer
    // stands, and says why no new place was seeded.
    if (!failed.ok()) now.reason = failed.ToString();
    out->push_back(std::move(now));
  }

  bool sparse() const override { return true; }

 private:
  const MapSnapshot& map_;
  StageOptions o_;
  index::SparseSequenceFilter filter_;
  int64_t first_centre_ = -1;  // the centre of the filter's step 0
  double confidence_ = 0.0;    // the last answer's
};

}  // namespace

std::unique_ptr<SequenceStage> MakeSparseFilterStage(const MapSnapshot& map, const StageOptions& o) {
  return std::make_unique<SparseFilterStage>(map, o);
}

}  // namespace deltamap::api
