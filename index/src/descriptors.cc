#include "deltamap/index/descriptors.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "gemm.h"

namespace deltamap::index {

Result<DescriptorOp> ParseDescriptorOp(const std::string& name) {
  if (name == "raw") return DescriptorOp::kRaw;
  if (name == "smooth") return DescriptorOp::kSmooth;
  if (name == "delta") return DescriptorOp::kDelta;
  return Status::InvalidArgument("unknown descriptor op '" + name + "' (expected raw, smooth or delta)");
}

const char* DescriptorOpName(DescriptorOp op) {
  switch (op) {
    case DescriptorOp::kRaw: return "raw";
    case DescriptorOp::kSmooth: return "smooth";
    case DescriptorOp::kDelta: return "delta";
  }
  return "?";
}

Status ValidateLength(DescriptorOp op, int length) {
  if (op == DescriptorOp::kRaw) return Status::Ok();
  if (length < 2) {
    return Status::InvalidArgument("filter length L must be >= 2, got " + std::to_string(length));
  }
  if (length % 2 != 0) {
    return Status::InvalidArgument("filter length L must be even (L = 2l), got " + std::to_string(length) +
                                   "; odd kernels are not zero-sum and are not supported");
  }
  return Status::Ok();
}

int64_t FirstCentre(const DescriptorOptions& opts) {
  if (opts.op == DescriptorOp::kRaw || opts.mode == DescriptorMode::kReferenceCompat) return 0;
  return opts.length / 2;
}

int64_t OutputCount(int64_t n, const DescriptorOptions& opts) {
  if (opts.op == DescriptorOp::kRaw || opts.mode == DescriptorMode::kReferenceCompat) return n;
  return std::max<int64_t>(0, n - opts.length + 1);
}

namespace {

// Published-code delta: zero padding, N outputs, exact zero-sum fallback.
// Computed in double so the fallback test sees what numpy sees.
void CompatDelta(MatrixView x, int L, Sequence* out) {
  const int64_t n = static_cast<int64_t>(x.rows());
  const size_t d = x.dim();
  const int l = L / 2;
  const double inv = 1.0 / l;
  out->vectors.Resize(x.rows(), d);
  std::vector<double> acc(d);
  for (int64_t t = 0; t < n; ++t) {
    std::fill(acc.begin(), acc.end(), 0.0);
    for (int k = 0; k < l; ++k) {  // future half, including t
      const int64_t s = t + k;
      if (s >= n) break;
      const float* r = x.row(static_cast<size_t>(s));
      for (size_t j = 0; j < d; ++j) acc[j] += r[j];
    }
    for (int k = 1; k <= l; ++k) {  // past half
      const int64_t s = t - k;
      if (s < 0) break;
      const float* r = x.row(static_cast<size_t>(s));
      for (size_t j = 0; j < d; ++j) acc[j] -= r[j];
    }
    double sum = 0.0;
    for (size_t j = 0; j < d; ++j) {
      acc[j] *= inv;
      sum += acc[j];
    }
    float* o = out->vectors.row(static_cast<size_t>(t));
    if (sum == 0.0) {  // the published "forced fix": swap in the raw frame
      const float* r = x.row(static_cast<size_t>(t));
      std::copy(r, r + d, o);
      ++out->fallback_frames;
    } else {
      for (size_t j = 0; j < d; ++j) o[j] = static_cast<float>(acc[j]);
    }
  }
  out->first_centre = 0;
}

// Published-code smoothing: moving mean over [t-l, t+l-1], zero padded, divisor L.
void CompatSmooth(MatrixView x, int L, Sequence* out) {
  const int64_t n = static_cast<int64_t>(x.rows());
  const size_t d = x.dim();
  const int l = L / 2;
  out->vectors.Resize(x.rows(), d);
  std::vector<double> acc(d);
  for (int64_t t = 0; t < n; ++t) {
    std::fill(acc.begin(), acc.end(), 0.0);
    for (int64_t s = std::max<int64_t>(0, t - l); s <= std::min<int64_t>(n - 1, t + l - 1); ++s) {
      const float* r = x.row(static_cast<size_t>(s));
      for (size_t j = 0; j < d; ++j) acc[j] += r[j];
    }
    float* o = out->vectors.row(static_cast<size_t>(t));
    for (size_t j = 0; j < d; ++j) o[j] = static_cast<float>(acc[j] / L);
  }
  out->first_centre = 0;
}

// Full-window delta/smooth for centres l .. N-l with running double sums over
// the input matrix, re-summed from scratch every kResum centres.
void FullWindow(MatrixView x, int L, bool delta, Sequence* out) {
  constexpr int64_t kResum = 128;
  const int64_t n = static_cast<int64_t>(x.rows());
  const size_t d = x.dim();
  const int l = L / 2;
  const int64_t count = n - L + 1;
  out->vectors.Resize(static_cast<size_t>(count), d);
  out->first_centre = l;
  std::vector<double> s_new(d), s_old(d);  // [c, c+l-1] and [c-l, c-1]
  auto add = [&](std::vector<double>& s, int64_t row, double sign) {
    const float* r = x.row(static_cast<size_t>(row));
    for (size_t j = 0; j < d; ++j) s[j] += sign * r[j];
  };
  for (int64_t i = 0; i < count; ++i) {
    const int64_t c = i + l;
    if (i % kResum == 0) {
      std::fill(s_new.begin(), s_new.end(), 0.0);
      std::fill(s_old.begin(), s_old.end(), 0.0);
      for (int k = 0; k < l; ++k) {
        add(s_new, c + k, 1.0);
        add(s_old, c - l + k, 1.0);
      }
    } else {
      add(s_new, c + l - 1, 1.0);
      add(s_new, c - 1, -1.0);
      add(s_old, c - 1, 1.0);
      add(s_old, c - l - 1, -1.0);
    }
    float* o = out->vectors.row(static_cast<size_t>(i));
    if (delta) {
      for (size_t j = 0; j < d; ++j) o[j] = static_cast<float>((s_new[j] - s_old[j]) / l);
    } else {
      for (size_t j = 0; j < d; ++j) o[j] = static_cast<float>((s_new[j] + s_old[j]) / L);
    }
  }
}

}  // namespace

Result<Sequence> ComputeDescriptors(MatrixView frames, const DescriptorOptions& opts) {
  DELTAMAP_RETURN_IF_ERROR(ValidateLength(opts.op, opts.length));
  if (frames.dim() == 0) return Status::InvalidArgument("descriptors have dimension 0");
  const int64_t bad = FirstNonFiniteRow(frames);
  if (bad >= 0) {
    return Status::InvalidArgument("frame " + std::to_string(bad) + " contains NaN or Inf");
  }
  Sequence out;
  if (opts.op == DescriptorOp::kRaw) {
    out.vectors = Matrix::FromView(frames);
    return out;
  }
  if (static_cast<int64_t>(frames.rows()) < opts.length) {
    return Status::InvalidArgument("traverse has " + std::to_string(frames.rows()) +
                                   " frames, fewer than the filter length L=" + std::to_string(opts.length));
  }
  const bool delta = opts.op == DescriptorOp::kDelta;
  if (opts.mode == DescriptorMode::kReferenceCompat) {
    if (delta) CompatDelta(frames, opts.length, &out);
    else CompatSmooth(frames, opts.length, &out);
  } else {
    FullWindow(frames, opts.length, delta, &out);
  }
  return out;
}

// ---------------------------------------------------------------- streaming

StreamingDelta::StreamingDelta(size_t dim, int length, int resum_every)
    : dim_(dim), length_(length), half_(length / 2), resum_every_(std::max(1, resum_every)),
      ring_(static_cast<size_t>(length) * dim), sum_new_(dim), sum_old_(dim) {
  assert(ValidateLength(DescriptorOp::kDelta, length).ok());
}

void StreamingDelta::Reset() {
  seen_ = 0;
  std::fill(sum_new_.begin(), sum_new_.end(), 0.0);
  std::fill(sum_old_.begin(), sum_old_.end(), 0.0);
}

void StreamingDelta::Resum() {
  // Newest half: arrivals seen-l .. seen-1; oldest half: seen-L .. seen-l-1.
  std::fill(sum_new_.begin(), sum_new_.end(), 0.0);
  std::fill(sum_old_.begin(), sum_old_.end(), 0.0);
  for (int k = 0; k < length_; ++k) {
    const int64_t t = seen_ - length_ + k;
    if (t < 0) continue;
    const float* r = &ring_[static_cast<size_t>(t % length_) * dim_];
    std::vector<double>& s = (k >= half_) ? sum_new_ : sum_old_;
    for (size_t j = 0; j < dim_; ++j) s[j] += r[j];
  }
}

std::optional<int64_t> StreamingDelta::Push(const float* frame, float* out) {
  const int64_t t = seen_;
  const size_t slot = static_cast<size_t>(t % length_);
  float* dst = &ring_[slot * dim_];
  // The slot holds arrival t-L (leaving the window); t-l moves from new to old.
  const float* mid = (t >= half_) ? &ring_[static_cast<size_t>((t - half_) % length_) * dim_] : nullptr;
  const bool full_before = t >= length_;
  for (size_t j = 0; j < dim_; ++j) {
    const double x = frame[j];
    const double m = mid ? mid[j] : 0.0;
    const double o = full_before ? dst[j] : 0.0;
    sum_new_[j] += x - m;
    sum_old_[j] += m - o;
  }
  std::copy(frame, frame + dim_, dst);
  ++seen_;
  if (seen_ % resum_every_ == 0) Resum();
  if (seen_ < length_) return std::nullopt;
  const double inv = 1.0 / half_;
  for (size_t j = 0; j < dim_; ++j) out[j] = static_cast<float>((sum_new_[j] - sum_old_[j]) * inv);
  return t - half_ + 1;
}

StreamingSmooth::StreamingSmooth(size_t dim, int length)
    : dim_(dim), length_(length), ring_(static_cast<size_t>(length) * dim) {}

std::optional<int64_t> StreamingSmooth::Push(const float* frame, float* out) {
  const int64_t t = seen_++;
  std::copy(frame, frame + dim_, &ring_[static_cast<size_t>(t % length_) * dim_]);
  if (seen_ < length_) return std::nullopt;
  // Direct re-sum: L * dim per frame, exact and drift-free.
  std::vector<double> acc(dim_, 0.0);
  for (int k = 0; k < length_; ++k) {
    const float* r = &ring_[static_cast<size_t>(k) * dim_];
    for (size_t j = 0; j < dim_; ++j) acc[j] += r[j];
  }
  for (size_t j = 0; j < dim_; ++j) out[j] = static_cast<float>(acc[j] / length_);
  return t - length_ / 2 + 1;
}

// ---------------------------------------------------------------- multi-delta

Result<MultiDelta> ComputeMultiDelta(MatrixView frames, const std::vector<int>& spans) {
  if (spans.empty()) return Status::InvalidArgument("multi-delta needs at least one span");
  MultiDelta md;
  md.spans = spans;
  for (int span : spans) {
    DescriptorOptions o;
    o.op = DescriptorOp::kDelta;
    o.length = span;
    DELTAMAP_ASSIGN_OR_RETURN(Sequence s, ComputeDescriptors(frames, o));
    NormalizeRows(&s.vectors);
    md.per_span.push_back(std::move(s));
  }
  return md;
}

Result<Matrix> MultiDeltaDistances(const MultiDelta& ref, int64_t n_ref_frames, const MultiDelta& qry,
                                   int64_t n_qry_frames) {
  if (ref.per_span.empty() || qry.per_span.empty()) return Status::InvalidArgument("empty multi-delta");
  if (ref.per_span[0].vectors.dim() != qry.per_span[0].vectors.dim()) {
    return Status::InvalidArgument("multi-delta dimension mismatch");
  }
  Matrix dist(static_cast<size_t>(n_ref_frames), static_cast<size_t>(n_qry_frames),
              std::numeric_limits<float>::infinity());
  std::vector<float> sims;
  for (const Sequence& a : ref.per_span) {
    for (const Sequence& b : qry.per_span) {
      const size_t na = a.vectors.rows(), nb = b.vectors.rows();
      if (na == 0 || nb == 0) continue;
      sims.resize(na * nb);
      SgemmNT(a.vectors.view(), b.vectors.view(), sims.data(), nb);
      for (size_t i = 0; i < na; ++i) {
        const int64_t fr = a.centre(i);
        if (fr < 0 || fr >= n_ref_frames) continue;
        float* drow = dist.row(static_cast<size_t>(fr));
        for (size_t j = 0; j < nb; ++j) {
          const int64_t fq = b.centre(j);
          if (fq < 0 || fq >= n_qry_frames) continue;
          drow[fq] = std::min(drow[fq], 1.0f - sims[i * nb + j]);
        }
      }
    }
  }
  return dist;
}

}  // namespace deltamap::index
