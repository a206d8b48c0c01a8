// The only translation unit that includes FLANN.
#include <omp.h>
#include <flann/flann.hpp>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <mutex>

#include "deltamap/base/bytes.h"
#include "index_internal.h"

namespace deltamap::index {
namespace {

void QuietFlannOnce() {
  static std::once_flag once;
  std::call_once(once, [] { flann::log_verbosity(flann::FLANN_LOG_NONE); });  // FLANN logs to stdout
}

// FLANN over one or more shards: contiguous row ranges of vectors_, each its
// own FLANN index, built in parallel (FLANN builds on one thread) and
// searched one after the other with the search budget split between them.
class FlannIndex final : public NnIndex {
 public:
  FlannIndex(Matrix v, const IndexOptions& opts) : NnIndex(std::move(v)), opts_(opts) {
    opts_.checks = ResolveChecks(opts, size());
  }

  Status Build() {
    QuietFlannOnce();
    if (opts_.type == IndexType::kExact) return Status::InvalidArgument("not a FLANN index type");
    const size_t n = ResolveShards(opts_, size());
    for (size_t i = 0; i < n; ++i) shards_.push_back({size() * i / n, size() * (i + 1) / n - size() * i / n, nullptr});
    std::vector<std::string> errors(n);
#pragma omp parallel for schedule(dynamic, 1) if (n > 1)
    for (size_t i = 0; i < n; ++i) {
      try {  // nothing may leave an OpenMP region
        shards_[i].index = MakeConcrete(shards_[i]);
        shards_[i].index->buildIndex();
      } catch (const std::exception& e) {
        errors[i] = e.what();
      }
    }
    for (const std::string& e : errors) {
      if (!e.empty()) return Status::Internal("FLANN build failed: " + e);
    }
    return Status::Ok();
  }

  // `payload` is FLANN's bytes for one shard (blob version 1), or the shard
  // table and each shard's bytes (version 2, EncodeShards).
  Status Load(std::string_view payload, uint32_t version) {
    QuietFlannOnce();
    std::vector<std::string_view> parts;
    if (version == 1) {
      shards_.push_back({0, size(), nullptr});
      parts.push_back(payload);
    } else {
      DELTAMAP_RETURN_IF_ERROR(DecodeShards(payload, &parts));
    }
    for (size_t i = 0; i < shards_.size(); ++i) DELTAMAP_RETURN_IF_ERROR(LoadShard(&shards_[i], parts[i]));
    return Status::Ok();
  }

  Result<std::string> SerializeStructure() const override {
    std::vector<std::string> parts;
    for (const Shard& sh : shards_) {
      DELTAMAP_ASSIGN_OR_RETURN(std::string p, SaveShard(sh));
      parts.push_back(std::move(p));
    }
    BlobHeader h = HeaderFor(*this, opts_);
    if (shards_.size() == 1) return EncodeBlob(h, parts[0]);
    h.version = 2;
    return EncodeBlob(h, EncodeShards(parts));
  }

  IndexType type() const override { return opts_.type; }
  std::string Describe() const override {
    std::string s = std::string("flann-") + IndexTypeName(opts_.type) + "(";
    if (opts_.type == IndexType::kFlannKMeans) {
      s += "branching=" + std::to_string(opts_.branching) + ",iterations=" + std::to_string(opts_.iterations) + ",";
    } else if (opts_.type == IndexType::kFlannKdTree) {
      s += "trees=" + std::to_string(opts_.trees) + ",";
    }
    if (shards_.size() > 1) s += "shards=" + std::to_string(shards_.size()) + ",";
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
    const int budget = checks > 0 ? checks : opts_.checks;
    const int per_shard = (budget + static_cast<int>(shards_.size()) - 1) / static_cast<int>(shards_.size());
    std::vector<size_t> idx(q.rows() * kk * shards_.size(), SIZE_MAX);  // global row ids
    for (size_t s = 0; s < shards_.size(); ++s) {
      DELTAMAP_RETURN_IF_ERROR(SearchShard(shards_[s], qv, kk, per_shard, idx.data() + s * q.rows() * kk));
    }
    Rerank(qv, k, kk, idx, out);
    return Status::Ok();
  }

 private:
  using Concrete = flann::NNIndex<flann::L2<float>>;
  struct Shard {
    size_t first = 0, rows = 0;  // rows [first, + rows) of vectors_
    std::unique_ptr<Concrete> index;
  };

