#include "deltamap/index/seq_filter.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <numeric>

#include "velocity_model.h"

namespace deltamap::index {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Mean and population standard deviation of the finite values.
std::pair<double, double> MeanStd(std::span<const double> x) {
  double s = 0.0, s2 = 0.0;
  size_t n = 0;
  for (double v : x) {
    if (!std::isfinite(v)) continue;
    s += v;
    s2 += v * v;
    ++n;
  }
  if (n == 0) return {0.0, 0.0};
  const double m = s / static_cast<double>(n);
  return {m, std::sqrt(std::max(0.0, s2 / static_cast<double>(n) - m * m))};
}

void Normalise(std::vector<double>* x) {
  const double s = std::accumulate(x->begin(), x->end(), 0.0);
  if (s <= 0.0 || !std::isfinite(s)) {
    std::fill(x->begin(), x->end(), 1.0 / static_cast<double>(x->size()));
    return;
  }
  for (double& v : *x) v /= s;
}

}  // namespace

Status ValidateFilterOptions(const FilterOptions& o) {
  if (o.velocities.empty() || o.velocities.size() > 64) return Status::InvalidArgument("filter needs 1-64 velocities");
  for (size_t k = 0; k < o.velocities.size(); ++k) {
    const double v = o.velocities[k];
    if (!(v >= 0.0 && v <= 8.0)) return Status::InvalidArgument("filter velocities must be in [0, 8]");
    if (k > 0 && !(v > o.velocities[k - 1])) return Status::InvalidArgument("filter velocities must ascend");
  }
  if (!(o.lambda > 0.0 && o.lambda <= 100.0)) return Status::InvalidArgument("lambda must be in (0, 100]");
  if (!(o.rho >= 0.0 && o.rho <= 0.5)) return Status::InvalidArgument("rho must be in [0, 0.5]");
  if (!(o.tau >= 0.0 && o.tau <= 10.0)) return Status::InvalidArgument("tau must be in [0, 10]");
  if (!(o.epsilon > 0.0 && o.epsilon < 1.0)) return Status::InvalidArgument("epsilon must be in (0, 1)");
  if (!(o.kappa >= 0.0 && o.kappa <= 100.0)) return Status::InvalidArgument("kappa must be in [0, 100]");
  if (o.proposal_length < 1 || o.proposal_length > 1000) {
    return Status::InvalidArgument("proposal length must be in [1, 1000]");
  }
  if (o.proposal_velocities.empty() || o.proposal_velocities.size() > 64) {
    return Status::InvalidArgument("the proposal needs 1-64 velocities");
  }
  for (double v : o.proposal_velocities) {
    if (!(v >= 0.0 && v <= 8.0)) return Status::InvalidArgument("proposal velocities must be in [0, 8]");
  }
  if (o.confidence_window < 0 || o.confidence_window > 10000) {
    return Status::InvalidArgument("confidence window must be in [0, 10000]");
  }
  if (o.lag < 0 || o.lag > 100) return Status::InvalidArgument("lag must be in [0, 100]");
  return Status::Ok();
}

SequenceFilter::SequenceFilter(size_t n_ref, FilterOptions opts, std::vector<int64_t> segment_starts,
                               double reference_norm)
    : n_(n_ref),
      k_(opts.velocities.size()),
      opts_(std::move(opts)),
      segments_(velocity::MakeSegments(n_ref, segment_starts)),
      gate_(opts_.tau * reference_norm) {
  assert(ValidateFilterOptions(opts_).ok() && n_ > 0);
  alpha_.assign(k_ * n_, 1.0 / static_cast<double>(k_ * n_));
  scratch_.resize(k_ * n_);
  ring_.resize(static_cast<size_t>(opts_.proposal_length));
  past_.resize(static_cast<size_t>(opts_.lag) + 1);
}

// The emission factors exp(l - max l) with l = -lambda z into *out; false
// (no emission) when gated or the column has no spread.
bool SequenceFilter::Emission(std::span<const float> dist, double query_norm, std::vector<double>* out) const {
  if (query_norm < gate_) return false;
  out->assign(dist.begin(), dist.end());
  const auto [mean, sd] = MeanStd(*out);
  if (!(sd > 0.0)) return false;
  // The largest l belongs to the smallest d.
  const double dmin = *std::min_element(out->begin(), out->end());
  for (double& v : *out) v = velocity::EmissionFactor(v, dmin, sd, opts_.lambda);
  return true;
}

