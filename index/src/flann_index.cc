// The only translation unit that includes FLANN.
#include <flann/flann.hpp>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <mutex>

#include "index_internal.h"

namespace deltamap::index {
namespace {

void QuietFlannOnce() {
  static std::once_flag once;
  std::call_once(once, [] { flann::log_verbosity(flann::FLANN_LOG_NONE); });  // FLANN logs to stdout
}

class FlannIndex final : public NnIndex {
 public:
  FlannIndex(Matrix v, const IndexOptions& opts) : NnIndex(std::move(v)), opts_(opts) {
    opts_.checks = ResolveChecks(opts, size());
  }

  Status Build() {
    QuietFlannOnce();
    try {
      flann::Matrix<float> data(vectors_.data(), vectors_.rows(), vectors_.dim());
      if (opts_.type == IndexType::kExact) return Status::InvalidArgument("not a FLANN index type");
      index_ = MakeConcrete(data, ParamsFor(opts_));
      index_->buildIndex();
    } catch (const std::exception& e) {
      return Status::Internal(std::string("FLANN build failed: ") + e.what());
    }
    return Status::Ok();
  }

  Status Load(std::string_view payload) {
    QuietFlannOnce();
    FILE* f = fmemopen(const_cast<char*>(payload.data()), payload.size(), "rb");
    if (!f) return Status::Internal("fmemopen failed");
    try {
      flann::Matrix<float> data(vectors_.data(), vectors_.rows(), vectors_.dim());
      index_ = MakeConcrete(data, ParamsFor(opts_));
      index_->loadIndex(f);
    } catch (const std::exception& e) {
      std::fclose(f);
      return Status::Corruption(std::string("FLANN could not load the index: ") + e.what());
    }
    std::fclose(f);
    if (index_->size() != size()) return Status::Corruption("FLANN index size differs from the vectors");
    return Status::Ok();
  }

  Result<std::string> SerializeStructure() const override {
    char* buf = nullptr;
    size_t len = 0;
    FILE* f = open_memstream(&buf, &len);
    if (!f) return Status::Internal("open_memstream failed");
    try {
      index_->saveIndex(f);
    } catch (const std::exception& e) {
      std::fclose(f);
      std::free(buf);
      return Status::Internal(std::string("FLANN could not save the index: ") + e.what());
    }
    std::fclose(f);
    std::string payload(buf, len);
    std::free(buf);
    return EncodeBlob(HeaderFor(*this, opts_), payload);
  }

  IndexType type() const override { return opts_.type; }
  std::string Describe() const override {
    std::string s = std::string("flann-") + IndexTypeName(opts_.type) + "(";
    if (opts_.type == IndexType::kFlannKMeans) {
      s += "branching=" + std::to_string(opts_.branching) + ",iterations=" + std::to_string(opts_.iterations) + ",";
    } else if (opts_.type == IndexType::kFlannKdTree) {
      s += "trees=" + std::to_string(opts_.trees) + ",";
    }
    return s + "checks=" + std::to_string(opts_.checks) + ")";
  }

