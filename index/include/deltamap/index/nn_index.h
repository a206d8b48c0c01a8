// Nearest-neighbour search over L2-normalised vectors by cosine distance.
//
// One interface, two families: exact (blocked GEMM, the oracle) and FLANN
// (L2 on unit vectors, where cosine distance = d^2 / 2). Every index owns a
// normalised copy of its vectors (vectors()), which SeqMatch uses to score
// candidate diagonals exactly. Search() is const and safe to call from many
// threads at once; building is done once, in the factory.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "deltamap/base/status.h"
#include "deltamap/index/matrix.h"

namespace deltamap::index {

// n queries x k results, row-major. Distances are cosine distances
// (1 - cos), ascending; ties broken by smaller id. Missing slots: id -1, +inf.
struct Neighbors {
  size_t queries = 0;
  size_t k = 0;
  std::vector<int64_t> ids;
  std::vector<float> distances;
  int64_t id(size_t q, size_t j) const { return ids[q * k + j]; }
  float distance(size_t q, size_t j) const { return distances[q * k + j]; }
};

enum class IndexType { kExact, kFlannKMeans, kFlannKdTree, kFlannLinear };
Result<IndexType> ParseIndexType(const std::string& name);  // exact|flann|kmeans|kdtree|linear
const char* IndexTypeName(IndexType t);

struct IndexOptions {
  IndexType type = IndexType::kExact;
  // FLANN k-means: branching factor and Lloyd iterations. Default: 32, 11 (FLANN's).
  int branching = 32;
  int iterations = 11;
  // FLANN KD-tree: number of randomised trees. Default: 4.
  int trees = 4;
  // Leaves FLANN checks per query. Higher = better recall, slower.
  // Default 0 = auto: clamp(size / 1000, 128, 4096), which measured recall@1
  // 0.985 at 100k and 0.979 at 1M frames against exact on route-like data
  // (docs/performance.md); a fixed 128 fell to 0.73 at 1M.
  int checks = 0;
  // Extra results FLANN retrieves before exact re-ranking. Default: 0.
  int rerank_extra = 0;
  // FLANN shards: contiguous row ranges, each its own FLANN index, built in
  // parallel (FLANN builds on one thread) and searched with `checks` split
  // evenly between them. 0 = auto (ResolveShards). A built index keeps its
  // shard count in its blob; loading ignores this field.
  int shards = 0;
};

// Auto shards: one per kRowsPerAutoShard rows, at most one per OpenMP
// thread, at least one (a 1M-row map on any machine: 1; 10M on 2 cores: 2).
constexpr size_t kRowsPerAutoShard = 1000000;
size_t ResolveShards(const IndexOptions& opts, size_t size);

class NnIndex {
 public:
  virtual ~NnIndex() = default;
  size_t size() const { return vectors_.rows(); }
  size_t dim() const { return vectors_.dim(); }
  // The stored, L2-normalised vectors; valid for the index's lifetime.
  MatrixView vectors() const { return vectors_.view(); }
  virtual IndexType type() const = 0;
  virtual std::string Describe() const = 0;
  // Top-k of each query row. REQUIRES: queries L2-normalised.
  // Errors: kInvalidArgument for a dimension mismatch or k == 0.
  Status Search(MatrixView queries, size_t k, Neighbors* out) const { return Search(queries, k, out, 0); }
  // Same with a per-call search budget: FLANN leaves to check (0 = the
  // index's IndexOptions::checks). Ignored by exact search.
  virtual Status Search(MatrixView queries, size_t k, Neighbors* out, int checks) const = 0;
  // The index structure as self-validating bytes (docs/storage_format.md):
  // a header (format version, FLANN version, type and parameters, rows, dim,
  // a fingerprint of the vectors, payload length and CRC-32) and, for FLANN,
  // FLANN's own serialisation. The vectors themselves are not included.
  virtual Result<std::string> SerializeStructure() const = 0;

 protected:
  explicit NnIndex(Matrix normalised) : vectors_(std::move(normalised)) {}
  Matrix vectors_;  // declared before any FLANN member: FLANN keeps pointers into it
};

// Builds an index over a normalised copy of `data` (rows are L2-normalised).
Result<std::unique_ptr<NnIndex>> BuildIndex(MatrixView data, const IndexOptions& opts);
// Rebuilds an index over `normalised` (the same vectors it was built on) from
// SerializeStructure() bytes. The header is checked against `opts` and the
// vectors before FLANN sees a byte: FLANN aborts the process on some damaged
// inputs (docs/architecture.md, "Library traps"). Any mismatch or damage is kCorruption, and the
// caller should rebuild with BuildIndex.
Result<std::unique_ptr<NnIndex>> LoadIndex(Matrix&& normalised, const IndexOptions& opts, std::string_view blob);

// A cheap fingerprint of a vector set: CRC-32 over its shape and about 4096
// evenly spaced rows.
uint32_t VectorsFingerprint(MatrixView v);

// The FLANN checks that `opts` resolves to for an index of `size` vectors.
int ResolveChecks(const IndexOptions& opts, size_t size);
// Same, taking ownership of `data` and normalising it in place (no copy).
Result<std::unique_ptr<NnIndex>> BuildIndex(Matrix&& data, const IndexOptions& opts);

// Cosine distances between every row of a (n x d) and b (m x d), both
// normalised: out is n x m, row-major, 1 - a_i . b_j.
Status CosineDistanceMatrix(MatrixView a, MatrixView b, Matrix* out);

// Fraction of queries whose top-1 id from `approx` equals `exact`'s
// (or has the same distance, within 1e-6, to count exact ties).
double RecallAt1(const Neighbors& approx, const Neighbors& exact);

}  // namespace deltamap::index
