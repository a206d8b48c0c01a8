// SeqMatch: the straight-line sequence match of Garg et al. (velocity 1), with
// an optional SeqSLAM-style velocity search.
//
// The score of reference i for query j is the mean single-frame cosine
// distance (1 - cos) along a diagonal of Ls frames:
//   centred: k in [-floor(Ls/2), Ls - floor(Ls/2) - 1]  (offline, as published)
//   causal:  k in [-(Ls-1), 0]                           (sessions: ends at the newest frame)
//   S(i, j) = mean_k d(i + round(k*v), j + k)
// Diagonals are truncated at traverse ends and never cross a reference
// segment (traverse) boundary; a diagonal needs at least min_pairs valid
// pairs. Ties go to the smaller reference index. Lower scores are better.
// Both alignments score the same set of diagonals: at most floor(Ls/2) of a
// diagonal's frames may lie before its segment's start and at most
// Ls - floor(Ls/2) - 1 after its end (what a centred diagonal allows), so a
// causal diagonal ending near a traverse's start is never a 1..4-frame
// stub that wins on a few lucky frames. Only the query side (a stream's
// first frames) may be shorter.
//
// Three forms: SeqMatchFull (from a full distance matrix), SeqMatchCandidates
// (top-K of each frame voted onto diagonals, each scored exactly from the
// stored vectors; equal to the full form whenever the best diagonal receives
// a vote) and CausalSeqMatcher (one frame at a time, for sessions).
#pragma once

#include <cstdint>
#include <utility>
#include <limits>
#include <span>
#include <vector>

#include "deltamap/base/status.h"
#include "deltamap/base/stop.h"
#include "deltamap/index/matrix.h"
#include "deltamap/index/nn_index.h"

namespace deltamap::index {

enum class SeqAlignment { kCentred, kCausal };

struct SeqMatchOptions {
  int length = 10;  // Ls >= 1; 1 means single-frame matching
  SeqAlignment alignment = SeqAlignment::kCentred;
  int min_pairs = 1;             // truncated diagonals shorter than this are not scored. Default: 1.
  bool velocity_search = false;  // search slopes v in [v_min, v_max] step v_step
  double v_min = 0.8, v_max = 1.2, v_step = 0.1;
  // Explicit slopes (e.g. V5 = {0.8, 0.9, 1, 1.1, 1.25}); when non-empty
  // they are searched instead of the range above, velocity_search or not.
  std::vector<double> velocities;
  // Distinctiveness: best score over the best score of references further
  // than ratio_window/2 frames from the match. Default: 10 (OpenSeqSLAM's Rwindow).
  int ratio_window = 10;
  int top_k = 1;  // ranked references kept per query (for recall@K). Default: 1.
  // SeqMatchCandidates looks at it before each query row; once stopped it
  // scores no more rows and returns stop->status(). Null: never stops.
  StopToken* stop = nullptr;
};

struct SeqMatch {
  int64_t ref = -1;                                      // matched reference row (-1: no diagonal could be scored)
  float score = std::numeric_limits<float>::infinity();  // sequence score
  float single_frame_score = std::numeric_limits<float>::infinity();  // best single-frame distance of the query frame
  float ratio = 1.0f;     // distinctiveness in [0, 1], lower is more distinctive
  float velocity = 1.0f;  // slope of the winning diagonal
};

struct SeqMatchResult {
  std::vector<SeqMatch> matches;  // one per query row
  size_t top_k = 0;
  std::vector<int64_t> ranked;  // queries x top_k reference rows, best first (-1 padded)
};

// Reference rows [starts[s], starts[s+1]) form traverse s. Empty = one traverse.
using SegmentStarts = std::span<const int64_t>;

Status ValidateSeqMatchOptions(const SeqMatchOptions& o);

// Single-frame matching (SeqMatch length 1) of query row j from its top-K:
// the best candidate, its distance as score and single-frame score, and the
// distinctiveness ratio with SeqMatch's convention (the best over the best
// candidate more than ratio_window/2 frames away; 2, the largest cosine
// distance, when the top-K has none).
SeqMatch SingleFrameMatch(const Neighbors& nn, size_t j, int ratio_window);

// dist: n_ref x n_qry cosine distances (rows = reference).
Result<SeqMatchResult> SeqMatchFull(const Matrix& dist, const SeqMatchOptions& opts, SegmentStarts segments = {});

// ref, qry: L2-normalised rows. knn: each query row's top-K from an index over ref.
Result<SeqMatchResult> SeqMatchCandidates(MatrixView ref, MatrixView qry, const Neighbors& knn,
                                          const SeqMatchOptions& opts, SegmentStarts segments = {});

// Causal SeqMatch over a stream: Push(q, its top-K) returns the match of the
// sequence ending at that frame, scored exactly against `ref`. Memory:
// Ls query vectors and Ls top-K lists. Equal, frame for frame, to
// SeqMatchCandidates with kCausal over the same rows. Not thread-safe.
// Buffers of one SeqMatch scoring, reused from frame to frame.
struct SeqMatchScratch {
  std::vector<std::pair<int64_t, float>> starts;          // (diagonal start, slope)
  std::vector<std::pair<float, int64_t>> scored, finite;  // (score, start)
  std::vector<float> slope;
};

class CausalSeqMatcher {
 public:
  // REQUIRES: opts valid; ref outlives the matcher.
  CausalSeqMatcher(MatrixView ref, const SeqMatchOptions& opts, std::vector<int64_t> segments = {});
  // q: dim floats (normalised); ids/dists: this frame's top-K (ids may hold
  // -1). Allocates nothing once the window is full and its buffers have grown.
  SeqMatch Push(const float* q, std::span<const int64_t> ids, std::span<const float> dists);
  size_t history() const { return size_; }

 private:
  struct Frame {
    std::vector<float> q;
    std::vector<int64_t> ids;
    float best = std::numeric_limits<float>::infinity();
  };
  Frame& At(int64_t jj);  // jj = 0 the oldest frame kept

  MatrixView ref_;
  SeqMatchOptions opts_;
  std::vector<double> velocities_;  // the slopes, sorted
  std::vector<int64_t> starts_;     // the segments' first rows
  std::vector<Frame> ring_;         // the last `length` frames, from head_
  size_t head_ = 0, size_ = 0;
  std::vector<int64_t> ranked_;
  SeqMatchScratch scratch_;
};

}  // namespace deltamap::index
