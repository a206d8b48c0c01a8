// Matching a query traverse against a served map generation: the query's
// descriptors (kDefault mode, the map's L), the map's PCA (centred with the
// reference mean), L2 normalisation, top-K search on the map's index and
// candidate SeqMatch whose diagonals never cross the map's traverses.
// Pure function of its inputs; safe to call concurrently on one snapshot.
#pragma once

#include <cstdint>
#include <limits>
#include <optional>
#include <vector>

#include "deltamap/api/map_store.h"
#include "deltamap/api/session_types.h"
#include "deltamap/index/seqmatch.h"

namespace deltamap::api {

struct MatchParams {
  int seqmatch_length = 0;  // 0 = the map's default; 1 = single frame
  int candidates = 10;      // top-K per frame voted onto diagonals
  bool causal = false;      // SeqMatch window ends at the query frame (as a session)
  // kFilter, kRaw: the frames go through a session's pipeline (FrameStream)
  // with that method, so a batch match equals a session's final answers
  // frame for frame (the latest answer per centre); seqmatch_length,
  // candidates and causal do not apply. kSeqMatch: SeqMatch as above.
  // Unset: SeqMatch when any of SeqMatch's own fields (seqmatch_length,
  // causal, velocities, ranked) is set, else the map's method
  // (MapConfig::sequence); another method with one of them is
  // kInvalidArgument (it would be ignored).
  std::optional<SequenceMethod> sequence;
  int lag = -1;                    // the filter's fixed lag (-1 = 3)
  std::vector<double> velocities;  // SeqMatch slopes; empty = the straight diagonal
  bool ranked = false;             // the caller lists each frame's top-K (SeqMatch's candidates)
  // Looked at every few dozen frames; once stopped, MatchQuery returns
  // stop->status(). Null: runs to the end.
  StopToken* stop = nullptr;
};

// The method MatchQuery runs for these parameters on this map (see
// MatchParams::sequence); kInvalidArgument for the filter with SeqMatch fields.
Result<SequenceMethod> ResolveMatchMethod(const MapSnapshot& map, const MatchParams& params);

// One answer per query frame, in order: seq = the query frame; with a
// match, centre = seq and current_frame_estimate = frame (no lag); the
// sequence fields for a session method; `ranked` with params.ranked.
// Errors: dimension mismatch, non-finite frames, fewer frames than L.
Result<std::vector<FrameAnswer>> MatchQuery(const MapSnapshot& map, index::MatrixView frames, const MatchParams& params);

// Cosine distances between the query's descriptors (as MatchQuery forms
// them) and the stored vectors of traverse `traverse`: query frames x
// reference frames, float32, NaN where either side has no descriptor (the
// boundary frames). For looking at, not for matching.
// kUnprocessable when the matrix would exceed max_entries; stop->status()
// once `stop` is stopped (looked at every 256 query frames).
Result<index::Matrix> DistanceMatrix(const MapSnapshot& map, index::MatrixView frames, size_t traverse,
                                     size_t max_entries, StopToken* stop = nullptr);

}  // namespace deltamap::api
