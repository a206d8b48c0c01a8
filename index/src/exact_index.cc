#include <algorithm>
#include <cmath>
#include <limits>

#include "deltamap/index/nn_index.h"
#include "gemm.h"
#include "index_internal.h"

namespace deltamap::index {
namespace {

constexpr size_t kQueryBlock = 256;
constexpr size_t kRefBlock = 8192;

// Keeps the k best (lowest distance, then lowest id) of a stream.
struct TopK {
  size_t k;
  std::vector<std::pair<float, int64_t>> items;  // sorted ascending
  explicit TopK(size_t kk) : k(kk) { items.reserve(kk + 1); }
  void Offer(float d, int64_t id) {
    if (items.size() == k) {
      const auto& worst = items.back();
      if (d > worst.first || (d == worst.first && id > worst.second)) return;
    }
    auto pos = std::upper_bound(items.begin(), items.end(), std::make_pair(d, id));
    items.insert(pos, {d, id});
    if (items.size() > k) items.pop_back();
  }
};

class ExactIndex final : public NnIndex {
 public:
  explicit ExactIndex(Matrix v) : NnIndex(std::move(v)) {}
  IndexType type() const override { return IndexType::kExact; }
  std::string Describe() const override { return std::string("exact(gemm=") + GemmKernelName() + ")"; }

  using NnIndex::Search;
  Status Search(MatrixView q, size_t k, Neighbors* out, int /*checks*/) const override {
    DELTAMAP_RETURN_IF_ERROR(CheckSearchArgs(*this, q, k));
    PrepareNeighbors(q.rows(), k, out);
    const size_t n = size();
    std::vector<float> sims(kQueryBlock * std::min(kRefBlock, std::max<size_t>(n, 1)));
    for (size_t qb = 0; qb < q.rows(); qb += kQueryBlock) {
      const size_t qn = std::min(kQueryBlock, q.rows() - qb);
      std::vector<TopK> tops(qn, TopK(k));
      for (size_t rb = 0; rb < n; rb += kRefBlock) {
        const size_t rn = std::min(kRefBlock, n - rb);
        SgemmNT(q.Slice(qb, qn), vectors_.view().Slice(rb, rn), sims.data(), rn);
        for (size_t i = 0; i < qn; ++i) {
          const float* s = &sims[i * rn];
          if (k == 1) {  // fast path: argmax, first index wins ties
            size_t best = 0;
            for (size_t j = 1; j < rn; ++j) if (s[j] > s[best]) best = j;
            tops[i].Offer(1.0f - s[best], static_cast<int64_t>(rb + best));
          } else {
            for (size_t j = 0; j < rn; ++j) tops[i].Offer(1.0f - s[j], static_cast<int64_t>(rb + j));
          }
        }
      }
      for (size_t i = 0; i < qn; ++i) {
        for (size_t j = 0; j < tops[i].items.size(); ++j) {
          out->distances[(qb + i) * k + j] = tops[i].items[j].first;
          out->ids[(qb + i) * k + j] = tops[i].items[j].second;
        }
      }
    }
    return Status::Ok();
  }
};

}  // namespace

Status CheckSearchArgs(const NnIndex& index, MatrixView q, size_t k) {
  if (k == 0) return Status::InvalidArgument("k must be >= 1");
  if (q.rows() > 0 && q.dim() != index.dim()) {
    return Status::InvalidArgument("query dimension " + std::to_string(q.dim()) + " does not match index dimension " +
                                   std::to_string(index.dim()));
  }
  return Status::Ok();
}

void PrepareNeighbors(size_t queries, size_t k, Neighbors* out) {
  out->queries = queries;
  out->k = k;
  out->ids.assign(queries * k, -1);
  out->distances.assign(queries * k, std::numeric_limits<float>::infinity());
}

std::unique_ptr<NnIndex> MakeExactIndex(Matrix normalised) {
  return std::make_unique<ExactIndex>(std::move(normalised));
}

Result<IndexType> ParseIndexType(const std::string& name) {
  if (name == "exact") return IndexType::kExact;
  if (name == "flann" || name == "kmeans") return IndexType::kFlannKMeans;
  if (name == "kdtree") return IndexType::kFlannKdTree;
  if (name == "linear") return IndexType::kFlannLinear;
  return Status::InvalidArgument("unknown index type '" + name + "' (expected exact, flann, kmeans, kdtree, linear)");
}

const char* IndexTypeName(IndexType t) {
  switch (t) {
    case IndexType::kExact: return "exact";
    case IndexType::kFlannKMeans: return "kmeans";
    case IndexType::kFlannKdTree: return "kdtree";
    case IndexType::kFlannLinear: return "linear";
  }
  return "?";
}

Result<std::unique_ptr<NnIndex>> BuildIndex(Matrix&& data, const IndexOptions& opts) {
  if (data.dim() == 0) return Status::InvalidArgument("index vectors have dimension 0");
  if (FirstNonFiniteRow(data.view()) >= 0) return Status::InvalidArgument("index vectors contain NaN or Inf");
  Matrix v = std::move(data);
  NormalizeRows(&v);
  if (opts.type == IndexType::kExact) return MakeExactIndex(std::move(v));
  return MakeFlannIndex(std::move(v), opts);
}

Result<std::unique_ptr<NnIndex>> BuildIndex(MatrixView data, const IndexOptions& opts) {
  return BuildIndex(Matrix::FromView(data), opts);
}

Status CosineDistanceMatrix(MatrixView a, MatrixView b, Matrix* out) {
  if (a.dim() != b.dim()) return Status::InvalidArgument("dimension mismatch in distance matrix");
  out->Resize(a.rows(), b.rows());
  SgemmNT(a, b, out->data(), b.rows());
  for (float& x : out->storage()) x = 1.0f - x;
  return Status::Ok();
}

double RecallAt1(const Neighbors& approx, const Neighbors& exact) {
  if (exact.queries == 0) return 0.0;
  size_t hit = 0;
  for (size_t q = 0; q < exact.queries; ++q) {
    const int64_t a = approx.id(q, 0), e = exact.id(q, 0);
    if (a == e || (a >= 0 && std::fabs(approx.distance(q, 0) - exact.distance(q, 0)) <= 1e-6f)) ++hit;
  }
  return static_cast<double>(hit) / static_cast<double>(exact.queries);
}

}  // namespace deltamap::index
