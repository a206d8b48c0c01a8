#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>

#include "deltamap/base/bytes.h"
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

  Result<std::string> SerializeStructure() const override {
    return EncodeBlob(HeaderFor(*this, IndexOptions{}), std::string_view());
  }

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
            for (size_t j = 1; j < rn; ++j)
              if (s[j] > s[best]) best = j;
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

namespace {
constexpr char kBlobMagic[8] = {'D', 'M', 'I', 'D', 'X', 0, 0, 1};
constexpr uint32_t kMaxBlobVersion = 2;
}  // namespace

uint32_t VectorsFingerprint(MatrixView v) {
  ByteWriter w;
  w.Put<uint64_t>(v.rows());
  w.Put<uint64_t>(v.dim());
  uint32_t crc = Crc32(w.str().data(), w.str().size());
  const size_t step = std::max<size_t>(1, v.rows() / 4096);
  for (size_t r = 0; r < v.rows(); r += step) crc = Crc32(v.row(r), v.dim() * sizeof(float), crc);
  return crc;
}

BlobHeader HeaderFor(const NnIndex& index, const IndexOptions& opts) {
  BlobHeader h;
  h.type = static_cast<uint32_t>(index.type());
  if (index.type() == IndexType::kFlannKMeans) {
    h.branching = opts.branching;
    h.iterations = opts.iterations;
  } else if (index.type() == IndexType::kFlannKdTree) {
    h.trees = opts.trees;
  }
  h.rows = index.size();
  h.dim = index.dim();
  h.fingerprint = VectorsFingerprint(index.vectors());
  return h;
}

std::string EncodeBlob(const BlobHeader& h, std::string_view payload) {
  ByteWriter w;
  w.Raw(kBlobMagic, sizeof(kBlobMagic));
  w.Put<uint32_t>(h.version);
  char flann_version[16] = {0};
  std::snprintf(flann_version, sizeof(flann_version), "%s", FlannVersion());
  w.Raw(flann_version, sizeof(flann_version));
  w.Put<uint32_t>(h.type);
  w.Put<int32_t>(h.branching);
  w.Put<int32_t>(h.iterations);
  w.Put<int32_t>(h.trees);
  w.Put<uint64_t>(h.rows);
  w.Put<uint64_t>(h.dim);
  w.Put<uint32_t>(h.fingerprint);
  w.Put<uint64_t>(payload.size());
  w.Put<uint32_t>(Crc32(payload.data(), payload.size()));
  w.Put<uint32_t>(Crc32(w.str().data(), w.str().size()));  // header CRC
  w.Raw(payload.data(), payload.size());
  return w.Take();
}

Result<std::string_view> DecodeBlob(std::string_view blob, BlobHeader* h) {
  constexpr size_t kHeader = 8 + 4 + 16 + 4 * 4 + 8 + 8 + 4 + 8 + 4 + 4;
  if (blob.size() < kHeader) return Status::Corruption("index blob shorter than its header");
  ByteReader r(blob);
  char magic[8], flann_version[16];
  uint32_t version, payload_crc, header_crc;
  uint64_t payload_len;
  r.Raw(magic, 8);
  if (std::memcmp(magic, kBlobMagic, 8) != 0) return Status::Corruption("index blob: bad magic");
  r.Get(&version);
  r.Raw(flann_version, 16);
  r.Get(&h->type);
  r.Get(&h->branching);
  r.Get(&h->iterations);
  r.Get(&h->trees);
  r.Get(&h->rows);
  r.Get(&h->dim);
  r.Get(&h->fingerprint);
  r.Get(&payload_len);
  r.Get(&payload_crc);
  const size_t crc_at = r.pos();
  r.Get(&header_crc);
  if (Crc32(blob.data(), crc_at) != header_crc) return Status::Corruption("index blob: header checksum mismatch");
  if (version < 1 || version > kMaxBlobVersion ||
      (version == 2 && h->type == static_cast<uint32_t>(IndexType::kExact))) {
    return Status::Corruption("index blob: format version " + std::to_string(version));
  }
  h->version = version;
  flann_version[15] = 0;
  if (std::string(flann_version) != FlannVersion()) {
    return Status::Corruption(std::string("index blob written by FLANN ") + flann_version + ", this build has " +
                              FlannVersion());
  }
  if (payload_len != r.remaining()) return Status::Corruption("index blob: payload length mismatch (truncated?)");
  const std::string_view payload = blob.substr(r.pos());
  if (Crc32(payload.data(), payload.size()) != payload_crc)
    return Status::Corruption("index blob: payload checksum mismatch");
  return payload;
}

Result<std::unique_ptr<NnIndex>> LoadIndex(Matrix&& normalised, const IndexOptions& opts, std::string_view blob) {
  BlobHeader h;
  DELTAMAP_ASSIGN_OR_RETURN(std::string_view payload, DecodeBlob(blob, &h));
  if (h.type != static_cast<uint32_t>(opts.type))
    return Status::Corruption("index blob: index type differs from the map's");
  if ((opts.type == IndexType::kFlannKMeans && (h.branching != opts.branching || h.iterations != opts.iterations)) ||
      (opts.type == IndexType::kFlannKdTree && h.trees != opts.trees)) {
    return Status::Corruption("index blob: index parameters differ from the map's");
  }
  if (h.rows != normalised.rows() || h.dim != normalised.dim()) {
    return Status::Corruption("index blob: built over " + std::to_string(h.rows) + " x " + std::to_string(h.dim) +
                              " vectors, the map has " + std::to_string(normalised.rows()) + " x " +
                              std::to_string(normalised.dim()));
  }
  if (h.fingerprint != VectorsFingerprint(normalised.view())) {
    return Status::Corruption("index blob: built over different vectors");
  }
  if (opts.type == IndexType::kExact) return MakeExactIndex(std::move(normalised));
  return LoadFlannIndex(std::move(normalised), opts, payload, h.version);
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
