// SparseSequenceFilter: the velocity-state filter (seq_filter.h) on a
// sparse support, for maps too large to hold K x N state per session.
//
// The posterior lives on bands: row intervals (each inside one traverse)
// around the strongest hypotheses. Per query delta:
//  - predict inside each band, as the dense filter does (a band first grows
//    by ceil(max V) + 1 rows at its far end, so mass can move forward);
//  - seeds (the top candidates of a search of the whole map, given by the
//    caller) open bands of +-band_half_width rows where there are none; the
//    relocalisation mass eps is spread uniformly over the seeds' rows
//    instead of the dense filter's velocity-SeqMatch proposal over every row
//    (a step without seeds relocalises nothing);
//  - a new band first replays the last `replay` query deltas (kept by the
//    filter with their z-score statistics and normalisers): it starts with
//    eps over its rows that many steps back and goes through the same
//    predict and emission steps the support went through, so it arrives
//    with the evidence the dense filter would have given those rows. A
//    kidnapped vehicle's true place, once seeded, outweighs at once the
//    stale bands that no emission has favoured since the jump. A seed inside
//    a band is replayed too, each state keeping the larger of the band's
//    mass and the replay's (seeds within W/2 of a replayed one share it).
//    Only seeds that a straight run of those deltas supports are used
//    (replay_min_evidence); the rest of a top-K list is skipped while the
//    filter has bands (with none, they open bands with eps);
//  - distances are computed exactly on the support only; the column's mean
//    and std for the z-score come from a fixed, evenly spaced sample of the
//    reference (sample_rows rows, the same every step);
//  - after the update, band edges carrying less than edge_floor x the
//    largest row mass are trimmed (never within +-band_half_width of a
//    band's peak), a band is cut to max_band_rows around its peak, bands
//    with less than band_floor of the mass are dropped,
//    at most max_bands are kept (by mass), and the posterior renormalised.
// No fixed-lag smoothing: every answer is final at once (lag 0).
// Cost per step: about (bands x (2 W + 1) + sample_rows) dot products plus
// the dense filter's work on the support, and replay x (2 W + 1 + replay x
// max V) dot products per new band. Memory: (replay + sample_rows) x dim
// floats besides the support. Not thread-safe.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "deltamap/index/matrix.h"
#include "deltamap/index/seq_filter.h"

namespace deltamap::index {

struct SparseFilterOptions {
  FilterOptions filter;      // lambda, rho, tau, epsilon, velocities, confidence_window (lag and proposal unused)
  int band_half_width = 64;  // rows either side of a seed or a peak. Default: 64.
  int max_bands = 8;         // strongest hypotheses kept. Default: 8.
  double band_floor = 1e-4;  // a band with less posterior mass is dropped. Default: 1e-4.
  double edge_floor = 1e-6;  // band edges below this x the largest row mass are trimmed. Default: 1e-6.
  int max_band_rows = 2048;  // a band is cut to this many rows around its peak. Default: 2048.
  size_t sample_rows = 256;  // reference rows for the z-score's mean and std. Default: 256.
  int replay = 10;           // past query deltas a new band replays (0 = none). Default: 10.
  // Only seeds with at least this much evidence along a straight run into
  // them over those deltas (minus the mean z-score, best of the proposal
  // velocities) are replayed; the others are skipped while the filter has
  // bands, and open a band with eps when it has none. Default: 1.
  double replay_min_evidence = 1.0;
};

Status ValidateSparseFilterOptions(const SparseFilterOptions& o);

class SparseSequenceFilter {
 public:
  // ref: the map's stored vectors (unit rows), outliving the filter;
  // segment_starts and reference_norm as for SequenceFilter.
  // REQUIRES ValidateSparseFilterOptions(opts).ok(), ref.rows() > 0.
  SparseSequenceFilter(MatrixView ref, SparseFilterOptions opts, std::vector<int64_t> segment_starts,
                       double reference_norm);

  // q: the query delta (ref.dim() floats, unit); query_norm its norm before
  // normalisation; seeds: candidate rows from a search of the whole map
  // (may be empty between searches; -1 entries are ignored).
  FilterEstimate Push(const float* q, double query_norm, std::span<const int64_t> seeds);

  // Rows currently in the support, and the number of bands.
  size_t support_rows() const;
  size_t bands() const { return bands_.size(); }
  // Mass of the strongest band (1 when the posterior sits in one place).
  double top_band_mass() const;

 private:
  struct Band {
    int64_t lo = 0, hi = 0;  // rows [lo, hi), inside one segment
    std::vector<double> a;   // K x (hi - lo), row-major by velocity
    size_t width() const { return static_cast<size_t>(hi - lo); }
  };
  struct Past {  // one step's query delta and what its update did
    std::vector<float> q;
    bool informative = false;
    double mean = 0.0, sd = 1.0;  // the z-score's statistics
    double kept = 1.0;            // the factor relocalisation kept the old mass with
    double normaliser = 1.0;      // the posterior's sum after the emission
  };
  std::pair<int64_t, int64_t> SegmentOf(int64_t row) const;
  void Predict();
  int64_t GrowRows() const;  // rows a band grows forward per predict: ceil(max V) + 1
  void PredictBand(Band* b);
  void EmitBand(const float* q, double mean, double sd, Band* b) const;
  Band Replayed(int64_t seed, int64_t lo, int64_t hi);
  Band Fresh(int64_t lo, int64_t hi) const;
  double DiagonalEvidence(int64_t r) const;
  void MaxInto(const Band& rep, Band* b) const;
  void Seed(std::span<const int64_t> seeds, std::vector<int64_t>* seed_rows);
  double Relocalise(const std::vector<int64_t>& seed_rows);
  bool Update(const float* q, double query_norm, double kept);
  void Prune();
  double Trim(const std::vector<double>& p, double edge, Band* b) const;
  void Normalise();
  FilterEstimate Estimate(int64_t step, bool informative);
  void Merge();

  MatrixView ref_;
  SparseFilterOptions opts_;
  size_t k_ = 0;
  std::vector<std::pair<int64_t, int64_t>> segments_;
  std::vector<float> sample_;  // the z-score statistics' rows, contiguous (sample_rows x dim)
  double gate_ = 0.0;
  std::vector<Band> bands_;
  // The last `replay` steps: a ring of replay slots from past_head_, buffers reused.
  std::vector<Past> past_;
  size_t past_head_ = 0, past_size_ = 0;
  const Past& PastAt(size_t j) const { return past_[(past_head_ + j) % past_.size()]; }  // 0 = oldest
  Past& NextPast();  // the slot of a new step: a free one, else the oldest's
  // Scratch, kept between steps so a step allocates nothing in the steady state.
  std::vector<double> shifted_, mixed_, estimate_marginal_;
  std::vector<std::vector<double>> marginals_;
  std::vector<int64_t> seed_rows_;
  std::vector<std::pair<double, size_t>> kept_;
  std::vector<Band> spare_bands_;
  std::vector<PosteriorSpan> views_;
  int64_t step_ = 0;
  int64_t last_ref_ = -1;  // the last answer's row
};

}  // namespace deltamap::index
