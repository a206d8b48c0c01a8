#include "deltamap/index/map_space.h"

#include <cmath>
#include <string>
#include <utility>

namespace deltamap::index {

bool CentresPca(DescriptorOp op) { return op != DescriptorOp::kDelta; }

MapSpace::MapSpace(DescriptorOp op, int length, size_t input_dim, std::shared_ptr<const Pca> pca)
    : op_(op), length_(length), input_dim_(input_dim), pca_(std::move(pca)) {}

DescriptorOptions MapSpace::descriptor(DescriptorMode mode) const {
  DescriptorOptions o;
  o.op = op_;
  o.length = length_;
  o.mode = mode;
  return o;
}

Result<Sequence> MapSpace::Encode(MatrixView frames, DescriptorMode mode) const {
  if (frames.dim() != input_dim_) {
    return Status::Unprocessable("dimension mismatch: the map takes " + std::to_string(input_dim_) +
                                 "-D descriptors, got " + std::to_string(frames.dim()));
  }
  DELTAMAP_ASSIGN_OR_RETURN(Sequence seq, ComputeDescriptors(frames, descriptor(mode)));
  DELTAMAP_RETURN_IF_ERROR(ToMapSpace(&seq));
  return seq;
}

Status MapSpace::ToMapSpace(Sequence* seq, bool normalise) const {
  if (pca_) {
    Matrix projected;
    DELTAMAP_RETURN_IF_ERROR(pca_->Project(seq->vectors.view(), &projected));
    seq->vectors = std::move(projected);
  }
  if (normalise) NormalizeRows(&seq->vectors);
  return Status::Ok();
}

MapSpace::Stream::Stream(const MapSpace& space) : space_(space), stream_(space.op_, space.dim(), space.length_) {}

Result<MatrixView> MapSpace::Stream::Project(MatrixView frames, Projection p, Matrix* scratch) const {
  if (frames.dim() != space_.input_dim()) {
    return Status::InvalidArgument("frames of " + std::to_string(frames.dim()) + "-D, the map space takes " +
                                   std::to_string(space_.input_dim()) + "-D");
  }
  const Pca* pca = space_.pca_.get();
  if (!pca) return frames;
  DELTAMAP_RETURN_IF_ERROR(p == Projection::kRowStable ? pca->ProjectNoCentreRowStable(frames, scratch)
                                                       : pca->ProjectNoCentre(frames, scratch));
  return scratch->view();
}

bool MapSpace::Stream::Next(const float* projected, float* out, float* norm) {
  if (!stream_.Push(projected, out)) return false;
  const size_t k = space_.dim();
  if (const Pca* pca = space_.pca_.get(); pca && pca->centres()) {
    const float* mean = pca->projected_mean().data();
    for (size_t i = 0; i < k; ++i) out[i] -= mean[i];
  }
  if (norm) {
    double s = 0.0;
    for (size_t i = 0; i < k; ++i) s += static_cast<double>(out[i]) * out[i];
    *norm = static_cast<float>(std::sqrt(s));
  }
  NormalizeRow(out, k);
  return true;
}

}  // namespace deltamap::index
