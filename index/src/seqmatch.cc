#include "deltamap/index/seqmatch.h"

#include <algorithm>
#include <cassert>
#include <cmath>

#include "kernels/lanes.h"

namespace deltamap::index {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

struct Geometry {
  int64_t n_ref = 0;
  int64_t n_q = 0;
  int klo = 0, khi = 0;
  int min_pairs = 1;
  // Frames of a diagonal that may fall before its segment's start or after
  // its end: the truncation a centred diagonal can have, whatever the
  // alignment. A causal diagonal is a centred one scored at its end, so it
  // may not be cut shorter at the reference's start than a centred one can.
  int max_cut_lo = 0, max_cut_hi = 0;
  std::span<const double> velocities;
  std::span<const int64_t> starts;  // sorted segment starts, starts[0] == 0

  // [begin, end) of the segment holding reference row i. Maps hold a handful
  // of traverses, so a binary search beats a per-row table (which would cost
  // O(n_ref) memory for every streamed frame).
  std::pair<int64_t, int64_t> Segment(int64_t i) const {
    const auto it = std::upper_bound(starts.begin(), starts.end(), i);
    const int64_t b = *(it - 1);
    const int64_t e = it == starts.end() ? n_ref : *it;
    return {b, e};
  }
};

std::vector<double> Velocities(const SeqMatchOptions& o) {
  if (!o.velocities.empty()) {
    std::vector<double> v = o.velocities;
    std::sort(v.begin(), v.end());
    v.erase(std::unique(v.begin(), v.end()), v.end());
    return v;
  }
  if (!o.velocity_search) return {1.0};
  std::vector<double> v;
  const int n = static_cast<int>(std::lround((o.v_max - o.v_min) / o.v_step)) + 1;
  bool has_one = false;
  for (int i = 0; i < n; ++i) {
    const double x = o.v_min + i * o.v_step;
    if (std::fabs(x - 1.0) < 1e-9) has_one = true;
    v.push_back(std::fabs(x - 1.0) < 1e-9 ? 1.0 : x);
  }
  if (!has_one) v.push_back(1.0);
  return v;
}

// The scalars of a match's geometry (velocities and starts left empty).
Geometry MakeShape(int64_t n_ref, int64_t n_q, const SeqMatchOptions& o) {
  Geometry g;
  g.n_ref = n_ref;
  g.n_q = n_q;
  if (o.alignment == SeqAlignment::kCentred) {
    g.klo = -(o.length / 2);
    g.khi = o.length - o.length / 2 - 1;
  } else {
    g.klo = -(o.length - 1);
    g.khi = 0;
  }
  g.min_pairs = std::max(1, o.min_pairs);
  g.max_cut_lo = o.length / 2;
  g.max_cut_hi = o.length - o.length / 2 - 1;
  return g;
}

// The geometry of a match; its velocities and segment starts live in
// *velocities and *starts.
Geometry MakeGeometry(int64_t n_ref, int64_t n_q, const SeqMatchOptions& o, SegmentStarts segs,
                      std::vector<double>* velocities, std::vector<int64_t>* starts) {
  Geometry g = MakeShape(n_ref, n_q, o);
  *velocities = Velocities(o);
  starts->assign(1, 0);
  for (int64_t s : segs) {
    const int64_t c = std::clamp<int64_t>(s, 0, n_ref);
    if (c > starts->back()) starts->push_back(c);
  }
  g.velocities = *velocities;
  g.starts = *starts;
  return g;
}

inline int64_t Offset(int k, double v) { return v == 1.0 ? k : static_cast<int64_t>(std::lround(k * v)); }

// Mean of d(ref row, query row) along diagonal (i, j) with slope v, or +inf.
// `has_query(jj)` tells whether query row jj is available.
template <typename DistFn, typename HasQuery>
float ScoreDiagonal(const Geometry& g, int64_t i, int64_t j, double v, DistFn&& d, HasQuery&& has_query) {
  const auto [sb, se] = g.Segment(i);
  double sum = 0.0;
  int count = 0, cut_lo = 0, cut_hi = 0;
  for (int k = g.klo; k <= g.khi; ++k) {
    const int64_t ii = i + Offset(k, v);
    if (ii < sb || ii >= se) {
      ++(ii < sb ? cut_lo : cut_hi);
      continue;
    }
    const int64_t jj = j + k;
    if (!has_query(jj)) continue;
    sum += d(ii, jj);
    ++count;
  }
  if (count < g.min_pairs || cut_lo > g.max_cut_lo || cut_hi > g.max_cut_hi) return kInf;
  return static_cast<float>(sum / count);
}

// Picks best, top-K and ratio from (reference, score) pairs.
void Finish(const std::vector<std::pair<float, int64_t>>& scored, const SeqMatchOptions& o, SeqMatch* m,
            int64_t* ranked, std::vector<std::pair<float, int64_t>>* finite_scratch) {
  std::vector<std::pair<float, int64_t>>& finite = *finite_scratch;
  finite.clear();
  for (const auto& p : scored)
    if (std::isfinite(p.first)) finite.push_back(p);
  const size_t k = static_cast<size_t>(std::max(1, o.top_k));
  for (size_t r = 0; r < k; ++r) ranked[r] = -1;
  if (finite.empty()) return;
  const size_t keep = std::min(k, finite.size());
  std::partial_sort(finite.begin(), finite.begin() + static_cast<long>(keep), finite.end());
  for (size_t r = 0; r < keep; ++r) ranked[r] = finite[r].second;
  m->ref = finite[0].second;
  m->score = finite[0].first;
  const int64_t half = o.ratio_window / 2;
  float outside = 2.0f;  // the largest possible cosine distance
  for (auto& p : finite) {
    if (std::llabs(p.second - m->ref) > half) outside = std::min(outside, p.first);
  }
  m->ratio = outside > 0.0f ? std::min(1.0f, m->score / outside) : 1.0f;
}

}  // namespace

