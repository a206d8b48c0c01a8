#include "deltamap/api/matcher.h"

#include "deltamap/api/frame_stream.h"
#include "place_match.h"

#include <algorithm>
#include <limits>

namespace deltamap::api {

namespace {

// The query's vectors in the map's space (MapSnapshot::space()).
Result<index::Sequence> QueryVectors(const MapSnapshot& map, index::MatrixView frames) {
  if (!map.index) return Status::FailedPrecondition("map '" + map.name + "' has no committed traverse");
  if (frames.dim() != map.config.dim) {
    return Status::Unprocessable("dimension mismatch: map '" + map.name + "' takes " + std::to_string(map.config.dim) +
                                 "-D descriptors, query has " + std::to_string(frames.dim()));
  }
  return map.space().Encode(frames);
}

// Query rows per step of a stoppable computation.
constexpr size_t kStopStride = 256;

}  // namespace

Result<index::Matrix> DistanceMatrix(const MapSnapshot& map, index::MatrixView frames, size_t traverse,
                                     size_t max_entries, StopToken* stop) {
  if (traverse >= map.traverses.size()) return Status::NotFound("no such traverse");
  const TraverseInfo& ti = map.traverses[traverse];
  if (frames.rows() * ti.frames > max_entries) {
    return Status::Unprocessable("a " + std::to_string(frames.rows()) + " x " + std::to_string(ti.frames) +
                                 " distance matrix exceeds the limit of " + std::to_string(max_entries) + " entries");
  }
  DELTAMAP_ASSIGN_OR_RETURN(const index::Sequence seq, QueryVectors(map, frames));
  const index::Matrix& q = seq.vectors;
  const index::MatrixView ref = map.index->vectors().Slice(ti.row_offset, ti.rows);
  index::Matrix out(frames.rows(), ti.frames);
  std::fill(out.data(), out.data() + out.rows() * out.dim(), std::numeric_limits<float>::quiet_NaN());
  index::Matrix d;
  for (size_t j0 = 0; j0 < q.rows(); j0 += kStopStride) {
    if (Stopped(stop)) return stop->status();
    const size_t n = std::min(kStopStride, q.rows() - j0);
    DELTAMAP_RETURN_IF_ERROR(index::CosineDistanceMatrix(q.view().Slice(j0, n), ref, &d));
    for (size_t j = 0; j < n; ++j) {
      float* row = out.row(static_cast<size_t>(seq.centre(j0 + j)));
      for (size_t r = 0; r < ti.rows; ++r) row[static_cast<size_t>(ti.first_centre) + r] = d.at(j, r);
    }
  }
  return out;
}

namespace {

// Query frame f before any match: its own seq, no centre, no match, and
// infinite scores (what a CSV of matches shows for a boundary frame).
FrameAnswer Unmatched(size_t f) {
  FrameAnswer a;
  a.seq = f;
  a.status = FrameStatus::kNoMatch;
  a.score = a.single_frame_score = std::numeric_limits<float>::infinity();
  return a;
}

// Where the match of query frame a->seq is: stored row `row` (PlaceMatch
// with the centre at the frame itself, so the current frame is the match: a
// batch has no lag).
void PlaceBatchMatch(const MapSnapshot& map, int64_t row, FrameAnswer* a) {
  a->centre = static_cast<int64_t>(a->seq);
  PlaceMatch(map, row, 1.0f, a);
}

// A session method (the filter, raw): the frames through one session
// stream; the latest answer for each centre stands (revisions overwrite the
// first answer, but keep its single-frame score).
Result<std::vector<FrameAnswer>> StreamQuery(const MapSnapshot& map, index::MatrixView frames, SequenceMethod method,
                                             const MatchParams& params) {
  if (!map.index) return Status::FailedPrecondition("map '" + map.name + "' has no committed traverse");
  if (frames.dim() != map.config.dim) {
    return Status::Unprocessable("dimension mismatch: map '" + map.name + "' takes " + std::to_string(map.config.dim) +
                                 "-D descriptors, query has " + std::to_string(frames.dim()));
  }
  // FrameStream requires finite frames, as a session checks them per batch.
  if (const int64_t bad = index::FirstNonFiniteRow(frames); bad >= 0) {
    return Status::Unprocessable("frame " + std::to_string(bad) + " contains NaN or Inf");
  }
  if (params.lag < -1 || params.lag > 20) return Status::InvalidArgument("lag must be in [0, 20]");
  SessionOptions so;
  so.sequence = method;
  so.lag = params.lag;
  // FrameStream holds a shared_ptr; this one does not own `map`, which
  // outlives the call.
  FrameStream stream(std::shared_ptr<const MapSnapshot>(std::shared_ptr<const MapSnapshot>(), &map), so);
  std::vector<FrameAnswer> results;
  results.reserve(2 * frames.rows());
  for (size_t f0 = 0; f0 < frames.rows(); f0 += kStopStride / 8) {  // the filter costs more per frame
    if (Stopped(params.stop)) return params.stop->status();
    const size_t n = std::min(kStopStride / 8, frames.rows() - f0);
    stream.PushBatch(frames.Slice(f0, n), f0, &results);
  }
  std::vector<FrameAnswer> out(frames.rows());
  for (size_t f = 0; f < out.size(); ++f) out[f] = Unmatched(f);
  for (const FrameAnswer& r : results) {
    if (r.centre < 0 || r.centre >= static_cast<int64_t>(out.size()) || !r.has_match) continue;
    FrameAnswer& m = out[static_cast<size_t>(r.centre)];
    const TraverseInfo& ti = map.traverses[static_cast<size_t>(r.traverse)];
    PlaceBatchMatch(map, static_cast<int64_t>(ti.row_offset) + (r.frame - ti.first_centre), &m);
    m.status = r.status;
    m.score = r.score;
    if (!r.revised) m.single_frame_score = r.single_frame_score;
    m.ratio = r.ratio;
    m.method = r.method;
    m.accepted = r.accepted;
    m.confidence = r.confidence;
    m.velocity = r.velocity;
  }
  return out;
}

// The map's top-k of every query row, kStopStride rows per search, looking
// at `stop` between them.
Status SearchStoppable(const MapSnapshot& map, index::MatrixView q, size_t k, StopToken* stop, index::Neighbors* nn) {
  if (!stop) return map.index->Search(q, k, nn);
  nn->queries = q.rows();
  nn->k = k;
  nn->ids.clear();
  nn->distances.clear();
  index::Neighbors part;
  for (size_t j0 = 0; j0 < q.rows(); j0 += kStopStride) {
    if (stop->stopped()) return stop->status();
    DELTAMAP_RETURN_IF_ERROR(map.index->Search(q.Slice(j0, std::min(kStopStride, q.rows() - j0)), k, &part));
    nn->ids.insert(nn->ids.end(), part.ids.begin(), part.ids.end());
    nn->distances.insert(nn->distances.end(), part.distances.begin(), part.distances.end());
  }
  return Status::Ok();
}

}  // namespace

Result<SequenceMethod> ResolveMatchMethod(const MapSnapshot& map, const MatchParams& params) {
  const bool seqmatch_fields =
      params.seqmatch_length > 0 || params.causal || !params.velocities.empty() || params.ranked;
  if (!params.sequence) return seqmatch_fields ? SequenceMethod::kSeqMatch : map.config.sequence;
  if (*params.sequence != SequenceMethod::kSeqMatch && seqmatch_fields) {
    return Status::InvalidArgument("seqmatch_length, causal, velocities and ranked apply to sequence=seqmatch, not to " +
                                   std::string(SequenceMethodName(*params.sequence)));
  }
  return *params.sequence;
}

Result<std::vector<FrameAnswer>> MatchQuery(const MapSnapshot& map, index::MatrixView frames,
                                            const MatchParams& params) {
  DELTAMAP_ASSIGN_OR_RETURN(const SequenceMethod method, ResolveMatchMethod(map, params));
  if (method != SequenceMethod::kSeqMatch) return StreamQuery(map, frames, method, params);
  if (params.candidates < 1 || params.candidates > 1000)
    return Status::InvalidArgument("candidates must be in [1, 1000]");
  DELTAMAP_ASSIGN_OR_RETURN(const index::Sequence seq, QueryVectors(map, frames));
  const index::Matrix& q = seq.vectors;
  index::Neighbors nn;
  const size_t k = static_cast<size_t>(params.candidates);
  DELTAMAP_RETURN_IF_ERROR(SearchStoppable(map, q.view(), k, params.stop, &nn));
  index::SeqMatchOptions so;
  so.length = params.seqmatch_length > 0 ? params.seqmatch_length : map.config.seqmatch_length;
  so.alignment = params.causal ? index::SeqAlignment::kCausal : index::SeqAlignment::kCentred;
  so.top_k = params.candidates;
  so.stop = params.stop;
  DELTAMAP_RETURN_IF_ERROR(CheckVelocities(params.velocities));
  so.velocities = params.velocities;
  std::vector<index::SeqMatch> matches;
  std::vector<int64_t> ranked;
  if (so.length > 1) {
    DELTAMAP_ASSIGN_OR_RETURN(index::SeqMatchResult r,
                              index::SeqMatchCandidates(map.index->vectors(), q.view(), nn, so, map.segment_starts));
    matches = std::move(r.matches);
    ranked = std::move(r.ranked);
  } else {
    matches.resize(q.rows());
    for (size_t j = 0; j < q.rows(); ++j) matches[j] = index::SingleFrameMatch(nn, j, so.ratio_window);
    ranked = nn.ids;
  }
  std::vector<FrameAnswer> out(frames.rows());
  for (size_t f = 0; f < out.size(); ++f) {
    out[f] = Unmatched(f);
    if (params.ranked) out[f].ranked.emplace();  // empty for frames without a match
  }
  for (size_t j = 0; j < q.rows(); ++j) {
    FrameAnswer& m = out[static_cast<size_t>(seq.centre(j))];
    const index::SeqMatch& s = matches[j];
    if (s.ref < 0) continue;
    PlaceBatchMatch(map, s.ref, &m);
    m.status = FrameStatus::kMatched;
    m.score = s.score;
    m.single_frame_score = s.single_frame_score;
    m.ratio = s.ratio;
    if (!params.ranked) continue;
    for (size_t r = 0; r < k; ++r) {
      if (ranked[j * k + r] >= 0) m.ranked->push_back(map.Locate(static_cast<uint64_t>(ranked[j * k + r])).second);
    }
  }
  return out;
}

}  // namespace deltamap::api
