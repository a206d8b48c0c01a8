// The dense filter stage: every frame's distances to every stored row feed
// the velocity-state filter (index/seq_filter.h), which answers at once and
// revises the centre `lag` frames back (a second answer, revised: true).
// Memory about (lag + 3) x 9 x N doubles; the stage for maps of up to
// dense_filter_max_rows rows.
#include <algorithm>

#include "stage_filter_common.h"

namespace deltamap::api {
namespace {

class DenseFilterStage final : public SequenceStage {
 public:
  DenseFilterStage(const MapSnapshot& map, const StageOptions& o)
      : map_(map), o_(o), filter_(map.rows(), FilterOptionsOf(o), map.segment_starts, map.delta_norm) {}

  void Step(const StageFrame& f, CandidateSearch& /*search*/, std::vector<FrameAnswer>* out) override {
    if (first_centre_ < 0) first_centre_ = f.centre;
    const index::MatrixView ref = map_.index->vectors();
    if (Status s = index::CosineDistanceMatrix(index::MatrixView(f.query, 1, ref.dim()), ref, &column_); !s.ok()) {
      out->push_back(FailedAnswer(f, SequenceMethod::kFilter, s));
      return;
    }
    const std::span<const float> d(column_.data(), ref.rows());
    const index::FilterStep step = filter_.Push(d, f.norm);
    FrameAnswer now = FilterAnswer(map_, o_, f, first_centre_, step.now);
    now.single_frame_score = d.empty() ? 0.0f : *std::min_element(d.begin(), d.end());
    out->push_back(std::move(now));
    if (step.revised) {
      FrameAnswer rev = FilterAnswer(map_, o_, f, first_centre_, *step.revised);
      rev.revised = true;
      out->push_back(std::move(rev));
    }
  }

 private:
  const MapSnapshot& map_;
  StageOptions o_;
  index::SequenceFilter filter_;
  index::Matrix column_;      // this frame's distances to every row (1 x N)
  int64_t first_centre_ = -1;  // the centre of the filter's step 0
};

}  // namespace

std::unique_ptr<SequenceStage> MakeDenseFilterStage(const MapSnapshot& map, const StageOptions& o) {
  return std::make_unique<DenseFilterStage>(map, o);
}

}  // namespace deltamap::api