SeqMatch SingleFrameMatch(const Neighbors& nn, size_t j, int ratio_window) {
  SeqMatch m;
  m.ref = nn.id(j, 0);
  if (m.ref < 0) return m;
  m.score = m.single_frame_score = nn.distance(j, 0);
  float outside = 2.0f;
  for (size_t r = 1; r < nn.k; ++r) {
    if (nn.id(j, r) >= 0 && std::llabs(nn.id(j, r) - m.ref) > ratio_window / 2) {
      outside = nn.distance(j, r);
      break;
    }
  }
  m.ratio = outside > 0.0f ? std::min(1.0f, m.score / outside) : 1.0f;
  return m;
}

Status ValidateSeqMatchOptions(const SeqMatchOptions& o) {
  if (o.length < 1) return Status::InvalidArgument("SeqMatch length must be >= 1");
  if (o.length > 10000) return Status::InvalidArgument("SeqMatch length must be <= 10000");
  if (o.min_pairs < 1 || o.min_pairs > o.length) {
    return Status::InvalidArgument("SeqMatch min_pairs must be in [1, length]");
  }
  if (o.top_k < 1) return Status::InvalidArgument("top_k must be >= 1");
  if (o.ratio_window < 0) return Status::InvalidArgument("ratio_window must be >= 0");
  if (o.velocities.size() > 101) return Status::InvalidArgument("at most 101 velocities");
  for (double v : o.velocities) {
    if (!(v > 0.0 && v <= 4.0)) return Status::InvalidArgument("velocities must be in (0, 4]");
  }
  if (o.velocities.empty() && o.velocity_search &&
      !(o.v_min > 0 && o.v_min <= 1.0 && o.v_max >= 1.0 && o.v_step > 0 && (o.v_max - o.v_min) / o.v_step <= 100)) {
    return Status::InvalidArgument("velocity range must satisfy 0 < v_min <= 1 <= v_max, step > 0, <= 101 slopes");
  }
  return Status::Ok();
}

