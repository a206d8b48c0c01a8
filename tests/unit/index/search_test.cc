#include <gtest/gtest.h>

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <tuple>

#include "../../testing/test_util.h"
#include "deltamap/index/descriptors.h"
#include "deltamap/index/nn_index.h"
#include "deltamap/index/pca.h"
#include "deltamap/index/synthetic.h"
#include "index_internal.h"

namespace deltamap::index {
namespace {

// Brute-force oracle in double precision.
std::vector<std::pair<double, int64_t>> Oracle(const Matrix& ref, const float* q, size_t k) {
  std::vector<std::pair<double, int64_t>> all;
  for (size_t i = 0; i < ref.rows(); ++i) {
    double dot = 0, nr = 0, nq = 0;
    for (size_t c = 0; c < ref.dim(); ++c) {
      dot += ref.at(i, c) * q[c];
      nr += ref.at(i, c) * ref.at(i, c);
      nq += q[c] * q[c];
    }
    all.emplace_back(1.0 - dot / std::sqrt(nr * nq), static_cast<int64_t>(i));
  }
  std::sort(all.begin(), all.end());
  all.resize(k);
  return all;
}

TEST(ExactIndexTest, MatchesBruteForceTopK) {
  Matrix ref = deltamap::testing::Gaussian(9000, 24, 1);  // > one 8192-row block
  Matrix q = NormalizedCopy(deltamap::testing::Gaussian(300, 24, 2));
  IndexOptions o;
  auto idx = BuildIndex(ref, o);
  ASSERT_OK(idx.status());
  Neighbors nn;
  ASSERT_OK((*idx)->Search(q, 5, &nn));
  for (size_t i = 0; i < q.rows(); ++i) {
    const auto want = Oracle(ref, q.row(i), 5);
    for (size_t j = 0; j < 5; ++j) {
      EXPECT_EQ(nn.id(i, j), want[j].second) << "query " << i << " rank " << j;
      EXPECT_NEAR(nn.distance(i, j), want[j].first, 1e-5);
    }
  }
}

TEST(ExactIndexTest, BadArgumentsAreErrors) {
  auto idx = BuildIndex(deltamap::testing::Gaussian(10, 8, 1), IndexOptions{});
  ASSERT_OK(idx.status());
  Neighbors nn;
  Matrix wrong(3, 7);
  EXPECT_EQ((*idx)->Search(wrong, 1, &nn).code(), StatusCode::kInvalidArgument);
  Matrix ok(3, 8);
  EXPECT_EQ((*idx)->Search(ok, 0, &nn).code(), StatusCode::kInvalidArgument);
  ASSERT_OK((*idx)->Search(ok, 20, &nn));  // k > size: padded with -1 / inf
  EXPECT_EQ(nn.id(0, 15), -1);
  EXPECT_TRUE(std::isinf(nn.distance(0, 15)));
  Matrix nan(2, 8);
  nan.at(1, 3) = std::nanf("");
  EXPECT_EQ(BuildIndex(nan, IndexOptions{}).status().code(), StatusCode::kInvalidArgument);
}

// Route-like data: PCA-reduced, normalised deltas of two synthetic traverses.
struct RouteData {
  Matrix ref, qry;
};
RouteData MakeRouteData(size_t frames, size_t dim_in, int k) {
  SyntheticOptions so;
  so.reference_frames = frames;
  so.dim = dim_in;
  so.query_noise = 0.2;  // queries near the route, as after a good condition-invariant encoding
  so.appearance = 0.0;
  so.offset = 0.0;
  SyntheticPair p = MakeSyntheticPair(so);
  DescriptorOptions d;
  d.length = 8;
  auto r = ComputeDescriptors(p.reference, d);
  auto q = ComputeDescriptors(p.query, d);
  PcaOptions po;
  po.components = k;
  auto pca = Pca::Fit(r->vectors, po);
  RouteData out;
  EXPECT_TRUE(pca->Project(r->vectors, &out.ref).ok());
  EXPECT_TRUE(pca->Project(q->vectors, &out.qry).ok());
  NormalizeRows(&out.qry);
  return out;
}

TEST(FlannIndexTest, DefaultKMeansRecallAtLeast95PercentOfExact) {
  const RouteData d = MakeRouteData(20000, 128, 64);
  auto exact = BuildIndex(d.ref, IndexOptions{});
  ASSERT_OK(exact.status());
  IndexOptions fo;
  fo.type = IndexType::kFlannKMeans;  // defaults otherwise
  auto flann = BuildIndex(d.ref, fo);
  ASSERT_OK(flann.status());
  Neighbors e, a;
  ASSERT_OK((*exact)->Search(d.qry, 1, &e));
  ASSERT_OK((*flann)->Search(d.qry, 1, &a));
  const double recall = RecallAt1(a, e);
  EXPECT_GE(recall, 0.95) << (*flann)->Describe();
  // Distances are exact cosine distances of the returned ids.
  for (size_t i = 0; i < 50; ++i) {
    const int64_t id = a.id(i, 0);
    ASSERT_GE(id, 0);
    double dot = 0;
    for (size_t c = 0; c < d.ref.dim(); ++c) dot += (*flann)->vectors().at(id, c) * d.qry.at(i, c);
    EXPECT_NEAR(a.distance(i, 0), 1.0 - dot, 1e-5);
  }
}

// Shards tile the rows; the split budget keeps recall, and every shard's
// rows are found.
TEST(FlannIndexTest, ShardedKMeansKeepsRecallAndFindsRowsOfEveryShard) {
  const RouteData d = MakeRouteData(10000, 64, 32);
  auto exact = BuildIndex(d.ref, IndexOptions{});
  ASSERT_OK(exact.status());
  IndexOptions fo;
  fo.type = IndexType::kFlannKMeans;
  fo.shards = 2;
  auto flann = BuildIndex(d.ref, fo);
  ASSERT_OK(flann.status());
  EXPECT_NE((*flann)->Describe().find("shards=2"), std::string::npos) << (*flann)->Describe();
  Neighbors e, a;
  ASSERT_OK((*exact)->Search(d.qry, 3, &e));
  ASSERT_OK((*flann)->Search(d.qry, 3, &a));
  EXPECT_GE(RecallAt1(a, e), 0.95) << (*flann)->Describe();
  size_t low = 0, high = 0;
  for (size_t i = 0; i < a.queries; ++i) {
    ASSERT_GE(a.id(i, 0), 0);
    (static_cast<size_t>(a.id(i, 0)) < d.ref.rows() / 2 ? low : high) += 1;
    for (size_t j = 1; j < 3; ++j) EXPECT_LE(a.distance(i, j - 1), a.distance(i, j));
  }
  EXPECT_GT(low, a.queries / 4);
  EXPECT_GT(high, a.queries / 4);
}

TEST(FlannIndexTest, AutoShardsAreOnePerMillionRowsAtMostOnePerThread) {
  IndexOptions o;
  o.type = IndexType::kFlannKMeans;
  EXPECT_EQ(ResolveShards(o, 20000), 1u);
  EXPECT_EQ(ResolveShards(o, kRowsPerAutoShard - 1), 1u);
  const size_t threads = static_cast<size_t>(omp_get_max_threads());
  EXPECT_EQ(ResolveShards(o, 10 * kRowsPerAutoShard), std::min<size_t>(10, threads));
  o.shards = 5;
  EXPECT_EQ(ResolveShards(o, 3), 3u);  // never more shards than rows
  EXPECT_EQ(ResolveShards(o, 10 * kRowsPerAutoShard), 5u);
}

TEST(FlannIndexTest, LinearIndexIsExact) {
  const RouteData d = MakeRouteData(3000, 32, 16);
  IndexOptions lo;
  lo.type = IndexType::kFlannLinear;
  auto lin = BuildIndex(d.ref, lo);
  auto exact = BuildIndex(d.ref, IndexOptions{});
  ASSERT_OK(lin.status());
  Neighbors e, a;
  ASSERT_OK((*exact)->Search(d.qry, 3, &e));
  ASSERT_OK((*lin)->Search(d.qry, 3, &a));
  EXPECT_GE(RecallAt1(a, e), 0.999);
}

TEST(DistanceMatrixTest, IsOneMinusDot) {
  Matrix a = NormalizedCopy(deltamap::testing::Gaussian(7, 5, 1));
  Matrix b = NormalizedCopy(deltamap::testing::Gaussian(9, 5, 2));
  Matrix d;
  ASSERT_OK(CosineDistanceMatrix(a, b, &d));
  ASSERT_EQ(d.rows(), 7u);
  ASSERT_EQ(d.dim(), 9u);
  for (size_t i = 0; i < 7; ++i) {
    for (size_t j = 0; j < 9; ++j) {
      double dot = 0;
      for (size_t c = 0; c < 5; ++c) dot += a.at(i, c) * b.at(j, c);
      EXPECT_NEAR(d.at(i, j), 1.0 - dot, 1e-6);
    }
  }
}

}  // namespace
}  // namespace deltamap::index

