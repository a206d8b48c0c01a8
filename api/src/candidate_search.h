// CandidateSearch: where a session's frames find their top-K candidates on
// the map, with the session's search mode and budgets (session_types.h,
// SearchMode), its counters and its own scratch. One per session stream;
// not thread-safe.
//
// Global(): the whole map's index. Find(): the search a SeqMatch-like stage
// makes each frame: global while the session is not tracking; while it is,
// an exact search within +-track_window rows of the predicted row (clipped
// to its traverse) and, every global_every frames, a global search with
// global_checks merged in. Track() tells it where the stage's answer was,
// which is what tracking follows. Neither allocates once its buffers have
// grown, except inside the index's own global search.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include "deltamap/api/map_store.h"
#include "deltamap/api/session_types.h"
#include "deltamap/index/nn_index.h"
#include "deltamap/index/seqmatch.h"

namespace deltamap::api {

// A session that is not tracking searches the whole map at every frame; its
// sequence method gathers the evidence over frames, so one search needs less
// budget than a one-shot query. SessionOptions::search_checks when set; the
// map's configured FLANN checks when set; else the index's auto budget
// capped at kSessionSearchChecks (maps up to about 1M rows are unaffected).
// On a 10M-row map the index's 4,096 made 64 vehicles starting at once queue
// for over 2 s (docs/performance.md, "Ten million frames").
constexpr int kSessionSearchChecks = 1024;
int SearchChecks(const MapSnapshot& map, const SessionOptions& opts);

class CandidateSearch {
 public:
  // Frames tracked on one diagonal before the window search takes over.
  static constexpr int kTrackAfter = 3;

  // `map` outlives the search.
  CandidateSearch(const MapSnapshot& map, const SessionOptions& opts);

  // The global search with `checks` (0 = the index's budget) for the top
  // opts.candidates of q (stored_dim floats, normalised) into candidates().
  Status Global(const float* q, int checks);
  // The frame's search by the session's mode (see the header comment).
  Status Find(const float* q);
  // For stages that pace their own global searches: counts a frame since
  // the last global search and says whether one is due (global_every).
  bool GlobalDue() { return ++since_global_ >= opts_.global_every; }
  // The stage's answer for the last frame (ref < 0: none), for tracking.
  void Track(const index::SeqMatch& m);

  const index::Neighbors& candidates() const { return nn_; }
  SearchMode mode() const { return mode_; }
  bool tracking() const { return track_run_ >= kTrackAfter; }
  int search_checks() const { return search_checks_; }  // the budget while not tracking
  int global_checks() const { return opts_.global_checks; }
  uint64_t global_searches() const { return global_searches_; }
  uint64_t local_searches() const { return local_searches_; }

 private:
  Status Window(const float* q, int64_t centre);
  void MergeGlobalIntoWindow();

  const MapSnapshot& map_;
  const SessionOptions opts_;
  SearchMode mode_;
  int search_checks_;
  index::Neighbors nn_, local_;
  index::Matrix window_d_;                               // the window's distances
  std::vector<std::pair<float, int64_t>> scored_;        // the window's rows by distance; the merge's entries
  int64_t predicted_ = -1, last_ref_ = -1;               // where the next frame is expected; the last answer
  int track_run_ = 0, since_global_ = 0;                 // frames on one diagonal; frames since a global search
  uint64_t global_searches_ = 0, local_searches_ = 0;
};

}  // namespace deltamap::api