Result<SeqMatchResult> SeqMatchFull(const Matrix& dist, const SeqMatchOptions& opts, SegmentStarts segments) {
  DELTAMAP_RETURN_IF_ERROR(ValidateSeqMatchOptions(opts));
  const int64_t n_ref = static_cast<int64_t>(dist.rows()), n_q = static_cast<int64_t>(dist.dim());
  std::vector<double> velocities;
  std::vector<int64_t> starts;
  const Geometry g = MakeGeometry(n_ref, n_q, opts, segments, &velocities, &starts);
  SeqMatchResult res;
  res.top_k = static_cast<size_t>(opts.top_k);
  res.matches.resize(static_cast<size_t>(n_q));
  res.ranked.assign(static_cast<size_t>(n_q) * res.top_k, -1);
  auto d = [&](int64_t i, int64_t j) {
    return static_cast<double>(dist.at(static_cast<size_t>(i), static_cast<size_t>(j)));
  };
  auto has_q = [&](int64_t jj) { return jj >= 0 && jj < n_q; };
#pragma omp parallel for schedule(dynamic, 16)
  for (int64_t j = 0; j < n_q; ++j) {
    std::vector<std::pair<float, int64_t>> scored(static_cast<size_t>(n_ref));
    std::vector<float> best_v(static_cast<size_t>(n_ref), 1.0f);
    float single = kInf;
    for (int64_t i = 0; i < n_ref; ++i) single = std::min(single, static_cast<float>(d(i, j)));
    for (int64_t i = 0; i < n_ref; ++i) {
      float best = kInf;
      for (double v : g.velocities) {
        const float s = ScoreDiagonal(g, i, j, v, d, has_q);
        if (s < best) {
          best = s;
          best_v[static_cast<size_t>(i)] = static_cast<float>(v);
        }
      }
      scored[static_cast<size_t>(i)] = {best, i};
    }
    SeqMatch& m = res.matches[static_cast<size_t>(j)];
    std::vector<std::pair<float, int64_t>> finite;
    Finish(scored, opts, &m, &res.ranked[static_cast<size_t>(j) * res.top_k], &finite);
    if (m.ref >= 0) m.velocity = best_v[static_cast<size_t>(m.ref)];
    m.single_frame_score = single;
  }
  return res;
}

namespace {

// Candidate diagonal starts for the window around query j, deduplicated, each
// scored exactly; shared by the batch and streaming forms.
template <typename DistFn, typename HasQuery, typename IdsAt>
void ScoreCandidates(const Geometry& g, int64_t j, DistFn&& d, HasQuery&& has_q, IdsAt&& ids_at,
                     const SeqMatchOptions& opts, SeqMatch* m, int64_t* ranked, SeqMatchScratch* scratch) {
  // Every (diagonal start, slope) that some frame's candidate lies on, once.
  std::vector<std::pair<int64_t, float>>& starts = scratch->starts;
  starts.clear();
  for (int k = g.klo; k <= g.khi; ++k) {
    const int64_t jj = j + k;
    if (!has_q(jj)) continue;
    for (int64_t r : ids_at(jj)) {
      if (r < 0 || r >= g.n_ref) continue;
      for (double v : g.velocities) {
        const int64_t i = r - Offset(k, v);
        if (i >= 0 && i < g.n_ref) starts.emplace_back(i, static_cast<float>(v));
      }
    }
  }
  std::sort(starts.begin(), starts.end());
  starts.erase(std::unique(starts.begin(), starts.end()), starts.end());
  // Best slope per start (sorted by start, so a start's slopes are adjacent;
  // ties keep the smaller slope).
  std::vector<std::pair<float, int64_t>>& scored = scratch->scored;
  std::vector<float>& slope = scratch->slope;
  scored.clear();
  slope.clear();
  size_t n = 0;
  for (const auto& [i, v] : starts) {
    // One row can score tens of thousands of diagonals of up to 1,000
    // frames: a stopped caller looks again every 1,024 (the result is dropped).
    if ((++n & 1023) == 0 && Stopped(opts.stop)) return;
    const float s = ScoreDiagonal(g, i, j, v, d, has_q);
    if (!scored.empty() && scored.back().second == i) {
      if (s < scored.back().first) {
        scored.back().first = s;
        slope.back() = v;
      }
    } else {
      scored.emplace_back(s, i);
      slope.push_back(v);
    }
  }
  Finish(scored, opts, m, ranked, &scratch->finite);
  if (m->ref >= 0) {
    const auto it = std::lower_bound(scored.begin(), scored.end(), m->ref,
                                     [](const auto& p, int64_t ref) { return p.second < ref; });
    m->velocity = slope[static_cast<size_t>(it - scored.begin())];
  }
}

// Cosine distance of unit vectors: 16 interleaved float partial sums reduced
// pairwise (vectorisable, and a fixed order, so the batch and streaming paths
// give the same bits).
double CosDist(const float* a, const float* b, size_t dim) { return 1.0 - static_cast<double>(DotLanes(a, b, dim)); }

}  // namespace