namespace deltamap::index {
namespace {

// (type, shards): shards 0 is auto, one shard at these sizes.
class IndexBlobTest : public ::testing::TestWithParam<std::tuple<IndexType, int>> {
 protected:
  IndexOptions Options() const {
    IndexOptions o;
    o.type = std::get<0>(GetParam());
    o.shards = std::get<1>(GetParam());
    return o;
  }
  IndexType type() const { return std::get<0>(GetParam()); }
};

TEST_P(IndexBlobTest, RoundTripGivesIdenticalResults) {
  const RouteData d = MakeRouteData(20000, 64, 32);
  const IndexOptions o = Options();
  auto built = BuildIndex(d.ref, o);
  ASSERT_OK(built.status());
  auto blob = (*built)->SerializeStructure();
  ASSERT_OK(blob.status());
  if (type() != IndexType::kExact) {
    EXPECT_GT(blob->size(), size_t{64} << 10);  // past FLANN's abort threshold
  }
  BlobHeader h;
  ASSERT_OK(DecodeBlob(*blob, &h).status());
  EXPECT_EQ(h.version, o.shards > 1 ? 2u : 1u);
  auto loaded = LoadIndex(NormalizedCopy(d.ref), o, *blob);
  ASSERT_OK(loaded.status());
  Neighbors a, b;
  ASSERT_OK((*built)->Search(d.qry, 3, &a));
  ASSERT_OK((*loaded)->Search(d.qry, 3, &b));
  EXPECT_EQ(a.ids, b.ids);
  EXPECT_EQ(a.distances, b.distances);
}

TEST_P(IndexBlobTest, DamagedBlobsAreCorruptionNeverACrash) {
  const RouteData d = MakeRouteData(20000, 64, 32);
  const IndexOptions o = Options();
  auto built = BuildIndex(d.ref, o);
  ASSERT_OK(built.status());
  const std::string blob = *(*built)->SerializeStructure();
  std::vector<std::string> bad;
  for (size_t cut : {size_t{0}, size_t{10}, size_t{79}, blob.size() / 2, blob.size() - 1}) {
    if (cut < blob.size()) bad.push_back(blob.substr(0, cut));
  }
  for (size_t pos : {size_t{2}, size_t{40}, blob.size() / 3, blob.size() - 2}) {
    if (pos >= blob.size()) continue;
    std::string f = blob;
    f[pos] ^= 0x04;
    bad.push_back(f);
  }
  for (const auto& b : bad) {
    auto r = LoadIndex(NormalizedCopy(d.ref), o, b);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), StatusCode::kCorruption) << r.status().ToString();
  }
  // Right bytes, wrong vectors or parameters.
  Matrix other = NormalizedCopy(d.ref);
  other.at(0, 0) += 0.5f;
  EXPECT_EQ(LoadIndex(std::move(other), o, blob).status().code(), StatusCode::kCorruption);
  if (type() == IndexType::kFlannKMeans) {
    IndexOptions p = o;
    p.branching = 16;
    EXPECT_EQ(LoadIndex(NormalizedCopy(d.ref), p, blob).status().code(), StatusCode::kCorruption);
  }
}

