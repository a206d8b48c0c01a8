// Vehicle sessions: a rolling window per vehicle on one map generation.
//
// A session pins the map snapshot it was opened on (a later commit does not
// change a running session). Each posted frame is projected with the map's
// PCA (no centring: the delta kernel cancels the mean), pushed through a
// streaming delta in the reduced space (L x k floats of state) and
// L2-normalised. Then, by the session's sequence method:
//  - filter: on maps of up to dense_filter_max_rows stored rows, its
//    distances to every stored row feed the velocity-state filter
//    (index/seq_filter.h), which answers at once and revises the centre
//    `lag` frames back (a second frame object, "revised": true); memory about
//    (lag + 3) x 9 x N doubles. On larger maps the filter runs on a sparse
//    support (index/sparse_filter.h), seeded by a search of the whole map
//    every global_every frames and every frame while its confidence is
//    below one half; no revisions;
//  - seqmatch: searched (top-K) and fed to a causal SeqMatch whose window
//    ends at the newest delta. Memory: L x k floats plus Ls query vectors
//    and Ls top-K lists.
//
// Batches carry the sequence number of their first frame. A batch equal to
// the last one applied (same seq and length) gets the same answer again
// without being re-applied, so a vehicle can retry after a timeout; any
// other seq than the next expected one is kFailedPrecondition naming the
// expected seq. SessionManager is thread-safe; one session's batches are
// serialised.
#pragma once

#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "deltamap/api/map_store.h"
#include "deltamap/api/session_types.h"
#include "deltamap/index/descriptors.h"
#include "deltamap/index/seq_filter.h"
#include "deltamap/index/seqmatch.h"
#include "deltamap/index/sparse_filter.h"

namespace deltamap::api {

// The per-frame pipeline of a session, usable on its own (the batch "causal
// reference" and the session share it, so they agree frame for frame).
class FrameStream {
 public:
  // The method a session with these options uses on this map: its own
  // choice, else the map's.
  static SequenceMethod ResolveMethod(const MapSnapshot& map, const SessionOptions& opts);
  FrameStream(std::shared_ptr<const MapSnapshot> map, const SessionOptions& opts);
  FrameStream(const FrameStream&) = delete;  // stream_ refers to space_
  FrameStream& operator=(const FrameStream&) = delete;
  // REQUIRES frame has map->config.dim floats, all finite.
  FrameResult Push(const float* frame, uint64_t seq);
  // Frames seq, seq+1, ...: the same results as pushing them one by one
  // (bit for bit), with the PCA projection done for the whole batch.
  // REQUIRES frames.dim() == dim(), all finite.
  void PushBatch(index::MatrixView frames, uint64_t seq, std::vector<FrameResult>* out);
  size_t dim() const { return map_->config.dim; }
  // The last pushed frame's normalised delta (stored_dim floats) and the
  // top-K it searched with; valid after a Push that left warm-up. For
  // measuring search recall against exact search (tests/bench).
  std::span<const float> last_query() const { return out_; }
  const index::Neighbors& last_candidates() const { return nn_; }
  bool tracking() const { return track_run_ >= kTrackAfter; }
  SearchMode search_mode() const { return mode_; }
  SequenceMethod method() const { return method_; }
  bool sparse_filter() const { return sparse_ != nullptr; }
  uint64_t global_searches() const { return global_searches_; }
  uint64_t local_searches() const { return local_searches_; }

  static constexpr int kTrackAfter = 3;

 private:
  void PushProjected(const float* projected, uint64_t seq, std::vector<FrameResult>* out);
  FrameResult SeqMatchFrame(FrameResult r);
  void FilterFrame(const FrameResult& r, float norm, std::vector<FrameResult>* out);
  void SparseFrame(const FrameResult& r, float norm, std::vector<FrameResult>* out);
  FrameResult FilterAnswer(const index::FilterEstimate& e, FrameResult f) const;
  void Place(int64_t row, float velocity, FrameResult* r) const;
  Status FindCandidates();
  void SearchWindow(int64_t centre, size_t k, index::Neighbors* out) const;
  void UpdateTrack(const index::SeqMatch& m);

