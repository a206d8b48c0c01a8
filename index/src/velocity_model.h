// The velocity-state model that the dense (seq_filter.cc) and the sparse
// (sparse_filter.cc) filters share: the traverses as row segments, the
// motion step (shift by velocity, velocity mixing), the emission factor and
// the estimate read off a posterior. Internal to index/.
//
// A posterior is K x w doubles, row-major by velocity (state [k][i] at
// a[k * stride + i]); the dense filter holds one over all N rows, the sparse
// one a band per hypothesis. Every function here does its arithmetic in one
// fixed order, so both filters give the same bits for the same states.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <span>
#include <utility>
#include <vector>

#include "deltamap/index/seq_filter.h"

namespace deltamap::index::velocity {

// At most this many velocities (ValidateFilterOptions).
inline constexpr size_t kMaxVelocities = 64;

// [begin, end) rows of one traverse.
using Segment = std::pair<int64_t, int64_t>;

// The map's rows cut into traverses, in order; positions of one segment
// never pass mass to another (their ends behave like the map's end).
// `starts`: the row offset of each traverse (empty = one); entries out of
// [0, rows] are clamped, repeats dropped.
std::vector<Segment> MakeSegments(size_t rows, std::span<const int64_t> starts);
// The segment holding `row`. REQUIRES 0 <= row < the rows segs tile.
Segment SegmentOf(std::span<const Segment> segs, int64_t row);

// One velocity's forward shift: dst[i] = (1 - f) src[i - n] + f src[i - n - 1]
// for i in [0, dst_len), n = floor(v), f = v - n; a source index outside
// [0, src_len) contributes nothing. dst index 0 and src index 0 are the
// same row.
void Shift(const double* src, size_t src_len, double v, double* dst, size_t dst_len);

// The backward (smoothing) counterpart inside one segment of `len` rows:
// dst[i] = (1 - f) src[i + n] + f src[i + n + 1], indices past the end
// contributing nothing.
void ShiftBack(const double* src, size_t len, double v, double* dst);

// out[k] = (1 - 2 rho) in[k] + rho in[k-1] + rho in[k+1] over K velocity
// rows of w states each (out is overwritten; an end velocity keeps the share
// that would go to its missing neighbour). Mass-preserving and symmetric, so
// the backward pass uses it unchanged. REQUIRES in != out.
void MixVelocities(const double* in, size_t K, size_t w, double rho, double* out);

// A state's emission factor exp(-lambda (d - centre) / sd): d a cosine
// distance, sd the spread of the step's distances and `centre` any constant
// of the step (it cancels when the posterior is normalised).
inline double EmissionFactor(double d, double centre, double sd, double lambda) {
  return std::exp(-lambda * (d - centre) / sd);
}

// A stretch of posterior (seq_filter.h).
using Band = PosteriorSpan;

// The estimate of a posterior held as bands sorted by row (disjoint): the
// row of the largest marginal p_i = sum_k a[k][i] (the first on ties), the
// mass within +-window of it inside its segment over the total (confidence),
// and the posterior mean velocity. *marginal is scratch. No estimate (ref
// -1) when the total is not positive.
FilterEstimate EstimateOf(std::span<const Band> bands, const std::vector<double>& velocities, std::span<const Segment> segs,
                          int window, int64_t step, bool informative, std::vector<double>* marginal);

}  // namespace deltamap::index::velocity