Result<SeqMatchResult> SeqMatchCandidates(MatrixView ref, MatrixView qry, const Neighbors& knn,
                                          const SeqMatchOptions& opts, SegmentStarts segments) {
  DELTAMAP_RETURN_IF_ERROR(ValidateSeqMatchOptions(opts));
  if (ref.dim() != qry.dim()) return Status::InvalidArgument("reference and query dimensions differ");
  if (knn.queries != qry.rows()) return Status::InvalidArgument("need one top-K list per query row");
  const int64_t n_q = static_cast<int64_t>(qry.rows());
  std::vector<double> velocities;
  std::vector<int64_t> starts;
  const Geometry g = MakeGeometry(static_cast<int64_t>(ref.rows()), n_q, opts, segments, &velocities, &starts);
  SeqMatchResult res;
  res.top_k = static_cast<size_t>(opts.top_k);
  res.matches.resize(static_cast<size_t>(n_q));
  res.ranked.assign(static_cast<size_t>(n_q) * res.top_k, -1);
  auto d = [&](int64_t i, int64_t jj) {
    return CosDist(ref.row(static_cast<size_t>(i)), qry.row(static_cast<size_t>(jj)), ref.dim());
  };
  auto has_q = [&](int64_t jj) { return jj >= 0 && jj < n_q; };
  auto ids_at = [&](int64_t jj) { return std::span<const int64_t>(&knn.ids[static_cast<size_t>(jj) * knn.k], knn.k); };
#pragma omp parallel for schedule(dynamic, 64)
  for (int64_t j = 0; j < n_q; ++j) {
    if (Stopped(opts.stop)) continue;  // (an OpenMP loop cannot break)
    SeqMatch& m = res.matches[static_cast<size_t>(j)];
    SeqMatchScratch scratch;
    ScoreCandidates(g, j, d, has_q, ids_at, opts, &m, &res.ranked[static_cast<size_t>(j) * res.top_k], &scratch);
    m.single_frame_score = knn.distance(static_cast<size_t>(j), 0);
  }
  if (Stopped(opts.stop)) return opts.stop->status();
  return res;
}

CausalSeqMatcher::CausalSeqMatcher(MatrixView ref, const SeqMatchOptions& opts, std::vector<int64_t> segments)
    : ref_(ref), opts_(opts) {
  opts_.alignment = SeqAlignment::kCausal;
  assert(ValidateSeqMatchOptions(opts_).ok());
  (void)MakeGeometry(static_cast<int64_t>(ref_.rows()), opts_.length, opts_, segments, &velocities_, &starts_);
  ring_.resize(static_cast<size_t>(opts_.length));
  ranked_.resize(static_cast<size_t>(std::max(1, opts_.top_k)));
}

CausalSeqMatcher::Frame& CausalSeqMatcher::At(int64_t jj) {
  return ring_[(head_ + static_cast<size_t>(jj)) % ring_.size()];
}

SeqMatch CausalSeqMatcher::Push(const float* q, std::span<const int64_t> ids, std::span<const float> dists) {
  // The newest frame takes the oldest's slot once the window is full.
  if (size_ == ring_.size()) {
    head_ = (head_ + 1) % ring_.size();
    --size_;
  }
  Frame& f = At(static_cast<int64_t>(size_++));
  f.q.assign(q, q + ref_.dim());
  f.ids.assign(ids.begin(), ids.end());
  f.best = dists.empty() ? kInf : dists[0];
  // Local query coordinates: the newest frame is j = history-1, the oldest 0.
  const int64_t n_local = static_cast<int64_t>(size_);
  Geometry g = MakeShape(static_cast<int64_t>(ref_.rows()), n_local, opts_);
  g.velocities = velocities_;
  g.starts = starts_;
  auto d = [&](int64_t i, int64_t jj) { return CosDist(ref_.row(static_cast<size_t>(i)), At(jj).q.data(), ref_.dim()); };
  auto has_q = [&](int64_t jj) { return jj >= 0 && jj < n_local; };
  auto ids_at = [&](int64_t jj) { return std::span<const int64_t>(At(jj).ids); };
  SeqMatch m;
  ScoreCandidates(g, n_local - 1, d, has_q, ids_at, opts_, &m, ranked_.data(), &scratch_);
  m.single_frame_score = At(n_local - 1).best;
  return m;
}

}  // namespace deltamap::index
