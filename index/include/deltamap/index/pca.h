// PCA: fit on the reference traverse (its delta descriptors, or whatever the
// caller passes), centre with the reference mean, keep k components.
//
// Project(x) = (x - mean) * W^T with W the k x dim component matrix (rows
// orthonormal, deterministic sign: each row's largest-magnitude entry is
// positive), or x * W^T for a Pca fitted with centre = false: the basis is
// still the principal axes about the mean, but projections keep the origin.
// That is right for zero-sum descriptors (deltas), whose expected value is
// zero: their sample mean is estimation noise, and subtracting it maps every
// small delta (a vehicle standing still) onto one shared direction, -mean W^T,
// that all such frames on both sides then match at distance ~0. Because the delta kernel is linear and zero-sum, the
// delta of projected frames equals the projected delta up to the constant mean * W^T, which ProjectedMean() returns: a
// session can project each raw frame with ProjectNoCentre, take deltas in k dimensions and subtract it.
//
// Fit picks an exact covariance eigen-decomposition for small dim and a
// randomised subspace iteration (Halko et al.) for large dim; both stream the
// data in row blocks, so memory is O(dim * (k + oversample) + n * (k + oversample)).
// A fitted Pca is immutable and safe to use from many threads.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "deltamap/base/status.h"
#include "deltamap/index/matrix.h"

namespace deltamap::index {

struct PcaOptions {
  int components = 128;  // k; REQUIRES 1 <= k <= min(rows, dim)
  enum class Method { kAuto, kExact, kRandomized } method = Method::kAuto;
  int oversample = 10;       // randomised only: extra subspace columns. Default: 10.
  int power_iterations = 2;  // randomised only: more = more accurate, each costs 2 passes. Default: 2.
  uint64_t seed = 301;       // randomised only: the test matrix seed (fits are deterministic).
  bool centre = true;        // Project subtracts the mean (false: see above). Default: true.
  // Shrinkage whitening: component j is scaled by 1 / sqrt(ev_j + a * mean(ev))
  // (ev_j its variance, mean(ev) the mean variance over all input
  // dimensions), so the dominant directions no longer swamp cosine
  // distances; a = whiten > 0. Default: 0 (off).
  double whiten = 0.0;
};

class Pca {
 public:
  Pca() = default;

  static Result<Pca> Fit(MatrixView data, const PcaOptions& opts);

  size_t input_dim() const { return dim_; }
  size_t components() const { return k_; }
  const std::vector<float>& mean() const { return mean_; }
  // k x dim, row-major.
  const Matrix& basis() const { return basis_; }
  // Whether Project subtracts the mean.
  bool centres() const { return centre_; }
  // The whitening shrinkage a (0 = none); projections are then scaled per component.
  double whitening() const { return whiten_; }
  // mean * W^T (whitened), k floats (zeros when !centres()): what Project subtracts.
  const std::vector<float>& projected_mean() const { return projected_mean_; }
  // Variance captured by each component (descending) and its sum over the total.
  const std::vector<double>& explained_variance() const { return explained_variance_; }
  double explained_variance_ratio() const;
  double total_variance() const { return total_variance_; }
  uint64_t fitted_rows() const { return fitted_rows_; }

  // out = (x - mean) W^T (x W^T when !centres()), x.rows() x k.
  // REQUIRES x.dim() == input_dim().
  Status Project(MatrixView x, Matrix* out) const;
  // out = x W^T (no centring), for streams whose deltas cancel the mean.
  Status ProjectNoCentre(MatrixView x, Matrix* out) const;
  // Same, with every output row bit-identical whatever the batch it came in
  // (for streams, whose vehicles batch frames as they please).
  Status ProjectNoCentreRowStable(MatrixView x, Matrix* out) const;

  // Self-describing bytes (magic, version, shapes, CRC-32). Deserialize
  // returns kCorruption for anything damaged or truncated.
  std::string Serialize() const;
  static Result<Pca> Deserialize(std::string_view bytes);

 private:
  size_t dim_ = 0;
  size_t k_ = 0;
  uint64_t fitted_rows_ = 0;
  double total_variance_ = 0.0;
  bool centre_ = true;
  double whiten_ = 0.0;
  std::vector<float> mean_;
  Matrix basis_;
  Matrix whitened_;  // basis_ with row j scaled by the whitening factor (empty without whitening)
  const Matrix& projection() const { return whiten_ > 0 ? whitened_ : basis_; }
  std::vector<float> projected_mean_;
  std::vector<double> explained_variance_;
  void FinishInit();
};

}  // namespace deltamap::index
