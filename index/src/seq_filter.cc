#include "deltamap/index/seq_filter.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <numeric>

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
    : n_(n_ref), k_(opts.velocities.size()), opts_(std::move(opts)), gate_(opts_.tau * reference_norm) {
  assert(ValidateFilterOptions(opts_).ok() && n_ > 0);
  std::vector<int64_t> starts{0};
  for (int64_t s : segment_starts) {
    const int64_t c = std::clamp<int64_t>(s, 0, static_cast<int64_t>(n_));
    if (c > starts.back()) starts.push_back(c);
  }
  for (size_t s = 0; s < starts.size(); ++s) {
    segments_.emplace_back(starts[s], s + 1 < starts.size() ? starts[s + 1] : static_cast<int64_t>(n_));
  }
  alpha_.assign(k_ * n_, 1.0 / static_cast<double>(k_ * n_));
}

SequenceFilter::Seg SequenceFilter::SegmentOf(int64_t row) const {
  auto it =
      std::upper_bound(segments_.begin(), segments_.end(), row, [](int64_t r, const Seg& s) { return r < s.first; });
  return *(it - 1);
}

// out[k] = (1 - 2 rho) in[k] + rho in[k-1] + rho in[k+1]; an end velocity
// keeps the share that would go to its missing neighbour. Mass-preserving and
// symmetric, so the backward pass uses it unchanged.
void SequenceFilter::MixVelocities(const std::vector<double>& in, std::vector<double>* out) const {
  const double rho = opts_.rho;
  out->assign(in.size(), 0.0);
  for (size_t k = 0; k < k_; ++k) {
    const double* src = &in[k * n_];
    const double keep = 1.0 - 2.0 * rho + (k == 0 ? rho : 0.0) + (k + 1 == k_ ? rho : 0.0);
    double* self = &(*out)[k * n_];
    for (size_t i = 0; i < n_; ++i) self[i] += keep * src[i];
    if (k > 0) {
      double* lo = &(*out)[(k - 1) * n_];
      for (size_t i = 0; i < n_; ++i) lo[i] += rho * src[i];
    }
    if (k + 1 < k_) {
      double* hi = &(*out)[(k + 1) * n_];
      for (size_t i = 0; i < n_; ++i) hi[i] += rho * src[i];
    }
  }
}

std::vector<double> SequenceFilter::Emission(std::span<const float> dist, double query_norm) const {
  if (query_norm < gate_) return {};
  std::vector<double> d(dist.begin(), dist.end());
  const auto [mean, sd] = MeanStd(d);
  if (!(sd > 0.0)) return {};
  // exp(l - max l) with l = -lambda z: the largest l belongs to the smallest d.
  const double dmin = *std::min_element(d.begin(), d.end());
  for (double& v : d) v = std::exp(-opts_.lambda * (v - dmin) / sd);
  return d;
}

std::vector<double> SequenceFilter::Proposal(std::span<const float> dist) {
  ring_.emplace_back(dist.begin(), dist.end());
  while (ring_.size() > static_cast<size_t>(opts_.proposal_length)) ring_.pop_front();
  if (!opts_.proposal) return {};
  const int64_t have = static_cast<int64_t>(ring_.size());
  const int64_t need = (opts_.proposal_length + 1) / 2;
  std::vector<double> score(n_, kInf);
  for (const auto& [sb, se] : segments_) {
    for (int64_t i = sb; i < se; ++i) {
      double best = kInf;
      for (double v : opts_.proposal_velocities) {
        double sum = 0.0;
        int64_t pairs = 0;
        for (int64_t k = 0; k < have; ++k) {
          const int64_t r = i - static_cast<int64_t>(std::lround(static_cast<double>(k) * v));
          if (r < sb) break;
          sum += ring_[static_cast<size_t>(have - 1 - k)][static_cast<size_t>(r)];
          ++pairs;
        }
        if (pairs >= std::min(need, have)) best = std::min(best, sum / static_cast<double>(pairs));
      }
      score[static_cast<size_t>(i)] = best;
    }
  }
  const auto [mean, sd] = MeanStd(score);
  if (!(sd > 0.0)) return {};
  const double smin = *std::min_element(score.begin(), score.end());
  for (double& s : score) s = std::isfinite(s) ? std::exp(-opts_.kappa * (s - smin) / sd) : 0.0;
  Normalise(&score);
  return score;
}