// A shard table with valid checksums that does not tile the vectors: a
// corruption, before FLANN sees a byte.
TEST(IndexBlobShardsTest, AShardTableThatDoesNotTileTheVectorsIsCorruption) {
  const RouteData d = MakeRouteData(6000, 32, 16);
  IndexOptions o;
  o.type = IndexType::kFlannKMeans;
  o.shards = 3;
  auto built = BuildIndex(d.ref, o);
  ASSERT_OK(built.status());
  const std::string blob = *(*built)->SerializeStructure();
  BlobHeader h;
  auto payload = DecodeBlob(blob, &h);
  ASSERT_OK(payload.status());
  ASSERT_EQ(h.version, 2u);
  // Table: u32 count, then (first, rows, bytes) u64 triples.
  const auto edit = [&](size_t at, uint64_t v) {
    std::string p(*payload);
    std::memcpy(&p[at], &v, 8);
    return EncodeBlob(h, p);
  };
  uint64_t rows0 = 0;
  std::memcpy(&rows0, payload->data() + 4 + 8, 8);
  EXPECT_EQ(rows0, d.ref.rows() / 3);
  const std::vector<std::string> bad = {
      edit(4, 1),                       // the first shard does not start at row 0
      edit(4 + 8, rows0 + 1),           // shards overlap
      edit(4 + 8, 0),                   // an empty shard
      edit(4 + 16, uint64_t{1} << 40),  // bytes beyond the payload
  };
  for (size_t i = 0; i < bad.size(); ++i) {
    auto r = LoadIndex(NormalizedCopy(d.ref), o, bad[i]);
    ASSERT_FALSE(r.ok()) << i;
    EXPECT_EQ(r.status().code(), StatusCode::kCorruption) << i << ": " << r.status().ToString();
  }
  // A version-2 header on an exact index is refused too.
  BlobHeader eh;
  auto exact = BuildIndex(d.ref, IndexOptions{});
  ASSERT_OK(DecodeBlob(*(*exact)->SerializeStructure(), &eh).status());
  eh.version = 2;
  EXPECT_EQ(LoadIndex(NormalizedCopy(d.ref), IndexOptions{}, EncodeBlob(eh, "")).status().code(),
            StatusCode::kCorruption);
}

INSTANTIATE_TEST_SUITE_P(Types, IndexBlobTest,
                         ::testing::Values(std::make_tuple(IndexType::kExact, 0),
                                           std::make_tuple(IndexType::kFlannKMeans, 0),
                                           std::make_tuple(IndexType::kFlannKdTree, 0),
                                           std::make_tuple(IndexType::kFlannKMeans, 3),
                                           std::make_tuple(IndexType::kFlannKdTree, 2)));

}  // namespace
}  // namespace deltamap::index