  std::shared_ptr<const MapSnapshot> map_;
  SessionOptions opts_;
  SearchMode mode_;
  index::MapSpace space_;
  index::MapSpace::Stream stream_;  // after space_, which it refers to
  SequenceMethod method_;
  float min_confidence_;
  std::unique_ptr<index::CausalSeqMatcher> matcher_;     // seqmatch
  std::unique_ptr<index::SequenceFilter> filter_;        // filter, dense
  std::unique_ptr<index::SparseSequenceFilter> sparse_;  // filter, sparse (large maps)
  int64_t filter_first_centre_ = -1;                     // centre of the filter's step 0
  double sparse_confidence_ = 0.0;                       // the sparse filter's last confidence
  std::vector<float> column_;                            // filter: this frame's distances
  std::vector<float> out_;
  index::Matrix projected_;
  index::Neighbors nn_, local_;
  // Tracking state: the reference row the next frame is expected at, how many
  // consecutive frames followed the diagonal, frames since a global search.
  int64_t predicted_ = -1;
  int64_t last_ref_ = -1;
  int track_run_ = 0;
  int since_global_ = 0;
  uint64_t global_searches_ = 0, local_searches_ = 0;
  int search_checks_ = 0;  // SearchChecks(): the budget of a search while not tracking
};

// A session that is not tracking searches the whole map at every frame; its
// sequence method gathers the evidence over frames, so one search needs less
// budget than a one-shot query. SessionOptions::search_checks when set; the
// map's configured FLANN checks when set; else the index's auto budget
// capped at kSessionSearchChecks (maps up to about 1M rows are unaffected).
// On a 10M-row map the index's 4,096 made 64 vehicles starting at once queue
// for over 2 s (docs/performance.md, "Ten million frames").
constexpr int kSessionSearchChecks = 1024;
int SearchChecks(const MapSnapshot& map, const SessionOptions& opts);

struct SessionLimits {
  // This node's name in session ids ({map}~{node}~{128 random bits, hex}), so
  // a proxy routes a session's calls from its id alone; [A-Za-z0-9_.-].
  std::string node_id = "local";
  size_t max_sessions = 1024;
  double idle_ttl_s = 300;
  size_t max_batch_frames = 1000;
};

class SessionManager {
 public:
  using Clock = std::function<double()>;  // seconds, monotonic
  SessionManager(const MapStore& store, SessionLimits limits, Clock clock = {});

  // kNotFound (unknown map), kFailedPrecondition (map not ready),
  // kResourceExhausted (session cap: retry after *retry_after_s).
  Result<SessionInfo> Open(const std::string& map, const SessionOptions& opts, double* retry_after_s = nullptr);
  // Frames [seq, seq + rows). See the header comment for retries and gaps;
  // *expected_seq is set on a gap. kGone (and the session is closed) when
  // its map was deleted since it opened, even if a map of the same name
  // exists again.
  Result<std::vector<FrameResult>> Post(const std::string& id, uint64_t seq, index::MatrixView frames,
                                        uint64_t* expected_seq = nullptr);
  Result<SessionInfo> Get(const std::string& id);
  // Every open session, by id.
  std::vector<SessionInfo> List() const;
  // The session's last kSessionTraceLength answers with seq >= since_seq,
  // oldest first (revisions included, under the seq that caused them), and
  // *info its state at the same moment (when info is not null).
  Result<std::vector<TracePoint>> Trace(const std::string& id, uint64_t since_seq, SessionInfo* info = nullptr) const;
  Status Close(const std::string& id);
  // Drops sessions idle longer than the TTL; returns how many.
  size_t Expire();
  size_t size() const;
  uint64_t evictions() const;

 private:
  struct Session {
    std::string id, map;
    uint32_t map_id = 0;  // of the generation it pinned
    SessionOptions opts;
    std::unique_ptr<FrameStream> stream;
    uint64_t generation = 0;
    uint64_t next_seq = 0;
    uint64_t last_seq = UINT64_MAX;
    size_t last_rows = 0;
    std::vector<FrameResult> last_results;
    std::deque<TracePoint> trace;  // at most kSessionTraceLength
    double last_used = 0;
    mutable std::mutex mu;
  };
  SessionInfo InfoOf(const Session& s) const;  // REQUIRES: s.mu held
  double Now() const;
  std::string NewSessionId(const std::string& map) const;
  Result<std::shared_ptr<Session>> Find(const std::string& id) const;
  const MapStore& store_;
  SessionLimits limits_;
  Clock clock_;
  mutable std::mutex mu_;
  std::map<std::string, std::shared_ptr<Session>> sessions_;
  uint64_t evictions_ = 0;
};

}  // namespace deltamap::api