  // Writes shard-local neighbours of each query as global row ids into
  // out[q * kk + j]; slots FLANN leaves unfilled stay SIZE_MAX.
  Status SearchShard(const Shard& sh, MatrixView qv, size_t kk, int checks, size_t* out) const {
    const size_t kn = std::min(kk, sh.rows);
    if (kn == 0) return Status::Ok();
    std::vector<size_t> idx(qv.rows() * kn);
    std::vector<float> dist(qv.rows() * kn);
    try {
      flann::Matrix<float> fq(const_cast<float*>(qv.data()), qv.rows(), qv.dim());
      flann::Matrix<size_t> fi(idx.data(), qv.rows(), kn);
      flann::Matrix<float> fd(dist.data(), qv.rows(), kn);
      flann::SearchParams sp(opts_.type == IndexType::kFlannLinear ? flann::FLANN_CHECKS_UNLIMITED : checks);
      sp.cores = 1;  // concurrency comes from the callers' thread pool
      sh.index->knnSearch(fq, fi, fd, kn, sp);
    } catch (const std::exception& e) {
      return Status::Internal(std::string("FLANN search failed: ") + e.what());
    }
    for (size_t i = 0; i < qv.rows(); ++i) {
      for (size_t j = 0; j < kn; ++j) {
        const size_t id = idx[i * kn + j];
        if (id < sh.rows) out[i * kk + j] = sh.first + id;  // FLANN leaves garbage in unfilled slots
      }
    }
    return Status::Ok();
  }

  // Re-scores each query's candidates exactly (1 - dot) and keeps the best k,
  // ordered by (distance, id) like the exact index. idx holds one block of
  // queries x kk ids per shard (SearchShard).
  void Rerank(MatrixView qv, size_t k, size_t kk, const std::vector<size_t>& idx, Neighbors* out) const {
    std::vector<std::pair<float, int64_t>> cand;
    for (size_t i = 0; i < qv.rows(); ++i) {
      cand.clear();
      const float* qr = qv.row(i);
      for (size_t s = 0; s < shards_.size(); ++s) {
        for (size_t j = 0; j < kk; ++j) {
          const size_t id = idx[(s * qv.rows() + i) * kk + j];
          if (id >= size()) continue;
          const float* v = vectors_.row(id);
          double dot = 0.0;
          for (size_t c = 0; c < dim(); ++c) dot += static_cast<double>(qr[c]) * v[c];
          cand.emplace_back(static_cast<float>(1.0 - dot), static_cast<int64_t>(id));
        }
      }
      std::sort(cand.begin(), cand.end());
      cand.erase(std::unique(cand.begin(), cand.end()), cand.end());
      for (size_t j = 0; j < std::min(k, cand.size()); ++j) {
        out->distances[i * k + j] = cand[j].first;
        out->ids[i * k + j] = cand[j].second;
      }
    }
  }

  Status LoadShard(Shard* sh, std::string_view bytes) {
    FILE* f = fmemopen(const_cast<char*>(bytes.data()), bytes.size(), "rb");
    if (!f) return Status::Internal("fmemopen failed");
    try {
      sh->index = MakeConcrete(*sh);
      sh->index->loadIndex(f);
    } catch (const std::exception& e) {
      std::fclose(f);
      return Status::Corruption(std::string("FLANN could not load the index: ") + e.what());
    }
    std::fclose(f);
    if (sh->index->size() != sh->rows) return Status::Corruption("FLANN index size differs from the vectors");
    return Status::Ok();
  }

  static Result<std::string> SaveShard(const Shard& sh) {
    char* buf = nullptr;
    size_t len = 0;
    FILE* f = open_memstream(&buf, &len);
    if (!f) return Status::Internal("open_memstream failed");
    try {
      sh.index->saveIndex(f);
    } catch (const std::exception& e) {
      std::fclose(f);
      std::free(buf);
      return Status::Internal(std::string("FLANN could not save the index: ") + e.what());
    }
    std::fclose(f);
    std::string payload(buf, len);
    std::free(buf);
    return payload;
  }

