// The sequence stage of a session's stream: what turns each frame's
// map-space delta into answers. One class per SequenceMethod, each in its
// own file (stage_*.cc) and owning its buffers, made by MakeSequenceStage
// from the session's resolved options. A new method is a new class and one
// case in the factory (docs/architecture.md, "Adding a sequence method").
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "candidate_search.h"
#include "deltamap/api/map_store.h"
#include "deltamap/api/session_types.h"

namespace deltamap::api {

// One frame past warm-up as a stage sees it.
struct StageFrame {
  const float* query = nullptr;  // the normalised delta, map.stored_dim floats
  float norm = 0;                // its norm before normalisation (the filter's stillness gate)
  uint64_t seq = 0;              // the newest frame's sequence number
  int64_t centre = -1;           // the query frame the delta stands for
};

// A session's options resolved against its map: what every stage reads.
struct StageOptions {
  SequenceMethod method = SequenceMethod::kFilter;
  float min_confidence = 0.9f;  // accepted when confidence reaches it
  SessionOptions session;       // the rest as the session asked
};
// The method and min_confidence a session with `opts` uses on `map`.
StageOptions ResolveStageOptions(const MapSnapshot& map, const SessionOptions& opts);

class SequenceStage {
 public:
  virtual ~SequenceStage() = default;
  // Appends this frame's answers to *out: one, then possibly revisions of
  // earlier centres. `search` is the session's candidate search, for stages
  // that search. A failure (e.g. of the search) is an answer with status
  // kNoMatch and a reason, never an error. Allocates nothing once warm,
  // except inside the map index's global search.
  virtual void Step(const StageFrame& f, CandidateSearch& search, std::vector<FrameAnswer>* out) = 0;
  // The dense or sparse filter on this map (for tests and the docs).
  virtual bool sparse() const { return false; }
};

// The stage of o.method on `map` (which outlives it).
std::unique_ptr<SequenceStage> MakeSequenceStage(const MapSnapshot& map, const StageOptions& o);

// The stages, one per file; MakeSequenceStage picks among them.
std::unique_ptr<SequenceStage> MakeSeqMatchStage(const MapSnapshot& map, const StageOptions& o);
std::unique_ptr<SequenceStage> MakeDenseFilterStage(const MapSnapshot& map, const StageOptions& o);
std::unique_ptr<SequenceStage> MakeSparseFilterStage(const MapSnapshot& map, const StageOptions& o);
std::unique_ptr<SequenceStage> MakeRawStage(const MapSnapshot& map, const StageOptions& o);

// The answer every stage starts a frame from: seq, centre and method set.
FrameAnswer StageAnswer(const StageFrame& f, SequenceMethod m);
// The answer to a frame whose stage failed: no match, with the reason.
FrameAnswer FailedAnswer(const StageFrame& f, SequenceMethod m, const Status& why);
// The answer of a stage that scores candidates (seqmatch, raw) for match m
// (ref < 0: none): its place, score and ratio; no_match above the session's
// max_ratio; confidence 1 - ratio, accepted from min_confidence.
FrameAnswer CandidateAnswer(const MapSnapshot& map, const StageOptions& o, const StageFrame& f, SequenceMethod method,
                            const index::SeqMatch& m);

}  // namespace deltamap::api
