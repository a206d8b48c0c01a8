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

// Sliding window sums for outputs t in [t_begin, t_end):
//   future(t) = sum of x_s for s in [t, t+l-1], past(t) = sum for s in [t-l, t-1],
// with frames outside [0, N) counting as zero (the published code's padding).
// Sums are kept in double; each block of kChunk outputs starts from an exact
// re-sum, so rounding cannot drift, and blocks run in parallel.
// emit(t, future, past, out_row) writes output t - t_begin.
template <typename Emit>
void WindowSums(MatrixView x, int l, int64_t t_begin, int64_t t_end, Matrix* out, Emit&& emit) {
  constexpr int64_t kChunk = 128;
  const int64_t n = static_cast<int64_t>(x.rows());
  const size_t d = x.dim();
  const int64_t chunks = (t_end - t_begin + kChunk - 1) / kChunk;
#pragma omp parallel
  {
    std::vector<double> fut(d), past(d);
    auto add = [&](std::vector<double>& acc, int64_t s, double sign) {
      if (s < 0 || s >= n) return;
      const float* r = x.row(static_cast<size_t>(s));
      for (size_t j = 0; j < d; ++j) acc[j] += sign * r[j];
    };
#pragma omp for schedule(static)
    for (int64_t c = 0; c < chunks; ++c) {
      const int64_t b = t_begin + c * kChunk, e = std::min(t_end, b + kChunk);
      std::fill(fut.begin(), fut.end(), 0.0);
      std::fill(past.begin(), past.end(), 0.0);
      for (int k = 0; k < l; ++k) {
        add(fut, b + k, 1.0);
        add(past, b - l + k, 1.0);
      }
      for (int64_t t = b; t < e; ++t) {
        if (t > b) {  // slide from t-1 to t
          add(fut, t - 1, -1.0);
          add(fut, t + l - 1, 1.0);
          add(past, t - 1, 1.0);
          add(past, t - 1 - l, -1.0);
        }
        emit(t, fut, past, out->row(static_cast<size_t>(t - t_begin)));
      }
    }
  }
}

}  // namespace

Result<Sequence> ComputeDescriptors(MatrixView frames, const DescriptorOptions& opts) {
  DELTAMAP_RETURN_IF_ERROR(ValidateLength(opts.op, opts.length));
  if (frames.dim() == 0) return Status::InvalidArgument("descriptors have dimension 0");
  const int64_t bad = FirstNonFiniteRow(frames);
  if (bad >= 0) {
    return Status::Unprocessable("frame " + std::to_string(bad) + " contains NaN or Inf");
  }
  Sequence out;
  if (opts.op == DescriptorOp::kRaw) {
    out.vectors = Matrix::FromView(frames);
    return out;
  }
  if (static_cast<int64_t>(frames.rows()) < opts.length) {
    return Status::Unprocessable("traverse has " + std::to_string(frames.rows()) +
                                 " frames, fewer than the filter length L=" + std::to_string(opts.length));
  }
  const bool delta = opts.op == DescriptorOp::kDelta;
  const bool compat = opts.mode == DescriptorMode::kReferenceCompat;
  const int L = opts.length, l = L / 2;
  const int64_t n = static_cast<int64_t>(frames.rows());
  const size_t d = frames.dim();
  // Published code: N outputs, zero padded. Default: full windows only, centres l .. N-l.
  const int64_t t_begin = compat ? 0 : l, t_end = compat ? n : n - l + 1;
  out.first_centre = t_begin;
  out.vectors.Resize(static_cast<size_t>(t_end - t_begin), d);
  std::vector<char> fell_back(static_cast<size_t>(t_end - t_begin), 0);
  if (delta) {
    const double inv = 1.0 / l;
    WindowSums(frames, l, t_begin, t_end, &out.vectors,
               [&](int64_t t, const std::vector<double>& fut, const std::vector<double>& past, float* o) {
                 if (compat) {
                   // The published "forced fix": a delta whose components sum to
                   // exactly zero is replaced by the raw frame.
                   double sum = 0.0;
                   for (size_t j = 0; j < d; ++j) sum += (fut[j] - past[j]) * inv;
                   if (sum == 0.0) {
                     const float* r = frames.row(static_cast<size_t>(t));
                     std::copy(r, r + d, o);
                     fell_back[static_cast<size_t>(t - t_begin)] = 1;
                     return;
                   }
                 }
                 for (size_t j = 0; j < d; ++j) o[j] = static_cast<float>((fut[j] - past[j]) * inv);
               });
  } else {
    WindowSums(frames, l, t_begin, t_end, &out.vectors,
               [&](int64_t, const std::vector<double>& fut, const std::vector<double>& past, float* o) {
                 for (size_t j = 0; j < d; ++j) o[j] = static_cast<float>((fut[j] + past[j]) / L);
               });
  }
  for (char f : fell_back) out.fallback_frames += f;
  return out;
}

// ---------------------------------------------------------------- streaming

StreamingDelta::StreamingDelta(size_t dim, int length, int resum_every)
    : dim_(dim),
      length_(length),
      half_(length / 2),
      resum_every_(std::max(1, resum_every)),
      ring_(static_cast<size_t>(length) * dim),
      sum_new_(dim),
      sum_old_(dim) {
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

DescriptorStream::DescriptorStream(DescriptorOp op, size_t dim, int length) : dim_(dim) {
  if (op == DescriptorOp::kDelta) delta_ = std::make_unique<StreamingDelta>(dim, length);
  if (op == DescriptorOp::kSmooth) smooth_ = std::make_unique<StreamingSmooth>(dim, length);
  if (op != DescriptorOp::kRaw) lag_ = length / 2 - 1;
}

bool DescriptorStream::Push(const float* frame, float* out) {
  if (delta_) return delta_->Push(frame, out).has_value();
  if (smooth_) return smooth_->Push(frame, out).has_value();
  std::copy(frame, frame + dim_, out);
  return true;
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
