// Synthetic traverses for tests and benchmarks (no data files needed).
//
// A route is a smooth random walk in descriptor space: a mean-reverting
// (Ornstein-Uhlenbeck) process p(s) over route position s, plus a large
// appearance component b shared by every place. The reference traverse
// samples the route at speed 1 (frame i at s = i). The query traverse sees
// the route under a changed condition, y = g (.) (b + p(s)) + c + noise,
// with per-dimension gains g, a constant offset c (the "day/night" shift
// that breaks raw matching) and its own noise, driven at a speed that varies
// smoothly in [speed_min, speed_max]. Deterministic for a given seed.
#pragma once

#include <cstdint>
#include <vector>

#include "deltamap/index/matrix.h"

namespace deltamap::index {

struct SyntheticOptions {
  size_t dim = 64;
  size_t reference_frames = 2000;
  double correlation = 0.9;  // OU coefficient per frame; closer to 1 = smoother route
  double appearance = 2.0;   // scale of the shared appearance b relative to p
  double ref_noise = 0.15;   // per-frame noise, reference
  double query_noise = 2.0;  // per-frame noise, query
  double offset = 3.0;       // condition offset c, per-dimension std
  double gain_spread = 0.3;  // condition gains g = 1 + gain_spread * N(0,1)
  double speed_min = 0.8;    // query speed range (reference frames per query frame)
  double speed_max = 1.2;
  double speed_period = 400;     // query frames per full speed cycle
  double frame_spacing_m = 5.0;  // metres between reference frames, for positions
  // Route variation in dimension c is scaled by (1 + c)^-spectrum_decay, the
  // decaying spectrum of PCA-reduced descriptors. 0 = white (every dimension
  // equal, the hardest case for trees).
  double spectrum_decay = 0.0;
  uint64_t seed = 7;
};

struct SyntheticPair {
  Matrix reference;                   // reference_frames x dim
  Matrix query;                       // query frames x dim (covers the same route)
  std::vector<int64_t> ground_truth;  // nearest reference frame of each query frame
  std::vector<double> reference_xy;   // reference_frames x 2, metres
  std::vector<double> query_xy;       // query frames x 2, metres
};

SyntheticPair MakeSyntheticPair(const SyntheticOptions& opts);

// A single traverse of n route-like frames (the reference side of
// MakeSyntheticPair), cheap enough for million-frame benchmarks.
Matrix MakeSyntheticTraverse(size_t n, size_t dim, double correlation, uint64_t seed);

}  // namespace deltamap::index