  using NnIndex::Search;
  Status Search(MatrixView q, size_t k, Neighbors* out, int checks) const override {
    DELTAMAP_RETURN_IF_ERROR(CheckSearchArgs(*this, q, k));
    PrepareNeighbors(q.rows(), k, out);
    if (q.rows() == 0 || size() == 0) return Status::Ok();
    const size_t kk = std::min(size(), k + static_cast<size_t>(std::max(0, opts_.rerank_extra)));
    Matrix qcopy;
    MatrixView qv = q;
    if (!q.contiguous()) {  // FLANN wants a dense buffer
      qcopy = Matrix::FromView(q);
      qv = qcopy.view();
    }
    std::vector<size_t> idx(q.rows() * kk);
    std::vector<float> dist(q.rows() * kk);
    try {
      flann::Matrix<float> fq(const_cast<float*>(qv.data()), qv.rows(), qv.dim());
      flann::Matrix<size_t> fi(idx.data(), q.rows(), kk);
      flann::Matrix<float> fd(dist.data(), q.rows(), kk);
      const int budget = checks > 0 ? checks : opts_.checks;
      flann::SearchParams sp(opts_.type == IndexType::kFlannLinear ? flann::FLANN_CHECKS_UNLIMITED : budget);
      sp.cores = 1;  // concurrency comes from the callers' thread pool
      index_->knnSearch(fq, fi, fd, kk, sp);
    } catch (const std::exception& e) {
      return Status::Internal(std::string("FLANN search failed: ") + e.what());
    }
    // Re-score exactly (1 - dot) and order by (distance, id) like the exact index.
    std::vector<std::pair<float, int64_t>> cand;
    for (size_t i = 0; i < q.rows(); ++i) {
      cand.clear();
      const float* qr = qv.row(i);
      for (size_t j = 0; j < kk; ++j) {
        const size_t id = idx[i * kk + j];
        if (id >= size()) continue;  // FLANN leaves garbage in unfilled slots
        const float* v = vectors_.row(id);
        double dot = 0.0;
        for (size_t c = 0; c < dim(); ++c) dot += static_cast<double>(qr[c]) * v[c];
        cand.emplace_back(static_cast<float>(1.0 - dot), static_cast<int64_t>(id));
      }
      std::sort(cand.begin(), cand.end());
      cand.erase(std::unique(cand.begin(), cand.end()), cand.end());
      for (size_t j = 0; j < std::min(k, cand.size()); ++j) {
        out->distances[i * k + j] = cand[j].first;
        out->ids[i * k + j] = cand[j].second;
      }
    }
    return Status::Ok();
  }

 private:
  IndexOptions opts_;
  using Concrete = flann::NNIndex<flann::L2<float>>;
  static flann::IndexParams ParamsFor(const IndexOptions& o) {
    switch (o.type) {
      case IndexType::kFlannKMeans:
        return flann::KMeansIndexParams(o.branching, o.iterations, flann::FLANN_CENTERS_RANDOM);
      case IndexType::kFlannKdTree: return flann::KDTreeIndexParams(o.trees);
      default: return flann::LinearIndexParams();
    }
  }
  std::unique_ptr<Concrete> MakeConcrete(const flann::Matrix<float>& data, const flann::IndexParams& p) const {
    switch (opts_.type) {
      case IndexType::kFlannKMeans: return std::make_unique<flann::KMeansIndex<flann::L2<float>>>(data, p);
      case IndexType::kFlannKdTree: return std::make_unique<flann::KDTreeIndex<flann::L2<float>>>(data, p);
      default: return std::make_unique<flann::LinearIndex<flann::L2<float>>>(data, p);
    }
  }
  std::unique_ptr<Concrete> index_;  // after vectors_ (in the base): destroyed first
};

}  // namespace

int ResolveChecks(const IndexOptions& opts, size_t size) {
  if (opts.checks > 0) return opts.checks;
  return static_cast<int>(std::clamp<size_t>(size / 1000, 128, 4096));
}

const char* FlannVersion() { return FLANN_VERSION_; }

Result<std::unique_ptr<NnIndex>> LoadFlannIndex(Matrix normalised, const IndexOptions& opts, std::string_view payload) {
  auto idx = std::make_unique<FlannIndex>(std::move(normalised), opts);
  DELTAMAP_RETURN_IF_ERROR(idx->Load(payload));
  return std::unique_ptr<NnIndex>(std::move(idx));
}

Result<std::unique_ptr<NnIndex>> MakeFlannIndex(Matrix normalised, const IndexOptions& opts) {
  auto idx = std::make_unique<FlannIndex>(std::move(normalised), opts);
  DELTAMAP_RETURN_IF_ERROR(idx->Build());
  return std::unique_ptr<NnIndex>(std::move(idx));
}

}  // namespace deltamap::index
