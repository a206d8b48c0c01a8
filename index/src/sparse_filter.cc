#include "deltamap/index/sparse_filter.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstring>
#include <numeric>

#include "kernels/lanes.h"
#include "velocity_model.h"

namespace deltamap::index {
namespace {

double Dot(const float* a, const float* b, size_t dim) { return static_cast<double>(DotLanes(a, b, dim)); }

}  // namespace

Status ValidateSparseFilterOptions(const SparseFilterOptions& o) {
  DELTAMAP_RETURN_IF_ERROR(ValidateFilterOptions(o.filter));
  if (o.band_half_width < 1 || o.band_half_width > 100000) {
    return Status::InvalidArgument("band half width must be in [1, 100000]");
  }
  if (o.max_bands < 1 || o.max_bands > 1024) return Status::InvalidArgument("max bands must be in [1, 1024]");
  if (!(o.band_floor >= 0.0 && o.band_floor < 1.0)) return Status::InvalidArgument("band floor must be in [0, 1)");
  if (!(o.edge_floor >= 0.0 && o.edge_floor < 1.0)) return Status::InvalidArgument("edge floor must be in [0, 1)");
  if (o.max_band_rows < 2 * o.band_half_width + 1 || o.max_band_rows > 1000000) {
    return Status::InvalidArgument("max band rows must be in [2 x half width + 1, 1e6]");
  }
  if (o.sample_rows < 2 || o.sample_rows > (size_t{1} << 20)) {
    return Status::InvalidArgument("sample rows must be in [2, 2^20]");
  }
  if (o.replay < 0 || o.replay > 100) return Status::InvalidArgument("replay must be in [0, 100]");
  return Status::Ok();
}

SparseSequenceFilter::SparseSequenceFilter(MatrixView ref, SparseFilterOptions opts,
                                           std::vector<int64_t> segment_starts, double reference_norm)
    : ref_(ref), opts_(std::move(opts)), k_(opts_.filter.velocities.size()), gate_(opts_.filter.tau * reference_norm) {
  assert(ValidateSparseFilterOptions(opts_).ok() && ref_.rows() > 0);
  segments_ = velocity::MakeSegments(ref_.rows(), segment_starts);
  past_.resize(static_cast<size_t>(opts_.replay));
  const size_t m = std::min(opts_.sample_rows, ref_.rows());
  // A contiguous copy: the sample's rows are spread over the whole map, and
  // read from it every step they cost a cache miss each.
  sample_.resize(m * ref_.dim());
  for (size_t i = 0; i < m; ++i) {
    const float* row = ref_.row(i * ref_.rows() / m);
    std::copy(row, row + ref_.dim(), sample_.begin() + static_cast<long>(i * ref_.dim()));
  }
}

SparseSequenceFilter::Past& SparseSequenceFilter::NextPast() {
  const size_t cap = past_.size();
  if (past_size_ < cap) return past_[(past_head_ + past_size_++) % cap];
  Past& oldest = past_[past_head_];
  past_head_ = (past_head_ + 1) % cap;
  return oldest;
}

std::pair<int64_t, int64_t> SparseSequenceFilter::SegmentOf(int64_t row) const {
  return velocity::SegmentOf(segments_, row);
}

// The dense predict, band by band: shift by each velocity (the band grows
// forward first), then the symmetric velocity mix.
void SparseSequenceFilter::Predict() {
  for (Band& b : bands_) PredictBand(&b);
}

int64_t SparseSequenceFilter::GrowRows() const {
  return static_cast<int64_t>(std::ceil(opts_.filter.velocities.back())) + 1;
}

void SparseSequenceFilter::PredictBand(Band* b) {
  const auto& v = opts_.filter.velocities;
  const int64_t se = SegmentOf(b->lo).second, hi = std::min(se, b->hi + GrowRows());
  const size_t w_old = b->width(), w = static_cast<size_t>(hi - b->lo);
  shifted_.resize(k_ * w);
  mixed_.resize(k_ * w);
  for (size_t k = 0; k < k_; ++k) velocity::Shift(b->a.data() + k * w_old, w_old, v[k], shifted_.data() + k * w, w);
  velocity::MixVelocities(shifted_.data(), k_, w, opts_.filter.rho, mixed_.data());
  b->hi = hi;
  b->a.swap(mixed_);  // the band's old storage becomes the next scratch
}

// A band that ends as [lo, hi) now, as it would be had it entered the
// support `past_size_` steps ago with eps over its rows: it starts
// further back (the vehicle drove up to max V rows per step since), and
// every stored step's predict, relocalisation share, emission and
// normaliser is applied to it.
SparseSequenceFilter::Band SparseSequenceFilter::Replayed(int64_t seed, int64_t lo, int64_t hi) {
  Band b;
  b.lo = lo;
  b.hi = hi;
  const int64_t m = static_cast<int64_t>(past_size_);
  if (m > 0) {
    const double v_max = opts_.filter.velocities.back();
    const int64_t sb = SegmentOf(seed).first;
    b.lo = std::max(sb, lo - static_cast<int64_t>(std::ceil(static_cast<double>(m) * v_max)));
    b.hi = std::max(b.lo + 1, hi - m * GrowRows());
  }
  b.a.assign(k_ * b.width(), opts_.filter.epsilon / static_cast<double>(k_ * b.width()));
  for (size_t j = 0; j < past_size_; ++j) {
    if (j > 0) PredictBand(&b);
    const Past& p = PastAt(j);
    for (double& x : b.a) x *= p.kept / p.normaliser;
    if (p.informative) EmitBand(p.q.data(), p.mean, p.sd, &b);
  }
  if (m > 0) PredictBand(&b);
  return b;
}

// Bands around the seeds that fall outside the support; *seed_rows gets
// every row within +-W of a seed (for the relocalisation mass).
void SparseSequenceFilter::Seed(std::span<const int64_t> seeds, std::vector<int64_t>* seed_rows) {
  const int64_t W = opts_.band_half_width, n = static_cast<int64_t>(ref_.rows());
  std::vector<int64_t> replayed;  // seeds replayed this step
  for (int64_t r : seeds) {
    if (r < 0 || r >= n) continue;
    const std::pair<int64_t, int64_t> seg = SegmentOf(r);  // not a structured binding: the lambda below uses it
    const int64_t sb = seg.first, se = seg.second;
    const int64_t lo = std::max(sb, r - W), hi = std::min(se, r + W + 1);
    for (int64_t i = lo; i < hi; ++i) seed_rows->push_back(i);
    const bool near = std::any_of(replayed.begin(), replayed.end(),
                                  [&](int64_t s) { return std::llabs(s - r) <= W / 2 && SegmentOf(s).first == sb; });
    if (near) continue;  // that replay covers this seed's neighbourhood
    auto cover = std::find_if(bands_.begin(), bands_.end(), [&](const Band& b) { return r >= b.lo && r < b.hi; });
    // Rows near the last answer, in its band, have had every emission since
    // that band opened: a replay would only repeat them.
    if (cover != bands_.end() && last_ref_ >= cover->lo && last_ref_ < cover->hi && std::llabs(r - last_ref_) <= W)
      continue;
    const bool supported = (past_size_ == 0) || DiagonalEvidence(r) >= opts_.replay_min_evidence;
    if (!supported && !bands_.empty()) continue;
    replayed.push_back(r);
    Band rep = supported ? Replayed(r, lo, hi) : Fresh(lo, hi);
    if (cover == bands_.end()) {
      bands_.push_back(std::move(rep));
    } else {
      MaxInto(rep, &*cover);
    }
  }
  std::sort(seed_rows->begin(), seed_rows->end());
  seed_rows->erase(std::unique(seed_rows->begin(), seed_rows->end()), seed_rows->end());
  Merge();
}

// How well the last `replay` queries match the reference on a straight run
// into row r at the best proposal velocity: minus the mean z-score along it
// (0 without history). A seed from a search of one frame that nothing
// before supports (most of a top-K list) is not worth a replay.
double SparseSequenceFilter::DiagonalEvidence(int64_t r) const {
  const int64_t sb = SegmentOf(r).first, m = static_cast<int64_t>(past_size_);
  double best = 0.0;
  for (double v : opts_.filter.proposal_velocities) {
    double sum = 0.0;
    int used = 0;
    for (int64_t j = 1; j <= m; ++j) {
      const Past& p = PastAt(static_cast<size_t>(m - j));
      const int64_t row = r - static_cast<int64_t>(std::lround(static_cast<double>(j) * v));
      if (row < sb) break;
      if (!p.informative) continue;
      sum += (1.0 - Dot(ref_.row(static_cast<size_t>(row)), p.q.data(), ref_.dim()) - p.mean) / p.sd;
      ++used;
    }
    if (used > 0) best = std::max(best, -sum / used);
  }
  return best;
}

// A band over [lo, hi) at this step with eps over its rows.
SparseSequenceFilter::Band SparseSequenceFilter::Fresh(int64_t lo, int64_t hi) const {
  Band b;
  b.lo = lo;
  b.hi = hi;
  b.a.assign(k_ * b.width(), opts_.filter.epsilon / static_cast<double>(k_ * b.width()));
  return b;
}

// A replay and the band that already holds its seed estimate the same
// states (the dense filter injects eps at every step; the band may have
// entered them before the evidence started): each state keeps the larger.
void SparseSequenceFilter::MaxInto(const Band& rep, Band* b) const {
  const int64_t lo = std::max(rep.lo, b->lo), hi = std::min(rep.hi, b->hi);
  for (size_t k = 0; k < k_; ++k) {
    for (int64_t r = lo; r < hi; ++r) {
      double& x = b->a[k * b->width() + static_cast<size_t>(r - b->lo)];
      x = std::max(x, rep.a[k * rep.width() + static_cast<size_t>(r - rep.lo)]);
    }
  }
}

// Overlapping or touching bands of one segment become one (masses add).
void SparseSequenceFilter::Merge() {
  std::sort(bands_.begin(), bands_.end(), [](const Band& a, const Band& b) { return a.lo < b.lo; });
  size_t last = 0;  // bands_[0..last] are the merged ones
  for (size_t j = 1; j < bands_.size(); ++j) {
    Band& b = bands_[j];
    Band& m = bands_[last];
    if (b.lo > m.hi || SegmentOf(b.lo) != SegmentOf(m.lo)) {
      if (++last != j) bands_[last] = std::move(b);
      continue;
    }
    const int64_t lo = m.lo, hi = std::max(m.hi, b.hi);
    const size_t w = static_cast<size_t>(hi - lo);
    std::vector<double> a(k_ * w, 0.0);
    for (const Band* src : {&m, &b}) {
      for (size_t k = 0; k < k_; ++k) {
        for (size_t i = 0; i < src->width(); ++i) {
          a[k * w + static_cast<size_t>(src->lo - lo) + i] += src->a[k * src->width() + i];
        }
      }
    }
    m.hi = hi;
    m.a = std::move(a);
  }
  if (!bands_.empty()) bands_.resize(last + 1);
}

void SparseSequenceFilter::Normalise() {
  double s = 0.0;
  for (const Band& b : bands_) s = std::accumulate(b.a.begin(), b.a.end(), s);
  if (!(s > 0.0) || !std::isfinite(s)) {  // nothing left: spread evenly over the support
    const double u = 1.0 / static_cast<double>(std::max<size_t>(k_ * support_rows(), 1));
    for (Band& b : bands_) std::fill(b.a.begin(), b.a.end(), u);
    return;
  }
  for (Band& b : bands_)
    for (double& x : b.a) x /= s;
}

// alpha = (1 - eps) alpha + eps / (K |R|) on the rows R near the seeds;
// nothing on a step without seeds (spreading eps over the support would keep
// every stale band alive). Returns the factor the old mass was kept with.
double SparseSequenceFilter::Relocalise(const std::vector<int64_t>& seed_rows) {
  const double eps = opts_.filter.epsilon;
  if (seed_rows.empty()) return 1.0;
  const double add = eps / static_cast<double>(k_ * seed_rows.size());
  for (Band& b : bands_) {
    for (double& x : b.a) x *= 1.0 - eps;
    for (size_t i = 0; i < b.width(); ++i) {
      const int64_t row = b.lo + static_cast<int64_t>(i);
      if (!std::binary_search(seed_rows.begin(), seed_rows.end(), row)) continue;
      for (size_t k = 0; k < k_; ++k) b.a[k * b.width() + i] += add;
    }
  }
  return 1.0 - eps;
}

void SparseSequenceFilter::EmitBand(const float* q, double mean, double sd, Band* b) const {
  const double lambda = opts_.filter.lambda;
  for (size_t i = 0; i < b->width(); ++i) {
    const double d = 1.0 - Dot(ref_.row(static_cast<size_t>(b->lo) + i), q, ref_.dim());
    const double e = velocity::EmissionFactor(d, mean, sd, lambda);
    for (size_t k = 0; k < k_; ++k) b->a[k * b->width() + i] *= e;
  }
}

// The emission on the support, z-scored with the sample's statistics;
// false when gated (no emission). The step goes into the replay history.
bool SparseSequenceFilter::Update(const float* q, double query_norm, double kept) {
  Past scratch;  // the step when no history is kept (replay 0)
  Past& p = opts_.replay > 0 ? NextPast() : scratch;
  std::vector<float> q_buffer = std::move(p.q);  // the oldest step's buffer, reused
  p = Past{};
  p.q = std::move(q_buffer);
  p.kept = kept;
  if (opts_.replay > 0) p.q.assign(q, q + ref_.dim());
  if (query_norm >= gate_) {
    double s = 0.0, s2 = 0.0;
    const size_t m = sample_.size() / ref_.dim();
    for (size_t i = 0; i < m; ++i) {
      const double d = 1.0 - Dot(sample_.data() + i * ref_.dim(), q, ref_.dim());
      s += d;
      s2 += d * d;
    }
    p.mean = s / static_cast<double>(m);
    p.sd = std::sqrt(std::max(0.0, s2 / static_cast<double>(m) - p.mean * p.mean));
    p.informative = p.sd > 0.0;
  }
  p.informative = p.informative && !bands_.empty();
  const bool informative = p.informative;
  if (informative) {
    for (Band& b : bands_) EmitBand(q, p.mean, p.sd, &b);
    double total = 0.0;
    for (const Band& b : bands_) total = std::accumulate(b.a.begin(), b.a.end(), total);
    if (total > 0.0 && std::isfinite(total)) p.normaliser = total;
    Normalise();
  }
  return informative;
}

void SparseSequenceFilter::Prune() {
  double pmax = 0.0;
  marginals_.resize(bands_.size());
  for (size_t j = 0; j < bands_.size(); ++j) {
    const Band& b = bands_[j];
    std::vector<double>& p = marginals_[j];
    p.assign(b.a.begin(), b.a.begin() + static_cast<long>(b.width()));
    for (size_t k = 1; k < k_; ++k)
      for (size_t i = 0; i < b.width(); ++i) p[i] += b.a[k * b.width() + i];
    pmax = std::max(pmax, *std::max_element(p.begin(), p.end()));
  }
  const double edge = opts_.edge_floor * pmax;
  std::vector<std::pair<double, size_t>>& kept = kept_;  // (mass, band)
  kept.clear();
  for (size_t j = 0; j < bands_.size(); ++j) {
    const double mass = Trim(marginals_[j], edge, &bands_[j]);
    if (mass >= opts_.band_floor) kept.emplace_back(mass, j);
  }
  std::sort(kept.begin(), kept.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  if (kept.size() > static_cast<size_t>(opts_.max_bands)) kept.resize(static_cast<size_t>(opts_.max_bands));
  std::vector<Band>& out = spare_bands_;  // keeps its capacity between steps
  out.clear();
  for (const auto& [m, j] : kept) out.push_back(std::move(bands_[j]));
  std::sort(out.begin(), out.end(), [](const Band& a, const Band& b) { return a.lo < b.lo; });
  bands_.swap(out);
  Normalise();
}

// Cuts the band's edges below `edge` (never within +-W of its peak) and
// caps it at max_band_rows around the peak, in place; p is its marginal.
// Returns the mass kept.
double SparseSequenceFilter::Trim(const std::vector<double>& p, double edge, Band* b) const {
  const int64_t W = opts_.band_half_width, w = static_cast<int64_t>(b->width());
  const int64_t peak = static_cast<int64_t>(std::max_element(p.begin(), p.end()) - p.begin());
  int64_t lo = 0, hi = w;
  while (lo < peak - W && p[static_cast<size_t>(lo)] < edge) ++lo;
  while (hi - 1 > peak + W && p[static_cast<size_t>(hi - 1)] < edge) --hi;
  const int64_t cap = opts_.max_band_rows;
  if (hi - lo > cap) {  // the rows around the peak, as far as the band allows
    lo = std::clamp<int64_t>(peak - cap / 2, lo, hi - cap);
    hi = lo + cap;
  }
  const double mass = std::accumulate(p.begin() + lo, p.begin() + hi, 0.0);
  if (lo == 0 && hi == w) return mass;
  const size_t nw = static_cast<size_t>(hi - lo);
  for (size_t k = 0; k < k_; ++k) {  // destinations never pass their sources
    const double* src = b->a.data() + k * static_cast<size_t>(w) + static_cast<size_t>(lo);
    std::memmove(b->a.data() + k * nw, src, nw * sizeof(double));
  }
  b->a.resize(k_ * nw);
  b->lo += lo;
  b->hi = b->lo + static_cast<int64_t>(nw);
  return mass;
}

FilterEstimate SparseSequenceFilter::Estimate(int64_t step, bool informative) {
  views_.clear();
  for (const Band& b : bands_) views_.push_back({b.lo, b.width(), b.width(), b.a.data()});
  return velocity::EstimateOf(views_, opts_.filter.velocities, segments_, opts_.filter.confidence_window, step,
                              informative, &estimate_marginal_);
}

FilterEstimate SparseSequenceFilter::Push(const float* q, double query_norm, std::span<const int64_t> seeds) {
  const bool first = bands_.empty();
  if (!first) Predict();
  std::vector<int64_t>& seed_rows = seed_rows_;
  seed_rows.clear();
  Seed(seeds, &seed_rows);
  if (first && (past_size_ == 0)) {
    for (Band& b : bands_) std::fill(b.a.begin(), b.a.end(), 1.0);  // uniform over the seeds' rows
  }
  Normalise();
  const double kept = first ? 1.0 : Relocalise(seed_rows);
  const bool informative = Update(q, query_norm, kept);
  Prune();
  const FilterEstimate e = Estimate(step_++, informative);
  last_ref_ = e.ref;
  return e;
}

size_t SparseSequenceFilter::support_rows() const {
  size_t n = 0;
  for (const Band& b : bands_) n += b.width();
  return n;
}

double SparseSequenceFilter::top_band_mass() const {
  double best = 0.0;
  for (const Band& b : bands_) best = std::max(best, std::accumulate(b.a.begin(), b.a.end(), 0.0));
  return best;
}

}  // namespace deltamap::index