const float* SequenceFilter::Column(size_t age) const {
  const size_t cap = ring_.size();
  return ring_[(ring_next_ + cap - 1 - age) % cap].data();
}

// The relocalisation proposal into *out; false = uniform.
bool SequenceFilter::Proposal(std::span<const float> dist, std::vector<double>* out) {
  ring_[ring_next_].assign(dist.begin(), dist.end());
  ring_next_ = (ring_next_ + 1) % ring_.size();
  ring_size_ = std::min(ring_size_ + 1, ring_.size());
  if (!opts_.proposal) return false;
  const int64_t have = static_cast<int64_t>(ring_size_);
  const int64_t need = (opts_.proposal_length + 1) / 2;
  out->assign(n_, kInf);
  for (const auto& [sb, se] : segments_) {
    for (int64_t i = sb; i < se; ++i) {
      double best = kInf;
      for (double v : opts_.proposal_velocities) {
        double sum = 0.0;
        int64_t pairs = 0;
        for (int64_t k = 0; k < have; ++k) {
          const int64_t r = i - static_cast<int64_t>(std::lround(static_cast<double>(k) * v));
          if (r < sb) break;
          sum += Column(static_cast<size_t>(k))[r];
          ++pairs;
        }
        if (pairs >= std::min(need, have)) best = std::min(best, sum / static_cast<double>(pairs));
      }
      (*out)[static_cast<size_t>(i)] = best;
    }
  }
  const auto [mean, sd] = MeanStd(*out);
  if (!(sd > 0.0)) return false;
  const double smin = *std::min_element(out->begin(), out->end());
  for (double& s : *out) s = std::isfinite(s) ? std::exp(-opts_.kappa * (s - smin) / sd) : 0.0;
  Normalise(out);
  return true;
}

void SequenceFilter::Predict(const Past& now) {
  for (size_t k = 0; k < k_; ++k) {
    for (const auto& [sb, se] : segments_) {
      const size_t len = static_cast<size_t>(se - sb);
      velocity::Shift(&alpha_[k * n_ + static_cast<size_t>(sb)], len, opts_.velocities[k],
                      &scratch_[k * n_ + static_cast<size_t>(sb)], len);
    }
  }
  velocity::MixVelocities(scratch_.data(), k_, n_, opts_.rho, alpha_.data());
  Normalise(&alpha_);
  const double eps = opts_.epsilon, uniform = 1.0 / static_cast<double>(n_);
  for (size_t k = 0; k < k_; ++k) {
    double* a = &alpha_[k * n_];
    for (size_t i = 0; i < n_; ++i) {
      a[i] = (1.0 - eps) * a[i] + eps * (now.has_proposal ? now.proposal[i] : uniform) / static_cast<double>(k_);
    }
  }
}

void SequenceFilter::Update(const Past& now) {
  if (!now.has_emission) return;
  for (size_t k = 0; k < k_; ++k) {
    double* a = &alpha_[k * n_];
    for (size_t i = 0; i < n_; ++i) a[i] *= now.emission[i];
  }
  Normalise(&alpha_);
}

FilterEstimate SequenceFilter::Estimate(const std::vector<double>& w, int64_t step, bool informative) {
  const velocity::Band all{0, n_, n_, w.data()};
  return velocity::EstimateOf({&all, 1}, opts_.velocities, segments_, opts_.confidence_window, step, informative,
                              &marginal_);
}

