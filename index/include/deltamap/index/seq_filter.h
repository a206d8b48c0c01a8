// SequenceFilter: a velocity-state HMM over reference positions, the
// sequence method for streams that drive at varying speed and stop.
//
// State: alpha[k][i], the probability that the vehicle is at reference row i
// moving at velocity V[k] (reference frames per query frame). For each new
// query delta, with d_i = 1 - cos(ref_i, query) over every reference row:
//   emission   l_i = -lambda * z_i, z the column's z-score (population std);
//              no emission (l = 0) when ||query delta|| < tau * reference_norm
//              (a still vehicle's delta carries no place) or when std(d) = 0
//   proposal   S_i = min over v in proposal_velocities of the mean of
//              d^(c-k)[i - round(k v)], k = 0..proposal_length-1, over pairs
//              inside i's traverse (at least half of them);
//              q_i proportional to exp(-kappa * zscore(S)_i)  (uniform when off)
//   predict    b[k][i] = (1-f_k) alpha[k][i-n_k] + f_k alpha[k][i-n_k-1],
//              n_k = floor(V[k]), f_k = V[k] - n_k, nothing from before the
//              traverse's start; c[k] = (1-2 rho) b[k] + rho b[k-1] + rho b[k+1]
//              (an end velocity keeps its missing neighbour's share);
//              c /= sum(c) (mass that ran off a traverse's end is dropped);
//              alpha-[k][i] = (1 - eps) c[k][i] + eps q_i / K
//   update     alpha = alpha- * exp(l - max l), normalised
//   output     p_i = sum_k alpha[k][i]; match = argmax p;
//              confidence = sum of p within +-confidence_window of the match
//              (same traverse); velocity = sum_k V[k] sum_i alpha[k][i]
// Fixed-lag smoothing revises step s = c - lag at step c with a backward pass
// over the emissions and proposals of s+1..c (docs/algorithms.md has the
// equations). Several traverses: positions of one traverse never pass mass to
// another (their ends behave like the map's end).
//
// Dense: O(K N) state and work per step, N = reference rows. Not thread-safe.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <utility>
#include <vector>

#include "deltamap/base/status.h"
#include "deltamap/index/matrix.h"

namespace deltamap::index {

struct FilterOptions {
  std::vector<double> velocities = {0.67, 0.75, 0.8, 0.9, 1.0, 1.1, 1.25, 1.33, 1.5};  // V, ascending
  double lambda = 0.2;       // emission sharpness on column z-scores. Default: 0.2.
  double rho = 0.01;         // per-step probability of moving to each neighbouring velocity. Default: 0.01.
  double tau = 0.25;         // gate: no emission below tau x the reference's median delta norm. Default: 0.25.
  double epsilon = 0.01;     // relocalisation mass. Default: 0.01.
  bool proposal = true;      // relocalise towards the proposal (else uniformly). Default: true.
  double kappa = 2.0;        // proposal sharpness. Default: 2.
  int proposal_length = 10;  // Ls of the proposal. Default: 10.
  std::vector<double> proposal_velocities = {0.8, 0.9, 1.0, 1.1, 1.25};  // V5
  int confidence_window = 5;  // frames either side of the match counted into the confidence. Default: 5.
  int lag = 3;                // fixed-lag smoothing, steps; 0 = none. Default: 3.
};

Status ValidateFilterOptions(const FilterOptions& o);

struct FilterEstimate {
  int64_t step = -1;         // the query step (0-based) this estimate is for
  int64_t ref = -1;          // most probable reference row
  double confidence = 0.0;   // posterior mass within +-confidence_window of ref, in [0, 1]
  double velocity = 1.0;     // posterior mean velocity, reference frames per query frame
  bool informative = false;  // the step's query delta gave an emission (not gated, std > 0)
};

// A stretch of a filter's posterior: rows [lo, lo + width) of one traverse,
// the state of velocity k at row lo + i at a[k * stride + i].
struct PosteriorSpan {
  int64_t lo = 0;
  size_t width = 0, stride = 0;
  const double* a = nullptr;
};

struct FilterStep {
  FilterEstimate now;                     // this step, filtered
  std::optional<FilterEstimate> revised;  // step - lag, smoothed (lag > 0, once step >= lag)
};

class SequenceFilter {
 public:
  // n_ref rows; segment_starts: row offset of each traverse (empty = one);
  // reference_norm: median norm of the reference deltas before
  // normalisation, in the space queries are measured in (0 = no gate).
  // REQUIRES ValidateFilterOptions(opts).ok(), n_ref > 0.
  SequenceFilter(size_t n_ref, FilterOptions opts, std::vector<int64_t> segment_starts, double reference_norm);

  // dist: n_ref cosine distances of the next query delta to every reference
  // row; query_norm: that delta's norm before normalisation. Allocates
  // nothing once the first lag + 1 and proposal_length steps are behind it.
  FilterStep Push(std::span<const float> dist, double query_norm);

  int64_t steps() const { return step_; }
  // Current posterior over positions (sum over velocities), n_ref values summing to 1.
  std::vector<double> Marginal() const;

 private:
  // One step as the smoothing pass needs it; a ring of lag + 1 of them is
  // kept, their buffers reused.
  struct Past {
    std::vector<double> alpha;     // K x N after the update
    std::vector<double> emission;  // N factors exp(l - max l), when has_emission
    std::vector<double> proposal;  // N, sums to 1, when has_proposal (else uniform)
    bool has_emission = false, has_proposal = false;
  };

  void Predict(const Past& now);
  void Update(const Past& now);
  bool Emission(std::span<const float> dist, double query_norm, std::vector<double>* out) const;
  bool Proposal(std::span<const float> dist, std::vector<double>* out);
  const float* Column(size_t age) const;  // the distance column `age` steps back (0 = newest)
  FilterEstimate Estimate(const std::vector<double>& weights, int64_t step, bool informative);
  FilterEstimate Smoothed();
  Past& PastAt(size_t i) { return past_[(past_head_ + i) % past_.size()]; }  // 0 = oldest kept

  size_t n_ = 0, k_ = 0;
  FilterOptions opts_;
  std::vector<std::pair<int64_t, int64_t>> segments_;  // [begin, end) rows of each traverse
  double gate_ = 0.0;
  std::vector<double> alpha_, scratch_;
  // The last proposal_length distance columns: a ring, ring_next_ the slot the next one goes to.
  std::vector<std::vector<float>> ring_;
  size_t ring_next_ = 0, ring_size_ = 0;
  std::vector<Past> past_;  // lag + 1 slots
  size_t past_head_ = 0, past_size_ = 0;
  // Scratch of the estimate and the smoothing pass.
  std::vector<double> marginal_, beta_, g_, h_, score_;
  int64_t step_ = 0;
};

// Median L2 norm of the rows (the reference's delta norm for the gate).
double MedianRowNorm(MatrixView rows);

// A whole query run through one filter: dist is n_ref x n_q (rows =
// reference, as CosineDistanceMatrix gives), query_norms one per column.
// Returns each column's final estimate: smoothed where the lag allows, the
// filtered one for the last `lag` columns. Equal to pushing the columns one
// by one (it does exactly that).
std::vector<FilterEstimate> FilterAll(const Matrix& dist, std::span<const double> query_norms,
                                      const FilterOptions& opts, std::vector<int64_t> segment_starts,
                                      double reference_norm);

}  // namespace deltamap::index
