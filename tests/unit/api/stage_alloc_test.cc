// A session stream's steady-state steps allocate nothing: every stage's
// frames after warm-up, between the map index's own global searches (which
// allocate inside the index). Its own binary: it replaces the global
// operator new with one that counts the calls of the thread that streams.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>

#include "deltamap/api/frame_stream.h"
#include "store_test_util.h"

namespace {
// Counted on the measuring thread only: RocksDB's own threads (its info log's
// timer) allocate whenever they like.
thread_local bool t_counting = false;
std::atomic<size_t> g_allocations{0};
}  // namespace

void* operator new(size_t n) {
  if (t_counting) g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](size_t n) { return operator new(n); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, size_t) noexcept { std::free(p); }
void operator delete[](void* p, size_t) noexcept { std::free(p); }

namespace deltamap::api {
namespace {

using testing::Pair;
using testing::SmallConfig;
using testing::TempDir;
using testing::Upload;

// Allocations while the stream takes `frames` frames from `from` on, one
// batch of 10 at a time, into an answer vector that has room.
size_t AllocationsOver(FrameStream& fs, const index::Matrix& q, size_t from, size_t frames) {
  std::vector<FrameAnswer> out;
  out.reserve(64);
  g_allocations = 0;
  for (size_t off = from; off < from + frames; off += 10) {
    out.clear();
    t_counting = true;
    fs.PushBatch(q.view().Slice(off, 10), off, &out);
    t_counting = false;
  }
  return g_allocations.load();
}

struct Fixture {
  TempDir dir;
  std::unique_ptr<MapStore> store;
  index::SyntheticPair pair = Pair(1500, 48, 31);
  explicit Fixture(IndexChoice idx) {
    store = testing::OpenStore(dir.path());
    EXPECT_TRUE(store->CreateMap("m", SmallConfig(48, idx), nullptr).ok());
    EXPECT_TRUE(Upload(*store, "m", "ref", pair.reference, 256).ok());
  }
};

TEST(StageAllocTest, TheDenseFilterStepsAllocateNothing) {
  Fixture f(IndexChoice::kExact);
  SessionOptions o;
  o.sequence = SequenceMethod::kFilter;
  FrameStream fs(f.store->Snapshot("m"), o);
  ASSERT_FALSE(fs.sparse_filter());
  std::vector<FrameAnswer> warm;
  fs.PushBatch(f.pair.query.view().Slice(0, 200), 0, &warm);  // past warm-up, lag and the proposal's ring
  EXPECT_EQ(AllocationsOver(fs, f.pair.query, 200, 300), 0u);
}

// SeqMatch and raw while tracking search their window; the global search
// (every global_every frames) is pushed past the measured frames. The
// vehicle drives the mapped route itself, so the track holds.
TEST(StageAllocTest, TrackingSeqMatchAndRawStepsAllocateNothing) {
  Fixture f(IndexChoice::kFlann);
  for (SequenceMethod m : {SequenceMethod::kSeqMatch, SequenceMethod::kRaw}) {
    SessionOptions o;
    o.sequence = m;
    o.search = SearchMode::kTracking;
    o.global_every = 100000;
    o.track_max_ratio = 1.0f;  // a match on the diagonal keeps the track, however distinct
    FrameStream fs(f.store->Snapshot("m"), o);
    std::vector<FrameAnswer> warm;
    fs.PushBatch(f.pair.reference.view().Slice(0, 200), 0, &warm);
    ASSERT_TRUE(fs.tracking()) << SequenceMethodName(m);
    const uint64_t globals = fs.global_searches();
    EXPECT_EQ(AllocationsOver(fs, f.pair.reference, 200, 300), 0u) << SequenceMethodName(m);
    EXPECT_TRUE(fs.tracking()) << SequenceMethodName(m);
    EXPECT_EQ(fs.global_searches(), globals) << "no global search was measured";
  }
}

TEST(StageAllocTest, TheSparseFiltersLocalisedStepsAllocateNothing) {
  Fixture f(IndexChoice::kExact);
  SessionOptions o;
  o.sequence = SequenceMethod::kFilter;
  o.dense_filter_max_rows = 100;  // the 1,493-row map counts as large
  o.global_every = 100000;
  FrameStream fs(f.store->Snapshot("m"), o);
  ASSERT_TRUE(fs.sparse_filter());
  std::vector<FrameAnswer> warm;
  fs.PushBatch(f.pair.query.view().Slice(0, 400), 0, &warm);
  const uint64_t globals = fs.global_searches();
  EXPECT_EQ(AllocationsOver(fs, f.pair.query, 400, 300), 0u);
  EXPECT_EQ(fs.global_searches(), globals) << "the filter lost its place: a global search was measured";
}

}  // namespace
}  // namespace deltamap::api