  // Version 2 payload: u32 shards, then per shard u64 first row, u64 rows,
  // u64 bytes; then each shard's FLANN bytes, in order.
  std::string EncodeShards(const std::vector<std::string>& parts) const {
    ByteWriter w;
    w.Put<uint32_t>(static_cast<uint32_t>(shards_.size()));
    for (size_t i = 0; i < shards_.size(); ++i) {
      w.Put<uint64_t>(shards_[i].first);
      w.Put<uint64_t>(shards_[i].rows);
      w.Put<uint64_t>(parts[i].size());
    }
    for (const std::string& p : parts) w.Raw(p.data(), p.size());
    return w.Take();
  }

  // The shard table of a version 2 payload into shards_, and each shard's
  // bytes into *parts. The shards must tile the vectors in order.
  Status DecodeShards(std::string_view payload, std::vector<std::string_view>* parts) {
    ByteReader r(payload);
    uint32_t n = 0;
    if (!r.Get(&n) || n < 2 || n > 4096 || r.remaining() < n * 24ull) {
      return Status::Corruption("index blob: bad shard table");
    }
    uint64_t next = 0, bytes = 0;
    std::vector<uint64_t> lens(n);
    for (uint32_t i = 0; i < n; ++i) {
      uint64_t first = 0, rows = 0;
      r.Get(&first);
      r.Get(&rows);
      r.Get(&lens[i]);
      if (first != next || rows == 0 || rows > size() - next || lens[i] > payload.size()) {
        return Status::Corruption("index blob: the shards do not tile the vectors");
      }
      shards_.push_back({first, rows, nullptr});
      next += rows;
      bytes += lens[i];
    }
    if (next != size() || bytes != r.remaining()) return Status::Corruption("index blob: bad shard table");
    size_t at = r.pos();
    for (uint32_t i = 0; i < n; ++i) {
      parts->push_back(payload.substr(at, lens[i]));
      at += lens[i];
    }
    return Status::Ok();
  }

  static flann::IndexParams ParamsFor(const IndexOptions& o) {
    switch (o.type) {
      case IndexType::kFlannKMeans:
        return flann::KMeansIndexParams(o.branching, o.iterations, flann::FLANN_CENTERS_RANDOM);
      case IndexType::kFlannKdTree: return flann::KDTreeIndexParams(o.trees);
      default: return flann::LinearIndexParams();
    }
  }
  std::unique_ptr<Concrete> MakeConcrete(const Shard& sh) {
    flann::Matrix<float> data(vectors_.row(sh.first), sh.rows, vectors_.dim());
    const flann::IndexParams p = ParamsFor(opts_);
    switch (opts_.type) {
      case IndexType::kFlannKMeans: return std::make_unique<flann::KMeansIndex<flann::L2<float>>>(data, p);
      case IndexType::kFlannKdTree: return std::make_unique<flann::KDTreeIndex<flann::L2<float>>>(data, p);
      default: return std::make_unique<flann::LinearIndex<flann::L2<float>>>(data, p);
    }
  }

  IndexOptions opts_;
  std::vector<Shard> shards_;  // after vectors_ (in the base): destroyed first
};

}  // namespace

size_t ResolveShards(const IndexOptions& opts, size_t size) {
  if (opts.shards > 0) return std::max<size_t>(1, std::min<size_t>(opts.shards, size));
  const size_t threads = static_cast<size_t>(std::max(1, omp_get_max_threads()));
  return std::clamp<size_t>(size / kRowsPerAutoShard, 1, threads);
}

int ResolveChecks(const IndexOptions& opts, size_t size) {
  if (opts.checks > 0) return opts.checks;
  return static_cast<int>(std::clamp<size_t>(size / 1000, 128, 4096));
}

const char* FlannVersion() { return FLANN_VERSION_; }

Result<std::unique_ptr<NnIndex>> LoadFlannIndex(Matrix normalised, const IndexOptions& opts, std::string_view payload,
                                                uint32_t version) {
  auto idx = std::make_unique<FlannIndex>(std::move(normalised), opts);
  DELTAMAP_RETURN_IF_ERROR(idx->Load(payload, version));
  return std::unique_ptr<NnIndex>(std::move(idx));
}

Result<std::unique_ptr<NnIndex>> MakeFlannIndex(Matrix normalised, const IndexOptions& opts) {
  auto idx = std::make_unique<FlannIndex>(std::move(normalised), opts);
  DELTAMAP_RETURN_IF_ERROR(idx->Build());
  return std::unique_ptr<NnIndex>(std::move(idx));
}

}  // namespace deltamap::index
