// Sessions with the velocity-state filter: every frame answered at once and
// revised `lag` frames later, the same final answers whatever the batching
// and through the batch route, stops answered as stationary and never
// accepted, and the dense filter refused on maps too large for it.
#include <gtest/gtest.h>

#include <functional>
#include <limits>

#include <cmath>
#include <map>

#include "deltamap/api/matcher.h"
#include "deltamap/api/session.h"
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
    c.sequence = SequenceMethod::kFilter;
    EXPECT_TRUE(store->CreateMap("m", c, nullptr).ok());
    EXPECT_TRUE(Upload(*store, "m", "ref", pair.reference, 256).ok());
  }
};

// Every answer of a stream, and the final (latest) one per centre.
struct Streamed {
  std::vector<FrameAnswer> all;
  std::map<int64_t, FrameAnswer> final;
};

Streamed Stream(SessionManager& sm, const std::string& id, const index::Matrix& q, size_t batch) {
  Streamed s;
  for (size_t off = 0; off < q.rows(); off += batch) {
    auto r = sm.Post(id, off, q.view().Slice(off, std::min(batch, q.rows() - off)));
    EXPECT_TRUE(r.ok()) << r.status().ToString();
    if (!r.ok()) break;
    for (const FrameAnswer& f : *r) {
      s.all.push_back(f);
      if (f.centre >= 0) s.final[f.centre] = f;
    }
  }
  return s;
}

TEST(SessionFilterTest, AnswersAtOnceRevisesLagFramesLaterAndBatchingChangesNothing) {
  Fixture f;
  SessionManager sm(*f.store, SessionLimits{});
  std::vector<Streamed> runs;
  for (size_t batch : {1, 7, 10}) {
    auto s = sm.Open("m", SessionOptions{});  // the map's default: filter
    ASSERT_OK(s.status());
    runs.push_back(Stream(sm, s->id, f.pair.query, batch));
  }
  const Streamed& a = runs[0];
  // One answer per posted frame, plus one revision per frame once `lag` (3)
  // frames followed it; a revision names the centre 3 frames back.
  size_t now = 0, revised = 0;
  for (const FrameAnswer& r : a.all) {
    if (r.status == FrameStatus::kWarmingUp) continue;
    EXPECT_EQ(r.method, SequenceMethod::kFilter);
    EXPECT_GE(r.confidence, 0.0f);
    EXPECT_LE(r.confidence, 1.0f);
    if (r.revised) {
      ++revised;
      EXPECT_EQ(r.centre, static_cast<int64_t>(r.seq) - 3 - 3) << "L = 8: the delta lags 3, the filter 3 more";
    } else {
      ++now;
      EXPECT_EQ(r.centre, static_cast<int64_t>(r.seq) - 3);
    }
  }
  EXPECT_EQ(now, f.pair.query.rows() - 7);
  EXPECT_EQ(revised, now - 3);
  for (size_t r = 1; r < runs.size(); ++r) {
    ASSERT_EQ(runs[r].final.size(), a.final.size());
    for (const auto& [c, x] : a.final) {
      const FrameAnswer& y = runs[r].final.at(c);
      ASSERT_EQ(y.frame, x.frame) << "centre " << c;
      ASSERT_EQ(y.confidence, x.confidence) << "centre " << c;
    }
  }
  // The batch route with sequence=filter gives the same final answers.
  MatchParams p;
  p.sequence = SequenceMethod::kFilter;
  auto batch = MatchQuery(*f.store->Snapshot("m"), f.pair.query.view(), p);
  ASSERT_OK(batch.status());
  for (const auto& [c, x] : a.final) {
    const FrameAnswer& b = (*batch)[static_cast<size_t>(c)];
    ASSERT_EQ(b.frame, x.frame) << "centre " << c;
    ASSERT_EQ(b.confidence, x.confidence) << "centre " << c;
  }
  // And localises at least as well as the session's SeqMatch on this route
  // (speed varying in [0.8, 1.2]).
  SessionOptions sq;
  sq.sequence = SequenceMethod::kSeqMatch;
  auto s2 = sm.Open("m", sq);
  ASSERT_OK(s2.status());
  const Streamed seq = Stream(sm, s2->id, f.pair.query, 10);
  size_t ok_filter = 0, ok_seq = 0, n = 0;
  for (const auto& [c, x] : a.final) {
    const int64_t truth = f.pair.ground_truth[static_cast<size_t>(c)];
    ++n;
    ok_filter += x.has_match && std::llabs(x.frame - truth) <= 2;
    const auto it = seq.final.find(c);
    ok_seq += it != seq.final.end() && it->second.has_match && std::llabs(it->second.frame - truth) <= 2;
  }
  EXPECT_GE(ok_filter, ok_seq) << ok_filter << " vs " << ok_seq << " of " << n;
  EXPECT_GT(static_cast<double>(ok_filter) / n, 0.8);
}