// The backward pass over the kept steps after the oldest: beta for the
// oldest kept step s.
FilterEstimate SequenceFilter::Smoothed() {
  std::vector<double>& beta = beta_;
  beta.assign(k_ * n_, 1.0);
  g_.resize(k_ * n_);
  h_.resize(k_ * n_);
  const double eps = opts_.epsilon;
  for (size_t u = past_size_ - 1; u >= 1; --u) {
    const Past& pu = PastAt(u);
    for (size_t k = 0; k < k_; ++k) {
      for (size_t i = 0; i < n_; ++i) g_[k * n_ + i] = beta[k * n_ + i] * (pu.has_emission ? pu.emission[i] : 1.0);
    }
    double relocal = 0.0;  // sum over k', j of q_j g[k'][j], / K
    for (size_t k = 0; k < k_; ++k) {
      for (size_t i = 0; i < n_; ++i) {
        relocal += (pu.has_proposal ? pu.proposal[i] : 1.0 / static_cast<double>(n_)) * g_[k * n_ + i];
      }
    }
    relocal /= static_cast<double>(k_);
    velocity::MixVelocities(g_.data(), k_, n_, opts_.rho, h_.data());
    for (size_t k = 0; k < k_; ++k) {
      for (const auto& [sb, se] : segments_) {
        const size_t at = k * n_ + static_cast<size_t>(sb);
        velocity::ShiftBack(&h_[at], static_cast<size_t>(se - sb), opts_.velocities[k], &beta[at]);
      }
      double* bk = &beta[k * n_];
      for (size_t i = 0; i < n_; ++i) bk[i] = (1.0 - eps) * bk[i] + eps * relocal;
    }
    Normalise(&beta);
  }
  const Past& ps = PastAt(0);
  for (size_t i = 0; i < k_ * n_; ++i) beta[i] *= ps.alpha[i];
  return Estimate(beta, step_ - static_cast<int64_t>(past_size_), ps.has_emission);
}

FilterStep SequenceFilter::Push(std::span<const float> dist, double query_norm) {
  assert(dist.size() == n_);
  // The slot of this step: the next free one, else the oldest kept.
  const size_t cap = past_.size();
  Past& now = past_[(past_head_ + past_size_) % cap];
  if (past_size_ == cap) {
    past_head_ = (past_head_ + 1) % cap;
    --past_size_;
  }
  ++past_size_;
  now.has_proposal = Proposal(dist, &now.proposal);
  now.has_emission = Emission(dist, query_norm, &now.emission);
  if (step_ > 0) Predict(now);
  Update(now);
  FilterStep out;
  out.now = Estimate(alpha_, step_, now.has_emission);
  ++step_;
  if (opts_.lag > 0) {
    now.alpha = alpha_;  // same size every step: no allocation after the first lag + 1
    if (past_size_ == cap) out.revised = Smoothed();
  }
  return out;
}

double MedianRowNorm(MatrixView rows) {
  if (rows.rows() == 0) return 0.0;
  std::vector<double> n(rows.rows());
  for (size_t r = 0; r < rows.rows(); ++r) {
    double s = 0.0;
    for (size_t c = 0; c < rows.dim(); ++c) s += static_cast<double>(rows.row(r)[c]) * rows.row(r)[c];
    n[r] = std::sqrt(s);
  }
  std::nth_element(n.begin(), n.begin() + static_cast<long>(n.size() / 2), n.end());
  return n[n.size() / 2];
}

std::vector<FilterEstimate> FilterAll(const Matrix& dist, std::span<const double> query_norms,
                                      const FilterOptions& opts, std::vector<int64_t> segment_starts,
                                      double reference_norm) {
  const size_t n_ref = dist.rows(), n_q = dist.dim();
  std::vector<FilterEstimate> out(n_q);
  if (n_ref == 0) return out;
  SequenceFilter f(n_ref, opts, std::move(segment_starts), reference_norm);
  std::vector<float> column(n_ref);
  for (size_t j = 0; j < n_q; ++j) {
    for (size_t i = 0; i < n_ref; ++i) column[i] = dist.at(i, j);
    FilterStep st = f.Push(column, query_norms[j]);
    out[j] = st.now;
    if (st.revised) out[static_cast<size_t>(st.revised->step)] = *st.revised;
  }
  return out;
}

std::vector<double> SequenceFilter::Marginal() const {
  std::vector<double> p(n_, 0.0);
  for (size_t k = 0; k < k_; ++k)
    for (size_t i = 0; i < n_; ++i) p[i] += alpha_[k * n_ + i];
  return p;
}

}  // namespace deltamap::index
