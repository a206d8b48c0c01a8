// Value types of vehicle sessions: how a session searches, its options, one
// frame's answer and a session's state. Plain values shared by the session
// pipeline (session.h) and the wire codec (wire.h).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "deltamap/base/status.h"

namespace deltamap::api {

// How a session finds each frame's top-K candidates.
//  kGlobal:   every frame searches the whole map index.
//  kTracking: once the session is localised (kTrackAfter consecutive matches
//             on one diagonal with ratio <= track_max_ratio), a frame searches
//             exactly in +-track_window reference frames around the predicted
//             position, plus the global index every global_every frames so the
//             vehicle can still relocalise; the two top-K lists are merged.
//             It loses localisation (back to global search) on the first
//             match off the diagonal.
//  kAuto:     kTracking when the map's index is approximate (FLANN), kGlobal
//             for an exact index (so small maps match the batch path exactly).
enum class SearchMode { kAuto, kGlobal, kTracking };

// The sequence method of a map (default for its sessions) or a session:
//  kFilter:   the velocity-state filter (index/seq_filter.h): every frame's
//             distances to the whole map (dense), a posterior over position
//             and velocity, fixed-lag revisions; on large maps on a sparse
//             support (index/sparse_filter.h);
//  kSeqMatch: causal SeqMatch over each frame's top-K (index/seqmatch.h);
//  kRaw:      each frame's best candidate alone, no sequence model (the
//             "delta descriptors, no sequence" baseline).
enum class SequenceMethod { kFilter, kSeqMatch, kRaw };
const char* SequenceMethodName(SequenceMethod m);
Result<SequenceMethod> ParseSequenceMethod(const std::string& s);
const char* SearchModeName(SearchMode m);
Result<SearchMode> ParseSearchMode(const std::string& s);

struct SessionOptions {
  int seqmatch_length = 0;  // 0 = the map's default
  int candidates = 10;      // top-K per frame
  float max_ratio = 1.0f;   // matches with a larger distinctiveness ratio are "no_match". Default: 1 (keep all)
  SearchMode search = SearchMode::kAuto;
  int track_window = 64;         // reference frames either side of the prediction
  int global_every = 10;         // while tracking, a global search every N frames
  int global_checks = 128;       // FLANN leaves checked by that search (0 = the index's budget)
  int search_checks = 0;         // FLANN leaves checked by a search while not tracking (0 = the index's budget)
  float track_max_ratio = 0.9f;  // a match must be at least this distinctive to keep the track
  std::optional<SequenceMethod> sequence;  // unset = the map's
  // A frame is "accepted" when its confidence reaches this; < 0 = the
  // method's default (filter 0.9, seqmatch and raw 0.5).
  float min_confidence = -1.0f;
  int lag = -1;  // the filter's fixed lag, frames (0-20); < 0 = default 3
  // SeqMatch slopes (reference frames per query frame), e.g. V5 = {0.8, 0.9,
  // 1, 1.1, 1.25}; empty = the straight diagonal (the paper's SeqMatch).
  std::vector<double> velocities;
  // Maps with more stored rows run the filter on a sparse support (no
  // revisions). Not on the wire: tests and benchmarks set it.
  uint64_t dense_filter_max_rows = 20000;
};
// At most this many SeqMatch velocities per session (each costs a diagonal per candidate).
inline constexpr size_t kMaxSessionVelocities = 16;
// Validates SessionOptions::velocities: at most kMaxSessionVelocities, each in (0, 4].
Status CheckVelocities(const std::vector<double>& v);

// kStationary: the frame's delta is too small to carry a place (the vehicle
// stands still); the filter answers from its motion model and never accepts it.
enum class FrameStatus { kWarmingUp, kMatched, kNoMatch, kStationary };
const char* FrameStatusName(FrameStatus s);
Result<FrameStatus> ParseFrameStatus(const std::string& s);

// One frame's answer, the one type from a session's stream (and a batch
// match) to the wire (wire.h) and a session's trace.
struct FrameAnswer {
  uint64_t seq = 0;
  FrameStatus status = FrameStatus::kWarmingUp;
  int64_t centre = -1;  // query frame the delta stands for (seq - (l - 1)), -1 while warming up
  bool has_match = false;
  int64_t traverse = -1;  // index into the map's traverses; -1 without a match (and when decoded from the wire)
  std::string traverse_name;
  int64_t frame = -1;  // reference frame matched to `centre`
  bool has_position = false;
  double x = 0, y = 0;
  float score = 0, single_frame_score = 0, ratio = 1;
  // Where the vehicle is now: the matched frame advanced by the lag between
  // the centre and the newest frame, scaled by the winning slope.
  int64_t current_frame_estimate = -1;
  // Unset: the frame carries no sequence fields (warming-up frames, SeqMatch
  // batch matches); then confidence, accepted, velocity and revised are not sent.
  std::optional<SequenceMethod> method;
  float confidence = 0;   // 0-1: the filter's posterior mass near the match; seqmatch and raw: 1 - ratio
  bool accepted = false;  // confidence >= the session's min_confidence (never for kStationary)
  float velocity = 1;     // reference frames per query frame
  // A fixed-lag revision of an earlier centre (the filter): sent after the
  // frame that caused it; the latest answer for a centre stands.
  bool revised = false;
  // Why a frame past warm-up has no match when something failed (e.g. the
  // map's search); empty otherwise, and then not sent.
  std::string reason;
  // Batch matches asked with ranked=true: frame numbers of the top-K candidates, best first.
  std::optional<std::vector<int64_t>> ranked;
};

// The answers a session's trace keeps, newest last (216 B each: 110 KB a session).
inline constexpr size_t kSessionTraceLength = 512;

// The fields of a session id "{map}~{node}~{random}"; false when `id` is not
// of that form (three non-empty fields).
struct SessionIdParts {
  std::string map, node, random;
};
bool ParseSessionId(const std::string& id, SessionIdParts* out);

struct SessionInfo {
  std::string id, map;
  uint32_t dim = 0;  // input descriptor dimension the session takes
  uint64_t generation = 0;
  uint64_t next_seq = 0;
  uint64_t frames = 0;
  double idle_seconds = 0;
  double expires_in_s = 0;
  SessionOptions options;
  SearchMode search = SearchMode::kGlobal;  // resolved (never kAuto)
  bool tracking = false;
  uint64_t global_searches = 0, local_searches = 0;
  uint64_t memory_bytes = 0;  // its estimate, charged to the session budgets
};

}  // namespace deltamap::api