// A vehicle that stops: one frame repeated 40 times in the middle of the
// route. Its deltas are zero, the filter has no emission: those frames are
// "stationary" and never accepted.
TEST(SessionFilterTest, AStopIsStationaryAndNeverAccepted) {
  Fixture f;
  const size_t stop_at = 700, stop_len = 40;
  index::Matrix q(f.pair.query.rows() + stop_len, f.pair.query.dim());
  for (size_t j = 0, src = 0; j < q.rows(); ++j) {
    std::copy(f.pair.query.row(src), f.pair.query.row(src) + q.dim(), q.row(j));
    if (j < stop_at || j >= stop_at + stop_len) ++src;
  }
  SessionManager sm(*f.store, SessionLimits{});
  SessionOptions o;
  o.min_confidence = 0.0f;  // everything informative would be accepted
  auto s = sm.Open("m", o);
  ASSERT_OK(s.status());
  const Streamed st = Stream(sm, s->id, q, 10);
  size_t stationary = 0;
  for (const FrameAnswer& r : st.all) {
    if (r.status == FrameStatus::kWarmingUp) continue;
    // Stream frames stop_at .. stop_at + stop_len show one frame; an L = 8
    // delta (frames c-4 .. c+3) is exactly zero for these centres:
    const bool inside =
        r.centre >= static_cast<int64_t>(stop_at + 4) && r.centre <= static_cast<int64_t>(stop_at + stop_len - 3);
    if (inside) {
      EXPECT_EQ(r.status, FrameStatus::kStationary) << "centre " << r.centre;
      EXPECT_FALSE(r.accepted) << "centre " << r.centre;
      stationary += !r.revised;
    } else if (r.status == FrameStatus::kMatched) {
      EXPECT_TRUE(r.accepted);  // min_confidence 0
    }
  }
  EXPECT_EQ(stationary, stop_len - 6);
}

// A map with more rows than dense_filter_max_rows runs the sparse filter:
// no revisions, and it agrees with the dense filter (lag 0) on this route.
TEST(SessionFilterTest, LargeMapsRunTheSparseFilterAndAgreeWithTheDenseOne) {
  Fixture f;
  SessionManager sm(*f.store, SessionLimits{});
  SessionOptions dense;
  dense.lag = 0;
  SessionOptions sparse = dense;
  sparse.dense_filter_max_rows = 100;  // the 1,493-row map counts as large
  EXPECT_TRUE(FrameStream(f.store->Snapshot("m"), sparse).sparse_filter());
  EXPECT_FALSE(FrameStream(f.store->Snapshot("m"), dense).sparse_filter());
  auto a = sm.Open("m", dense), b = sm.Open("m", sparse);
  ASSERT_OK(a.status());
  ASSERT_OK(b.status());
  const Streamed d = Stream(sm, a->id, f.pair.query, 10), s = Stream(sm, b->id, f.pair.query, 10);
  size_t agree = 0, ok = 0, n = 0;
  for (const auto& [c, x] : s.final) {
    EXPECT_FALSE(x.revised);
    EXPECT_EQ(x.method, SequenceMethod::kFilter);
    ++n;
    agree += std::llabs(x.frame - d.final.at(c).frame) <= 1;
    ok += x.has_match && std::llabs(x.frame - f.pair.ground_truth[static_cast<size_t>(c)]) <= 2;
  }
  EXPECT_GE(agree, n * 95 / 100) << agree << " of " << n;
  EXPECT_GT(static_cast<double>(ok) / n, 0.8);
  // Both answer through the batch route the same way.
  MatchParams p;
  p.sequence = SequenceMethod::kFilter;
  p.lag = 0;
  auto batch = MatchQuery(*f.store->Snapshot("m"), f.pair.query.view(), p);
  ASSERT_OK(batch.status());
  for (const auto& [c, x] : d.final) ASSERT_EQ((*batch)[static_cast<size_t>(c)].frame, x.frame) << c;
}

