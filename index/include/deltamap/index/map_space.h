// MapSpace: the one encoder from input frames to the vectors a map stores
// and searches. A map's space is its descriptor (raw, smooth or delta with
// filter length L) and, optionally, its PCA; a vector in it is
//   normalise(P(descriptor(frames)))   with P(x) = (x - mean) W^T,
// or normalise(descriptor(frames)) without a PCA. A delta map's PCA does not
// centre (P(x) = x W^T; see CentresPca); maps stored before that keep the
// centring their PCA blob records.
//
// Two forms, algebraically equal (the descriptor kernels are linear and
// their weights sum to 1 for smooth, 0 for delta, so projecting first and
// subtracting the projected mean afterwards gives the same vector):
//  - Encode()/ToMapSpace(): a whole traverse at once, descriptors first,
//    then the centred projection. Batch matching and the offline CLI.
//  - Stream: frames one by one (or batch by batch), projected first without
//    centring, then the streaming descriptor in k dimensions (L x k floats of
//    state), minus the projected mean, normalised. Commits (the window is
//    carried across upload chunks) and vehicle sessions.
// A MapSpace is immutable and safe to share between threads; a Stream is
// single-threaded state.
#pragma once

#include <cstddef>
#include <memory>

#include "deltamap/base/status.h"
#include "deltamap/index/descriptors.h"
#include "deltamap/index/matrix.h"
#include "deltamap/index/pca.h"

namespace deltamap::index {

// Whether the PCA of a map with this descriptor centres its projections
// (PcaOptions::centre): true for raw and smooth, false for delta. A delta's
// kernel sums to zero, so its expected value is zero and the reference's
// mean delta is noise; centring by it turns near-zero deltas (a stopped
// vehicle) into copies of -mean W^T that match each other at distance ~0.
// On Nordland (L = 4, PCA 128, SeqMatch 10) that cost 0.05-0.07 top-1 on the
// causal path and put wrong answers at the top of the confidence order.
bool CentresPca(DescriptorOp op);

class MapSpace {
 public:
  // REQUIRES: ValidateLength(op, length).ok() unless op is kRaw; pca, if not
  // null, has input_dim() == input_dim.
  MapSpace(DescriptorOp op, int length, size_t input_dim, std::shared_ptr<const Pca> pca);

  size_t input_dim() const { return input_dim_; }
  size_t dim() const { return pca_ ? pca_->components() : input_dim_; }  // k, or D without PCA
  DescriptorOptions descriptor(DescriptorMode mode = DescriptorMode::kDefault) const;
  const Pca* pca() const { return pca_.get(); }

  // A whole traverse: its descriptors in `mode`, then ToMapSpace. Errors as
  // ComputeDescriptors (N < L, non-finite input) and kUnprocessable for a
  // frames.dim() other than input_dim().
  Result<Sequence> Encode(MatrixView frames, DescriptorMode mode = DescriptorMode::kDefault) const;
  // Descriptors already computed (input_dim() wide) into the map's space in
  // place: centred projection, then L2 normalisation unless `normalise` is
  // false (an index build normalises its own copy).
  Status ToMapSpace(Sequence* descriptors, bool normalise = true) const;

  class Stream {
   public:
    enum class Projection {
      kBatched,    // one GEMM per batch (fastest; rows may differ in the last bits between batchings)
      kRowStable,  // every row bit-identical whatever batch it came in (sessions)
    };
    explicit Stream(const MapSpace& space);
    // The frames projected without centring (frames.rows() x dim()), into
    // *scratch; without a PCA the frames themselves. The view lives as long
    // as `frames` and *scratch. kInvalidArgument when frames.dim() is not
    // input_dim().
    Result<MatrixView> Project(MatrixView frames, Projection p, Matrix* scratch) const;
    // Pushes one projected frame (dim() floats). When a descriptor is ready
    // writes its map-space vector (dim() floats, normalised) into `out` and
    // returns true; it stands for the frame pushed lag() frames ago. *norm,
    // if given, gets the vector's norm before normalisation (a still
    // vehicle's delta is ~0: the sequence filter's gate).
    bool Next(const float* projected, float* out, float* norm = nullptr);
    int lag() const { return stream_.lag(); }

   private:
    const MapSpace& space_;
    DescriptorStream stream_;
  };

 private:
  DescriptorOp op_;
  int length_;
  size_t input_dim_;
  std::shared_ptr<const Pca> pca_;
};

}  // namespace deltamap::index