void SequenceFilter::Predict(const std::vector<double>& proposal) {
  scratch_.assign(k_ * n_, 0.0);
  for (size_t k = 0; k < k_; ++k) {
    const double v = opts_.velocities[k];
    const int64_t n = static_cast<int64_t>(std::floor(v));
    const double f = v - static_cast<double>(n);
    const double* a = &alpha_[k * n_];
    double* b = &scratch_[k * n_];
    for (const auto& [sb, se] : segments_) {
      for (int64_t i = sb + n; i < se; ++i) {
        double x = (1.0 - f) * a[i - n];
        if (i - n - 1 >= sb) x += f * a[i - n - 1];
        b[i] = x;
      }
    }
  }
  MixVelocities(scratch_, &alpha_);
  Normalise(&alpha_);
  const double eps = opts_.epsilon, uniform = 1.0 / static_cast<double>(n_);
  for (size_t k = 0; k < k_; ++k) {
    double* a = &alpha_[k * n_];
    for (size_t i = 0; i < n_; ++i) {
      a[i] = (1.0 - eps) * a[i] + eps * (proposal.empty() ? uniform : proposal[i]) / static_cast<double>(k_);
    }
  }
}

void SequenceFilter::Update(const std::vector<double>& emission) {
  if (emission.empty()) return;
  for (size_t k = 0; k < k_; ++k) {
    double* a = &alpha_[k * n_];
    for (size_t i = 0; i < n_; ++i) a[i] *= emission[i];
  }
  Normalise(&alpha_);
}

FilterEstimate SequenceFilter::Estimate(const std::vector<double>& w, int64_t step, bool informative) const {
  FilterEstimate e;
  e.step = step;
  e.informative = informative;
  std::vector<double> p(n_, 0.0);
  double total = 0.0, vel = 0.0;
  for (size_t k = 0; k < k_; ++k) {
    double mass = 0.0;
    for (size_t i = 0; i < n_; ++i) {
      p[i] += w[k * n_ + i];
      mass += w[k * n_ + i];
    }
    vel += opts_.velocities[k] * mass;
    total += mass;
  }
  if (!(total > 0.0)) return e;
  e.ref = static_cast<int64_t>(std::max_element(p.begin(), p.end()) - p.begin());
  e.velocity = vel / total;
  const auto [sb, se] = SegmentOf(e.ref);
  const int64_t lo = std::max(sb, e.ref - opts_.confidence_window);
  const int64_t hi = std::min(se - 1, e.ref + opts_.confidence_window);
  double near = 0.0;
  for (int64_t i = lo; i <= hi; ++i) near += p[static_cast<size_t>(i)];
  e.confidence = std::clamp(near / total, 0.0, 1.0);
  return e;
}

// The backward pass over past_[1..]: beta for step s = past_.front().
FilterEstimate SequenceFilter::Smoothed() const {
  std::vector<double> beta(k_ * n_, 1.0), g(k_ * n_), h;
  const double eps = opts_.epsilon;
  for (size_t u = past_.size() - 1; u >= 1; --u) {
    const Past& pu = past_[u];
    for (size_t k = 0; k < k_; ++k) {
      for (size_t i = 0; i < n_; ++i) g[k * n_ + i] = beta[k * n_ + i] * (pu.emission.empty() ? 1.0 : pu.emission[i]);
    }
    double relocal = 0.0;  // sum over k', j of q_j g[k'][j], / K
    for (size_t k = 0; k < k_; ++k) {
      for (size_t i = 0; i < n_; ++i) {
        relocal += (pu.proposal.empty() ? 1.0 / static_cast<double>(n_) : pu.proposal[i]) * g[k * n_ + i];
      }
    }
    relocal /= static_cast<double>(k_);
    MixVelocities(g, &h);
    for (size_t k = 0; k < k_; ++k) {
      const double v = opts_.velocities[k];
      const int64_t n = static_cast<int64_t>(std::floor(v));
      const double f = v - static_cast<double>(n);
      const double* hk = &h[k * n_];
      double* bk = &beta[k * n_];
      for (const auto& [sb, se] : segments_) {
        for (int64_t i = sb; i < se; ++i) {
          double x = 0.0;
          if (i + n < se) x += (1.0 - f) * hk[i + n];
          if (i + n + 1 < se) x += f * hk[i + n + 1];
          bk[i] = (1.0 - eps) * x + eps * relocal;
        }
      }
    }
    Normalise(&beta);
  }
  const Past& ps = past_.front();
  for (size_t i = 0; i < k_ * n_; ++i) beta[i] *= ps.alpha[i];
  return Estimate(beta, step_ - static_cast<int64_t>(past_.size()), informative_.front());
}

FilterStep SequenceFilter::Push(std::span<const float> dist, double query_norm) {
  assert(dist.size() == n_);
  std::vector<double> proposal = Proposal(dist);
  std::vector<double> emission = Emission(dist, query_norm);
  const bool informative = !emission.empty();
  if (step_ > 0) Predict(proposal);
  Update(emission);
  FilterStep out;
  out.now = Estimate(alpha_, step_, informative);
  ++step_;
  if (opts_.lag > 0) {
    past_.push_back({alpha_, std::move(emission), std::move(proposal)});
    informative_.push_back(informative);
    if (past_.size() > static_cast<size_t>(opts_.lag) + 1) {
      past_.pop_front();
      informative_.pop_front();
    }
    if (past_.size() == static_cast<size_t>(opts_.lag) + 1) out.revised = Smoothed();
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
