// Sequence descriptors: raw, smoothed, delta and multi-delta (Garg et al.,
// "Delta Descriptors", RA-L 2020), in batch and streaming form.
//
// Conventions (docs/algorithms.md has the full story):
// - L is the full filter length (the published code's `-l`), l = L/2. Only even
//   L is accepted; odd L has a kernel that is not zero-sum in the published
//   code and is rejected with kInvalidArgument.
// - Output vector t of a sequence stands for *centre* frame first_centre + t.
//   The delta for centre c is mean(x_c .. x_{c+l-1}) - mean(x_{c-l} .. x_{c-1}).
// - kReferenceCompat reproduces the published code bit for bit in spirit:
//   zero padding at both ends (N outputs, first_centre 0) and the exact
//   zero-component-sum fallback to the raw frame.
// - kDefault emits only full windows: centres l .. N-l (N-L+1 outputs,
//   first_centre l), never pads, never swaps in raw frames. These are exactly
//   the vectors a causal stream can produce, so batch references and streamed
//   queries share one label space.
// All functions are pure and thread-safe; inputs are never modified.
#pragma once

#include <cstdint>
#include <deque>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "deltamap/base/status.h"
#include "deltamap/index/matrix.h"

namespace deltamap::index {

enum class DescriptorOp { kRaw, kSmooth, kDelta };
enum class DescriptorMode { kDefault, kReferenceCompat };

Result<DescriptorOp> ParseDescriptorOp(const std::string& name);  // "raw"|"smooth"|"delta"
const char* DescriptorOpName(DescriptorOp op);

struct DescriptorOptions {
  DescriptorOp op = DescriptorOp::kDelta;
  // Full filter length L (even, >= 2). Ignored for kRaw. Default: 16 (Nordland in the paper).
  int length = 16;
  DescriptorMode mode = DescriptorMode::kDefault;
};

// A sequence of per-frame descriptors labelled by centre frame index.
struct Sequence {
  Matrix vectors;               // rows x dim
  int64_t first_centre = 0;     // vector t stands for frame first_centre + t
  int64_t fallback_frames = 0;  // kReferenceCompat only: frames replaced by raw
  int64_t centre(size_t t) const { return first_centre + static_cast<int64_t>(t); }
};

// Checks L for the op: even and >= 2 for smooth and delta.
Status ValidateLength(DescriptorOp op, int length);

// Computes descriptors for one traverse of N frames (rows of `frames`).
// Errors: kInvalidArgument for odd or < 2 L, N < L, or non-finite input.
Result<Sequence> ComputeDescriptors(MatrixView frames, const DescriptorOptions& opts);

// Number of outputs and the first centre a traverse of n frames gets.
int64_t OutputCount(int64_t n, const DescriptorOptions& opts);
int64_t FirstCentre(const DescriptorOptions& opts);

// Streaming (causal) delta: one frame in, at most one delta out, O(dim) per
// frame via running sums kept in double and re-summed exactly from the ring
// buffer every `resum_every` frames so rounding cannot drift. Memory is
// L * dim floats plus 2 * dim doubles. The output for arrival t >= L-1 is the
// delta of centre t - l + 1, identical (to rounding) to ComputeDescriptors in
// kDefault mode. Not thread-safe; one instance per stream.
class StreamingDelta {
 public:
  // REQUIRES: ValidateLength(kDelta, length).ok(), dim > 0.
  StreamingDelta(size_t dim, int length, int resum_every = 256);

  // Pushes frame t (= frames_seen()). Writes the delta into *out (dim floats)
  // and returns its centre index when the window is full, else nullopt.
  std::optional<int64_t> Push(const float* frame, float* out);

  size_t dim() const { return dim_; }
  int length() const { return length_; }
  int64_t frames_seen() const { return seen_; }
  // The lag between the newest frame and the centre of its delta: l - 1.
  int lag() const { return length_ / 2 - 1; }
  void Reset();

 private:
  void Resum();
  size_t dim_;
  int length_;
  int half_;
  int resum_every_;
  int64_t seen_ = 0;
  std::vector<float> ring_;      // length_ * dim_, slot = t % length_
  std::vector<double> sum_new_;  // sum of the newest half frames
  std::vector<double> sum_old_;  // sum of the oldest half frames
};

// Streaming smoothed descriptor (moving mean of the last L frames), labelled
// with centre t - l + 1 like StreamingDelta, equal to kDefault batch smooth.
class StreamingSmooth {
 public:
  StreamingSmooth(size_t dim, int length);
  std::optional<int64_t> Push(const float* frame, float* out);
  int64_t frames_seen() const { return seen_; }

 private:
  size_t dim_;
  int length_;
  int64_t seen_ = 0;
  std::vector<float> ring_;
};

// Any descriptor op streamed one frame at a time with kDefault semantics:
// delta and smooth through their streaming classes, raw passed through.
// The descriptor written by Push for arrival t stands for centre t - lag().
class DescriptorStream {
 public:
  // REQUIRES: ValidateLength(op, length).ok() for delta and smooth.
  DescriptorStream(DescriptorOp op, size_t dim, int length);
  // Writes dim floats into *out and returns true when a descriptor is ready.
  bool Push(const float* frame, float* out);
  int lag() const { return lag_; }

 private:
  size_t dim_;
  int lag_ = 0;
  std::unique_ptr<StreamingDelta> delta_;
  std::unique_ptr<StreamingSmooth> smooth_;
};

// Multi-Delta (docs/algorithms.md, "Descriptors"): deltas at several spans for both sides;
// the distance of a (ref frame, query frame) pair is the minimum cosine
// distance over all span pairs that are defined at both centres.
struct MultiDelta {
  std::vector<int> spans;
  std::vector<Sequence> per_span;  // L2-normalised, same order as spans
};
Result<MultiDelta> ComputeMultiDelta(MatrixView frames, const std::vector<int>& spans);
// Distance matrix in frame coordinates: n_ref_frames x n_qry_frames, row-major.
// Entries where no span pair is defined are +inf.
Result<Matrix> MultiDeltaDistances(const MultiDelta& ref, int64_t n_ref_frames, const MultiDelta& qry,
                                   int64_t n_qry_frames);

}  // namespace deltamap::index
