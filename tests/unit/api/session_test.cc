#include "deltamap/api/session.h"

#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "candidate_search.h"
#include "deltamap/api/matcher.h"
#include "store_test_util.h"

namespace deltamap::api {
namespace {

using testing::Pair;
using testing::TempDir;
using testing::Upload;

struct Fixture {
  TempDir dir;
  std::unique_ptr<MapStore> store;
  index::SyntheticPair pair;
  Fixture() : pair(Pair(1500, 48, 31)) {
    MapStoreOptions o;
    o.path = dir.path();
    store = std::move(MapStore::Open(o)).value();
    MapConfig c = testing::SmallConfig(48);
    c.seqmatch_length = 10;
    c.sequence = SequenceMethod::kSeqMatch;  // SeqMatch sessions (session_filter_test.cc has the filter's)
    EXPECT_TRUE(store->CreateMap("m", c, nullptr).ok());
    EXPECT_TRUE(Upload(*store, "m", "ref", pair.reference, 256).ok());
    EXPECT_TRUE(store->PutPositions("m", "ref", pair.reference_xy).ok());
  }
};

std::vector<FrameAnswer> Stream(SessionManager& sm, const std::string& id, const index::Matrix& q, size_t batch) {
  std::vector<FrameAnswer> all;
  for (size_t off = 0; off < q.rows(); off += batch) {
    auto r = sm.Post(id, off, q.view().Slice(off, std::min(batch, q.rows() - off)));
    EXPECT_TRUE(r.ok()) << r.status().ToString();
    if (!r.ok()) break;
    all.insert(all.end(), r->begin(), r->end());
  }
  return all;
}

TEST(SessionTest, BatchSizesDoNotChangeMatchesAndAgreeWithTheBatchPath) {
  Fixture f;
  SessionManager sm(*f.store, SessionLimits{});
  std::vector<std::vector<FrameAnswer>> runs;
  for (size_t batch : {1, 7, 10}) {
    auto s = sm.Open("m", SessionOptions{});
    ASSERT_OK(s.status());
    runs.push_back(Stream(sm, s->id, f.pair.query, batch));
  }
  ASSERT_EQ(runs[0].size(), f.pair.query.rows());
  for (size_t j = 0; j < runs[0].size(); ++j) {
    for (int r = 1; r < 3; ++r) {
      ASSERT_EQ(runs[r][j].status, runs[0][j].status) << "frame " << j;
      ASSERT_EQ(runs[r][j].frame, runs[0][j].frame) << "frame " << j;
      ASSERT_EQ(runs[r][j].score, runs[0][j].score) << "frame " << j;
      ASSERT_EQ(runs[r][j].centre, runs[0][j].centre);
    }
  }
  // Warm-up and the centre-index convention: L = 8, lag l - 1 = 3.
  for (size_t j = 0; j < 7; ++j) EXPECT_EQ(runs[0][j].status, FrameStatus::kWarmingUp) << j;
  EXPECT_EQ(runs[0][7].centre, 4);
  EXPECT_EQ(runs[0][100].centre, 97);
  // The batch path (batch deltas, causal candidate SeqMatch) agrees frame for frame,
  // up to float rounding between a streamed and a batch delta.
  MatchParams p;
  p.causal = true;
  auto batch = MatchQuery(*f.store->Snapshot("m"), f.pair.query.view(), p);
  ASSERT_OK(batch.status());
  size_t same = 0, compared = 0;
  for (const auto& r : runs[0]) {
    if (r.centre < 0) continue;
    ++compared;
    same += (*batch)[static_cast<size_t>(r.centre)].frame == r.frame;
  }
  EXPECT_GT(compared, f.pair.query.rows() - 10);
  EXPECT_GE(same, compared * 99 / 100) << same << " of " << compared;
  // The stream localises as well as the batch path, and its estimate of where
  // the vehicle is *now* (l - 1 frames past the centre) is about as good as
  // the match at the centre.
  size_t ok = 0, batch_ok = 0, now_ok = 0, n = 0;
  for (const auto& r : runs[0]) {
    if (!r.has_match) continue;
    ++n;
    const auto& b = (*batch)[static_cast<size_t>(r.centre)];
    ok += std::llabs(r.frame - f.pair.ground_truth[static_cast<size_t>(r.centre)]) <= 2;
    batch_ok += std::llabs(b.frame - f.pair.ground_truth[static_cast<size_t>(r.centre)]) <= 2;
    now_ok += std::llabs(r.current_frame_estimate - f.pair.ground_truth[r.seq]) <= 2;
    EXPECT_TRUE(r.has_position);
  }
  const double acc = static_cast<double>(ok) / n, acc_batch = static_cast<double>(batch_ok) / n;
  EXPECT_NEAR(acc, acc_batch, 0.01);
  EXPECT_GT(acc, 0.7);  // measured 0.82 (k = 16 of a flat 48-D spectrum loses signal)
  EXPECT_GT(static_cast<double>(now_ok) / n, acc - 0.05);
}

// Tracking search: once localised, frames search a window around the
// predicted position (plus a global search every global_every frames). On
// this map (exact index, so "global" is the true top-K) it must localise as
// well as global search, spend most searches in the window, and relocalise
// when the vehicle is moved far outside the window.
TEST(SessionTest, TrackingSearchMatchesGlobalSearchAndRelocalisesAfterAJump) {
  Fixture f;
  // The query drives frames [0, 600) then jumps to [900, 1400).
  const size_t jump_at = 600, jump_to = 900;
  index::Matrix q(jump_at + 500, f.pair.query.dim());
  std::vector<int64_t> truth(q.rows());
  for (size_t j = 0; j < q.rows(); ++j) {
    const size_t src = j < jump_at ? j : jump_to + (j - jump_at);
    std::copy(f.pair.query.row(src), f.pair.query.row(src) + q.dim(), q.row(j));
    truth[j] = f.pair.ground_truth[src];
  }
  auto snap = f.store->Snapshot("m");
  SessionOptions global, tracking;
  global.search = SearchMode::kGlobal;
  tracking.search = SearchMode::kTracking;
  tracking.track_window = 20;
  tracking.global_every = 10;
  FrameStream g(snap, global), t(snap, tracking);
  EXPECT_EQ(FrameStream(snap, SessionOptions{}).search_mode(), SearchMode::kGlobal);  // auto + exact index
  size_t n = 0, g_ok = 0, t_ok = 0, same_top1 = 0;
  int64_t relocalised = -1;
  for (size_t j = 0; j < q.rows(); ++j) {
    const FrameAnswer a = g.Push(q.row(j), j), b = t.Push(q.row(j), j);
    if (b.centre < 0) continue;
    same_top1 += g.last_candidates().ids[0] == t.last_candidates().ids[0];
    const int64_t c = b.centre;
    if (relocalised < 0 && j >= jump_at && b.has_match && c >= static_cast<int64_t>(jump_at) &&
        std::llabs(b.frame - truth[static_cast<size_t>(c)]) <= 2) {
      relocalised = static_cast<int64_t>(j - jump_at);
    }
    if (c + 10 >= static_cast<int64_t>(jump_at) && c < static_cast<int64_t>(jump_at) + 20) continue;  // around the jump
    ++n;
    g_ok += a.has_match && std::llabs(a.frame - truth[static_cast<size_t>(c)]) <= 2;
    t_ok += b.has_match && std::llabs(b.frame - truth[static_cast<size_t>(c)]) <= 2;
  }
  EXPECT_GT(t.local_searches(), q.rows() / 2) << "tracking never engaged";
  EXPECT_LT(t.global_searches(), q.rows() / 2);
  EXPECT_EQ(g.local_searches(), 0u);
  EXPECT_GE(static_cast<double>(t_ok) / n, static_cast<double>(g_ok) / n - 0.02) << t_ok << " vs " << g_ok;
  // Per-frame top-1s differ often on this hard map (k = 16 of a flat 48-D
  // spectrum: the global single-frame top-1 is wrong for about half the
  // frames, which the window ignores); measured 0.48.
  EXPECT_GT(static_cast<double>(same_top1) / n, 0.3);
  ASSERT_GE(relocalised, 0) << "never relocalised after the jump";
  EXPECT_LE(relocalised, 40);
  // A session opened with tracking reports it; bad tracking options are refused.
  SessionManager sm(*f.store, SessionLimits{});
  auto s = sm.Open("m", tracking);
  ASSERT_OK(s.status());
  ASSERT_OK(sm.Post(s->id, 0, q.view().Slice(0, 200)).status());
  auto info = sm.Get(s->id);
  EXPECT_EQ(info->search, SearchMode::kTracking);
  EXPECT_GT(info->local_searches, 50u);
  // Every frame past warm-up (L = 8) searched once, plus the periodic global
  // search on tracked frames (those do both).
  EXPECT_GE(info->local_searches + info->global_searches, 193u);
  EXPECT_LE(info->local_searches + info->global_searches, 193u + info->local_searches / 9 + 1);
  SessionOptions bad = tracking;
  bad.track_window = 0;
  EXPECT_EQ(sm.Open("m", bad).status().code(), StatusCode::kInvalidArgument);
  bad = tracking;
  bad.global_every = 0;
  EXPECT_EQ(sm.Open("m", bad).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(ParseSearchMode("nearby").status().code(), StatusCode::kInvalidArgument);
}

TEST(SessionTest, TheTraceKeepsTheLastAnswersAndListsShowEverySession) {
  Fixture f;
  SessionManager sm(*f.store, SessionLimits{});
  auto a = sm.Open("m", SessionOptions{});
  auto b = sm.Open("m", SessionOptions{});
  ASSERT_OK(a.status());
  ASSERT_OK(b.status());
  const std::vector<FrameAnswer> all = Stream(sm, a->id, f.pair.query, 10);
  const uint64_t n = f.pair.query.rows();
  ASSERT_GT(n, 2 * kSessionTraceLength);
  auto trace = sm.Trace(a->id, 0);
  ASSERT_OK(trace.status());
  ASSERT_EQ(trace->size(), kSessionTraceLength);  // the newest 512 answers
  for (size_t i = 0; i < trace->size(); ++i) {
    const FrameAnswer& r = all[all.size() - kSessionTraceLength + i];
    const FrameAnswer& t = (*trace)[i];
    EXPECT_EQ(t.seq, r.seq);
    EXPECT_EQ(t.centre, r.centre);
    EXPECT_EQ(t.frame, r.frame);
    EXPECT_EQ(t.status, r.status);
    EXPECT_EQ(t.accepted, r.accepted);
  }
  auto recent = sm.Trace(a->id, n - 10);
  ASSERT_OK(recent.status());
  ASSERT_EQ(recent->size(), 10u);
  EXPECT_EQ(recent->front().seq, n - 10);
  EXPECT_TRUE(sm.Trace(b->id, 0)->empty());
  EXPECT_EQ(sm.Trace("s-nope", 0).status().code(), StatusCode::kNotFound);
  const std::vector<SessionInfo> list = sm.List();
  ASSERT_EQ(list.size(), 2u);
  std::set<std::string> ids = {list[0].id, list[1].id};
  EXPECT_TRUE(ids.count(a->id) && ids.count(b->id));
  for (const auto& s : list) EXPECT_EQ(s.next_seq, s.id == a->id ? n : 0u);
}

TEST(SessionTest, RetriesAreIdempotentAndGapsAreRefused) {
  Fixture f;
  SessionManager sm(*f.store, SessionLimits{});
  auto s = sm.Open("m", SessionOptions{});
  ASSERT_OK(s.status());
  const auto q = f.pair.query.view();
  auto a = sm.Post(s->id, 0, q.Slice(0, 10));
  ASSERT_OK(a.status());
  auto b = sm.Post(s->id, 10, q.Slice(10, 10));
  ASSERT_OK(b.status());
  auto retry = sm.Post(s->id, 10, q.Slice(10, 10));  // the vehicle timed out and resends
  ASSERT_OK(retry.status());
  ASSERT_EQ(retry->size(), b->size());
  for (size_t i = 0; i < b->size(); ++i) EXPECT_EQ((*retry)[i].frame, (*b)[i].frame);
  EXPECT_EQ(sm.Get(s->id)->next_seq, 20u);  // not re-applied
  uint64_t expected = 0;
  auto gap = sm.Post(s->id, 25, q.Slice(25, 5), &expected);
  EXPECT_EQ(gap.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(expected, 20u);
  EXPECT_NE(gap.status().message().find("expected seq 20"), std::string::npos);
  EXPECT_EQ(sm.Post(s->id, 0, q.Slice(0, 10), &expected).status().code(), StatusCode::kFailedPrecondition);
  ASSERT_OK(sm.Post(s->id, 20, q.Slice(20, 5)).status());
}

TEST(SessionTest, BadInputAndUnknowns) {
  Fixture f;
  SessionManager sm(*f.store, SessionLimits{});
  EXPECT_EQ(sm.Open("nope", SessionOptions{}).status().code(), StatusCode::kNotFound);
  ASSERT_OK(f.store->CreateMap("empty", testing::SmallConfig(48), nullptr));
  EXPECT_EQ(sm.Open("empty", SessionOptions{}).status().code(), StatusCode::kFailedPrecondition);
  SessionOptions bad;
  bad.candidates = 0;
  EXPECT_EQ(sm.Open("m", bad).status().code(), StatusCode::kInvalidArgument);
  auto s = sm.Open("m", SessionOptions{});
  ASSERT_OK(s.status());
  index::Matrix wrong(3, 47);
  EXPECT_EQ(sm.Post(s->id, 0, wrong.view()).status().code(), StatusCode::kUnprocessable);
  index::Matrix nan = index::Matrix::FromView(f.pair.query.view().Slice(0, 4));
  nan.at(2, 5) = std::nanf("");
  auto r = sm.Post(s->id, 0, nan.view());
  EXPECT_EQ(r.status().code(), StatusCode::kUnprocessable);
  EXPECT_NE(r.status().message().find("frame 2"), std::string::npos);
  EXPECT_EQ(sm.Get(s->id)->next_seq, 0u);  // nothing applied
  EXPECT_EQ(sm.Post("s-unknown", 0, f.pair.query.view().Slice(0, 1)).status().code(), StatusCode::kNotFound);
  index::Matrix empty(0, 48);
  EXPECT_EQ(sm.Post(s->id, 0, empty.view()).status().code(), StatusCode::kUnprocessable);
  SessionLimits lim;
  lim.max_batch_frames = 5;
  SessionManager small(*f.store, lim);
  auto t = small.Open("m", SessionOptions{});
  EXPECT_EQ(small.Post(t->id, 0, f.pair.query.view().Slice(0, 6)).status().code(), StatusCode::kResourceExhausted);
}

TEST(SessionTest, IdleSessionsExpireAndTheCapIsEnforced) {
  Fixture f;
  double now = 1000;
  SessionLimits lim;
  lim.max_sessions = 2;
  lim.idle_ttl_s = 60;
  SessionManager sm(*f.store, lim, [&] { return now; });
  auto a = sm.Open("m", SessionOptions{});
  auto b = sm.Open("m", SessionOptions{});
  ASSERT_OK(a.status());
  ASSERT_OK(b.status());
  double retry = 0;
  auto c = sm.Open("m", SessionOptions{}, &retry);
  EXPECT_EQ(c.status().code(), StatusCode::kResourceExhausted);
  EXPECT_GT(retry, 0);
  now += 30;
  ASSERT_OK(sm.Post(a->id, 0, f.pair.query.view().Slice(0, 3)).status());  // a stays alive
  now += 40;                                                               // b idle 70 s > 60 s
  EXPECT_EQ(sm.Expire(), 1u);
  EXPECT_EQ(sm.evictions(), 1u);
  EXPECT_EQ(sm.Get(b->id).status().code(), StatusCode::kNotFound);
  ASSERT_OK(sm.Get(a->id).status());
  ASSERT_OK(sm.Open("m", SessionOptions{}).status());
  ASSERT_OK(sm.Close(a->id));
  EXPECT_EQ(sm.Close(a->id).code(), StatusCode::kNotFound);
}

TEST(SessionTest, SessionsKeepTheirGenerationAcrossACommit) {
  Fixture f;
  SessionManager sm(*f.store, SessionLimits{});
  auto s = sm.Open("m", SessionOptions{});
  ASSERT_OK(s.status());
  ASSERT_OK(sm.Post(s->id, 0, f.pair.query.view().Slice(0, 20)).status());
  ASSERT_OK(Upload(*f.store, "m", "second", f.pair.query, 300));  // generation 3
  ASSERT_OK(sm.Post(s->id, 20, f.pair.query.view().Slice(20, 20)).status());
  EXPECT_EQ(sm.Get(s->id)->generation, 2u);  // commit + positions; the session keeps it
  auto fresh = sm.Open("m", SessionOptions{});
  EXPECT_EQ(fresh->generation, 3u);
}

// A session that is not tracking searches with the index's auto budget,
// capped at kSessionSearchChecks; an explicit session or map budget wins.
TEST(SessionTest, TheUnlocalisedSearchBudgetIsTheIndexsAutoBudgetCapped) {
  const auto map_of = [](size_t rows) {
    MapSnapshot m;
    index::Matrix v(rows, 2);
    for (float& x : v.storage()) x = 1.0f;
    m.index = std::move(index::BuildIndex(std::move(v), index::IndexOptions{})).value();
    m.index_options.type = index::IndexType::kFlannKMeans;
    return m;
  };
  SessionOptions o;
  MapSnapshot big = map_of(2000000);  // auto budget 2,000
  ASSERT_EQ(index::ResolveChecks(big.index_options, big.rows()), 2000);
  EXPECT_EQ(SearchChecks(big, o), kSessionSearchChecks);
  MapSnapshot small = map_of(50000);  // auto budget 128
  EXPECT_EQ(SearchChecks(small, o), 128);
  o.search_checks = 3000;
  EXPECT_EQ(SearchChecks(big, o), 3000);
  o.search_checks = 0;
  big.index_options.checks = 5000;  // the map's own budget: 0 asks the index for it
  EXPECT_EQ(SearchChecks(big, o), 0);
}

// Reliability III: a session opened with the allowed lag 20 on a 20,000-row
// map costs about 40 MiB, so the 1,024-session cap let one vehicle key hold
// about 41 GiB. Each session's memory is now estimated at open and charged
// to the node's budget and to its key's.
TEST(SessionTest, SessionsAreChargedToTheNodeAndTheirKeysMemoryBudgets) {
  Fixture f;
  const auto snap = f.store->Snapshot("m");
  SessionOptions filter;
  filter.sequence = SequenceMethod::kFilter;
  filter.lag = 20;
  const uint64_t one = EstimateSessionBytes(*snap, filter, 1000);
  const uint64_t light = EstimateSessionBytes(*snap, SessionOptions{}, 1000);
  // The dense filter's state over the 1,497 rows dominates, and grows with the lag.
  EXPECT_GT(one, 1497u * 8 * 11 * 23);
  SessionOptions lag3 = filter;
  lag3.lag = 3;
  EXPECT_LT(EstimateSessionBytes(*snap, lag3, 1000), one);
  EXPECT_LT(light, one);

  SessionLimits lim;
  lim.memory_bytes_per_owner = 2 * one + one / 2;  // two fit, a third does not
  lim.memory_bytes = 3 * one + one / 2;            // three fit over all owners
  SessionManager sm(*f.store, lim);
  auto a = sm.Open("m", filter, nullptr, "vehicle");
  auto b = sm.Open("m", filter, nullptr, "vehicle");
  ASSERT_OK(a.status());
  ASSERT_OK(b.status());
  EXPECT_EQ(a->memory_bytes, one);
  auto c = sm.Open("m", filter, nullptr, "vehicle");
  ASSERT_EQ(c.status().code(), StatusCode::kFailedPrecondition) << c.status().ToString();
  EXPECT_NE(c.status().message().find("the vehicle key's sessions hold"), std::string::npos) << c.status().ToString();
  EXPECT_NE(c.status().message().find("--session-memory-per-key"), std::string::npos);
  // Another key has its own budget, up to the node's.
  ASSERT_OK(sm.Open("m", filter, nullptr, "admin").status());
  double retry = 0;
  auto d = sm.Open("m", filter, &retry, "admin");
  ASSERT_EQ(d.status().code(), StatusCode::kResourceExhausted) << d.status().ToString();
  EXPECT_NE(d.status().message().find("--session-memory"), std::string::npos);
  EXPECT_GT(retry, 0);
  // A closed session gives its bytes back.
  ASSERT_OK(sm.Close(a->id));
  ASSERT_OK(sm.Open("m", filter, nullptr, "vehicle").status());
  EXPECT_EQ(sm.Get(b->id)->memory_bytes, one);
}

}  // namespace
}  // namespace deltamap::api
