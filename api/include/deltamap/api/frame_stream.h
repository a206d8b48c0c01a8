// FrameStream: the per-frame pipeline of a vehicle session, usable on its
// own (a batch match with a session method and the session share it, so
// they agree frame for frame). Three stages, each owning its state:
//
//   frame --> encoder --------------> candidate search --> sequence stage --> answers
//             (index::MapSpace::       (CandidateSearch:    (SequenceStage:
//              Stream: PCA without      tracking window,     seqmatch, dense or
//              centring, streaming      global search,       sparse filter, raw;
//              delta, normalisation)    budgets, counters)   one per method)
//
// The encoder warms up for the first L - 1 frames (answers "warming_up");
// then every frame's delta goes to the session's stage, which answers it
// (and may revise earlier centres). Not thread-safe; SessionManager
// serialises a session's batches.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "deltamap/api/map_store.h"
#include "deltamap/api/session_types.h"
#include "deltamap/index/map_space.h"
#include "deltamap/index/nn_index.h"

namespace deltamap::api {

class CandidateSearch;
class SequenceStage;

class FrameStream {
 public:
  FrameStream(std::shared_ptr<const MapSnapshot> map, const SessionOptions& opts);
  ~FrameStream();
  FrameStream(const FrameStream&) = delete;  // the encoder refers to space_
  FrameStream& operator=(const FrameStream&) = delete;

  // Frames seq, seq+1, ...: their answers appended to *out, the same bits
  // whatever the batching (the projection is row-stable). REQUIRES
  // frames.dim() == dim(), all finite.
  void PushBatch(index::MatrixView frames, uint64_t seq, std::vector<FrameAnswer>* out);
  // One frame's own answer (not the revision that may follow it; tests and
  // benchmarks). REQUIRES frame has dim() floats, all finite.
  FrameAnswer Push(const float* frame, uint64_t seq);

  size_t dim() const { return map_->config.dim; }
  SequenceMethod method() const { return method_; }
  SearchMode search_mode() const;
  bool tracking() const;
  bool sparse_filter() const;
  uint64_t global_searches() const;
  uint64_t local_searches() const;
  // The last delta past warm-up (stored_dim floats) and the candidates its
  // stage searched (for measuring search recall, tests/bench).
  std::span<const float> last_query() const { return query_; }
  const index::Neighbors& last_candidates() const;
  // The first failure any frame's stage answered with (empty: none), for
  // the session to log once.
  const std::string& first_failure() const { return first_failure_; }

 private:
  std::shared_ptr<const MapSnapshot> map_;
  index::MapSpace space_;
  index::MapSpace::Stream encoder_;  // after space_, which it refers to
  SequenceMethod method_;
  std::unique_ptr<CandidateSearch> search_;
  std::unique_ptr<SequenceStage> stage_;
  index::Matrix projected_;   // the batch, projected
  std::vector<float> query_;  // the newest delta
  std::string first_failure_;
};

}  // namespace deltamap::api