// Session SeqMatch with velocity search: the same answers as the batch
// route with the same slopes (causal), and bad slopes refused at open.
TEST(SessionFilterTest, SeqMatchVelocitiesStreamAsTheBatchRouteMatches) {
  Fixture f;
  SessionManager sm(*f.store, SessionLimits{});
  SessionOptions o;
  o.sequence = SequenceMethod::kSeqMatch;
  o.seqmatch_length = 20;
  o.velocities = {0.8, 0.9, 1.0, 1.1, 1.25};
  auto s = sm.Open("m", o);
  ASSERT_OK(s.status());
  const Streamed st = Stream(sm, s->id, f.pair.query, 10);
  MatchParams p;
  p.sequence = SequenceMethod::kSeqMatch;
  p.causal = true;
  p.seqmatch_length = 20;
  p.velocities = o.velocities;
  auto batch = MatchQuery(*f.store->Snapshot("m"), f.pair.query.view(), p);
  ASSERT_OK(batch.status());
  size_t same = 0, n = 0, sped = 0;
  for (const auto& [c, x] : st.final) {
    ++n;
    same += (*batch)[static_cast<size_t>(c)].frame == x.frame;
    sped += x.velocity != 1.0f;
  }
  EXPECT_GE(same, n * 99 / 100) << same << " of " << n;  // streamed vs batch deltas differ in the last bits
  EXPECT_GT(sped, n / 10) << "the synthetic route varies its speed in [0.8, 1.2]";
  o.velocities = {1.0, -1.0};
  EXPECT_EQ(sm.Open("m", o).status().code(), StatusCode::kInvalidArgument);
  o.velocities.assign(17, 1.0);
  EXPECT_EQ(sm.Open("m", o).status().code(), StatusCode::kInvalidArgument);
}

// The batch path's method: the map's (the filter here) unless SeqMatch's
// own fields are set; the filter with one of them is refused, not ignored;
// the filter checks the frames as a session does.
TEST(SessionFilterTest, BatchMatchesRunTheMapsMethodUnlessSeqMatchFieldsAskOtherwise) {
  Fixture f;
  const auto snap = f.store->Snapshot("m");
  ASSERT_EQ(snap->config.sequence, SequenceMethod::kFilter);
  MatchParams p;
  EXPECT_EQ(ResolveMatchMethod(*snap, p).value(), SequenceMethod::kFilter);
  auto plain = MatchQuery(*snap, f.pair.query.view().Slice(0, 200), p);
  ASSERT_OK(plain.status());
  EXPECT_EQ((*plain)[100].method, SequenceMethod::kFilter);
  for (auto set : std::vector<std::function<void(MatchParams*)>>{[](MatchParams* m) { m->seqmatch_length = 1; },
                                                                 [](MatchParams* m) { m->causal = true; },
                                                                 [](MatchParams* m) {
                                                                   m->velocities = {1.0, 1.1};
                                                                 },
                                                                 [](MatchParams* m) { m->ranked = true; }}) {
    MatchParams q;
    set(&q);
    EXPECT_EQ(ResolveMatchMethod(*snap, q).value(), SequenceMethod::kSeqMatch);
    q.sequence = SequenceMethod::kFilter;
    EXPECT_EQ(MatchQuery(*snap, f.pair.query.view(), q).status().code(), StatusCode::kInvalidArgument);
  }
  index::Matrix bad = index::Matrix::FromView(f.pair.query.view().Slice(0, 50));
  bad.at(17, 3) = std::numeric_limits<float>::quiet_NaN();
  const Status s = MatchQuery(*snap, bad.view(), p).status();
  EXPECT_EQ(s.code(), StatusCode::kUnprocessable);
  EXPECT_NE(s.message().find("frame 17"), std::string::npos) << s.message();
}

TEST(SessionFilterTest, BadFilterOptionsAreRefusedAtOpen) {
  Fixture f;
  SessionManager sm(*f.store, SessionLimits{});
  SessionOptions o;
  o.min_confidence = 1.5f;
  EXPECT_EQ(sm.Open("m", o).status().code(), StatusCode::kInvalidArgument);
  o = SessionOptions{};
  o.lag = 21;
  EXPECT_EQ(sm.Open("m", o).status().code(), StatusCode::kInvalidArgument);
  o.lag = 0;
  EXPECT_OK(sm.Open("m", o).status());
}

}  // namespace
}  // namespace deltamap::api
