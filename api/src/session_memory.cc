// EstimateSessionBytes: what a session holds once warm, for its budget.
#include <algorithm>

#include "deltamap/api/session.h"
#include "sequence_stage.h"

namespace deltamap::api {
namespace {

// One answer as a session keeps it (its last batch, its trace ring):
// FrameAnswer and the strings and vectors it owns.
constexpr uint64_t kAnswerBytes = 320;
// Doubles per stored row of the dense filter: 11 per lag step (9 velocity
// states of the posterior and the smoother's buffers, the lag's past
// posteriors, emissions and proposals), and 24 besides (the proposal's ring
// of 10 distance columns, its scratch). Fitted to the RSS of 30 sessions at
// lags 3 and 20 on 20,000 rows (docs/reliability.md).
constexpr uint64_t kDenseDoublesPerLag = 11, kDenseDoubles = 24;
// The sparse filter's support at most: 8 bands of 2,048 rows, 9 velocities.
constexpr uint64_t kSparseRows = 8 * 2048, kVelocities = 9;

}  // namespace

uint64_t EstimateSessionBytes(const MapSnapshot& map, const SessionOptions& opts, size_t max_batch_frames) {
  const StageOptions o = ResolveStageOptions(map, opts);
  const uint64_t dim = map.config.dim, stored = std::max<uint64_t>(map.stored_dim, 1);
  const uint64_t window = static_cast<uint64_t>(std::max(map.config.delta_length, 1)) + 1;
  const uint64_t lag = static_cast<uint64_t>(opts.lag >= 0 ? opts.lag : 3);
  const uint64_t k = static_cast<uint64_t>(std::max(opts.candidates, 1));
  // The encoder's window of input frames and its projected deltas, the
  // candidate search's lists, the last batch's answers (with revisions) and
  // the trace ring.
  uint64_t bytes = window * (dim + stored) * sizeof(float) * 2 + k * 64 +
                   2 * static_cast<uint64_t>(max_batch_frames) * kAnswerBytes + kSessionTraceLength * kAnswerBytes;
  const uint64_t n = map.rows();
  if (o.method == SequenceMethod::kFilter && n <= opts.dense_filter_max_rows) {
    bytes += n * (8 * (kDenseDoublesPerLag * (lag + 3) + kDenseDoubles) + sizeof(float));  // and a distance
  } else if (o.method == SequenceMethod::kFilter) {
    // The support's posterior and scratch, and the lag's past emissions.
    bytes += kSparseRows * 8 * (2 * kVelocities + lag + 1);
  } else {
    const uint64_t ls = static_cast<uint64_t>(std::max(opts.seqmatch_length > 0 ? opts.seqmatch_length
                                                                                : map.config.seqmatch_length,
                                                       1));
    bytes += ls * (k * 16 + stored * sizeof(float));  // SeqMatch's last Ls top-K lists and query vectors
  }
  return bytes;
}

}  // namespace deltamap::api
