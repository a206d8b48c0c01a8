#include "deltamap/index/seqmatch.h"

#include <gtest/gtest.h>

#include <cmath>

#include "../../testing/test_util.h"
#include "deltamap/index/descriptors.h"
#include "deltamap/index/synthetic.h"

namespace deltamap::index {
namespace {

Matrix FromRows(const std::vector<std::vector<float>>& rows) {
  Matrix m(rows.size(), rows[0].size());
  for (size_t i = 0; i < rows.size(); ++i)
    for (size_t j = 0; j < rows[i].size(); ++j) m.at(i, j) = rows[i][j];
  return m;
}

// docs/algorithms.md, "Worked examples": rows = db, cols = query.
const Matrix kD = FromRows({{0.20f, 0.63f, 0.52f, 0.51f, 0.91f, 0.96f},
                            {0.80f, 0.20f, 0.77f, 0.97f, 0.91f, 0.50f},
                            {0.93f, 0.52f, 0.20f, 0.10f, 0.93f, 0.77f},
                            {0.65f, 0.71f, 0.51f, 0.20f, 0.84f, 0.82f},
                            {0.81f, 0.69f, 1.00f, 0.99f, 0.20f, 0.83f},
                            {0.84f, 0.69f, 0.57f, 0.86f, 0.76f, 0.20f}});

TEST(SeqMatchFullTest, PublishedExampleInteriorAndTruncatedEdges) {
  SeqMatchOptions o;
  o.length = 3;
  o.top_k = 6;
  auto r = SeqMatchFull(kD, o);
  ASSERT_OK(r.status());
  // Edge replication gives [0,0,2,3,4,4]; truncated diagonals remove the edge ties.
  std::vector<int64_t> got;
  for (const auto& m : r->matches) got.push_back(m.ref);
  EXPECT_EQ(got, (std::vector<int64_t>{0, 1, 2, 3, 4, 5}));
  // Query 3 is interior: refs 1..4 score as in the published aggregate
  // (.807, .570, .200, .753); edge refs 0 and 5 are truncated to 2 pairs
  // (.71 and .93) instead of replicated. Ranked best first:
  EXPECT_EQ(std::vector<int64_t>(r->ranked.begin() + 18, r->ranked.begin() + 24),
            (std::vector<int64_t>{3, 2, 0, 4, 1, 5}));
  EXPECT_NEAR(r->matches[3].score, 0.2f, 1e-6);
  // The single-frame outlier D[2,3] = 0.1 is the best single frame but loses the sequence.
  EXPECT_NEAR(r->matches[3].single_frame_score, 0.10f, 1e-6);
  EXPECT_NEAR(r->matches[1].score, 0.2f, 1e-6);
}

TEST(SeqMatchFullTest, ScoresAreMeansOverTruncatedDiagonals) {
  // Check every cell against a direct computation.
  SeqMatchOptions o;
  o.length = 4;  // li = 2, k in [-2, 1]
  o.top_k = 6;
  auto r = SeqMatchFull(kD, o);
  ASSERT_OK(r.status());
  for (int j = 0; j < 6; ++j) {
    double best = 1e9;
    int arg = -1;
    for (int i = 0; i < 6; ++i) {
      double s = 0;
      int n = 0;
      for (int k = -2; k <= 1; ++k) {
        if (i + k < 0 || i + k >= 6 || j + k < 0 || j + k >= 6) continue;
        s += kD.at(static_cast<size_t>(i + k), static_cast<size_t>(j + k));
        ++n;
      }
      if (s / n < best - 1e-9) {
        best = s / n;
        arg = i;
      }
    }
    EXPECT_EQ(r->matches[static_cast<size_t>(j)].ref, arg) << "query " << j;
    EXPECT_NEAR(r->matches[static_cast<size_t>(j)].score, best, 1e-6);
    EXPECT_GE(r->matches[static_cast<size_t>(j)].ratio, 0.0f);
    EXPECT_LE(r->matches[static_cast<size_t>(j)].ratio, 1.0f);
  }
}

// A causal diagonal is a centred one scored at its end, so both alignments
// must score the same diagonals. The trap: the first three reference frames
// look like every still query frame (distance 0), as a map's start and a
// stopped vehicle do. A causal diagonal ending at reference 2 covers only
// those three frames; before causal diagonals were held to the centred
// truncation, it scored 0 and beat the true diagonal (0.3) for every query
// frame of the stop.
TEST(SeqMatchFullTest, CausalScoresTheCentredDiagonalsAtTheirEnd) {
  const int64_t n_ref = 40, n_q = 30;
  Matrix d(n_ref, n_q, 0.9f);
  for (int64_t j = 0; j < n_q; ++j) d.at(static_cast<size_t>(j + 5), static_cast<size_t>(j)) = 0.3f;
  for (int64_t i = 0; i < 3; ++i)
    for (int64_t j = 12; j < 26; ++j) d.at(static_cast<size_t>(i), static_cast<size_t>(j)) = 0.0f;
  SeqMatchOptions o;
  o.length = 10;
  auto centred = SeqMatchFull(d, o);
  o.alignment = SeqAlignment::kCausal;
  auto causal = SeqMatchFull(d, o);
  ASSERT_OK(centred.status());
  ASSERT_OK(causal.status());
  const int64_t shift = o.length - o.length / 2 - 1;  // centre -> end
  int compared = 0;
  for (int64_t j = o.length - 1; j < n_q; ++j) {
    const SeqMatch& c = centred->matches[static_cast<size_t>(j - shift)];
    if (c.ref + shift >= n_ref) continue;  // its end lies past the map: no causal twin
    EXPECT_EQ(causal->matches[static_cast<size_t>(j)].ref, c.ref + shift) << "query " << j;
    EXPECT_FLOAT_EQ(causal->matches[static_cast<size_t>(j)].score, c.score) << "query " << j;
    ++compared;
  }
  EXPECT_EQ(compared, n_q - o.length + 1);
  for (int64_t j = 12; j < 26; ++j) EXPECT_EQ(causal->matches[static_cast<size_t>(j)].ref, j + 5) << "query " << j;
}

TEST(SeqMatchFullTest, DiagonalsNeverCrossSegments) {
  // Two reference traverses, rows [0,4) and [4,8). One diagonal runs through
  // rows 2,3 (distance .5) into rows 4,5 (distance 0) for queries 0..3.
  Matrix d(8, 4, 0.9f);
  d.at(2, 0) = d.at(3, 1) = 0.5f;
  d.at(4, 2) = d.at(5, 3) = 0.0f;
  SeqMatchOptions o;
  o.length = 4;  // query 2 sees columns 0..3
  const std::vector<int64_t> starts = {0, 4};
  auto joint = SeqMatchFull(d, o);
  auto split = SeqMatchFull(d, o, starts);
  ASSERT_OK(joint.status());
  ASSERT_OK(split.status());
  EXPECT_EQ(joint->matches[2].ref, 4);
  EXPECT_NEAR(joint->matches[2].score, 0.25f, 1e-6);  // mixes both traverses
  EXPECT_EQ(split->matches[2].ref, 4);
  EXPECT_NEAR(split->matches[2].score, 0.0f, 1e-6);  // only rows 4 and 5 count
}

struct Encoded {
  Matrix ref, qry;
  std::vector<int64_t> gt;  // per query row: reference row
};

Encoded MakeEncoded(double speed_min, double speed_max, uint64_t seed) {
  SyntheticOptions so;
  so.reference_frames = 1500;
  so.dim = 48;
  so.speed_min = speed_min;
  so.speed_max = speed_max;
  so.seed = seed;
  SyntheticPair p = MakeSyntheticPair(so);
  DescriptorOptions d;
  d.length = 8;
  auto r = ComputeDescriptors(p.reference, d);
  auto q = ComputeDescriptors(p.query, d);
  Encoded e;
  e.ref = std::move(r->vectors);
  e.qry = std::move(q->vectors);
  NormalizeRows(&e.ref);
  NormalizeRows(&e.qry);
  for (size_t j = 0; j < e.qry.rows(); ++j) e.gt.push_back(p.ground_truth[j + 4] - 4);
  return e;
}

double Accuracy(const SeqMatchResult& r, const std::vector<int64_t>& gt, int64_t radius) {
  size_t ok = 0;
  for (size_t j = 0; j < r.matches.size(); ++j)
    ok += r.matches[j].ref >= 0 && std::llabs(r.matches[j].ref - gt[j]) <= radius;
  return static_cast<double>(ok) / static_cast<double>(r.matches.size());
}

TEST(SeqMatchCandidatesTest, EqualsFullMatrixWheneverBestDiagonalIsVoted) {
  const Encoded e = MakeEncoded(0.8, 1.2, 3);
  auto idx = BuildIndex(e.ref, IndexOptions{});
  ASSERT_OK(idx.status());
  Neighbors nn;
  ASSERT_OK((*idx)->Search(e.qry, 5, &nn));
  Matrix dist;
  ASSERT_OK(CosineDistanceMatrix((*idx)->vectors(), e.qry, &dist));
  for (auto align : {SeqAlignment::kCentred, SeqAlignment::kCausal}) {
    SeqMatchOptions o;
    o.length = 10;
    o.alignment = align;
    auto full = SeqMatchFull(dist, o);
    auto cand = SeqMatchCandidates((*idx)->vectors(), e.qry, nn, o);
    ASSERT_OK(full.status());
    ASSERT_OK(cand.status());
    const int klo = align == SeqAlignment::kCentred ? -5 : -9, khi = align == SeqAlignment::kCentred ? 4 : 0;
    size_t voted = 0;
    for (size_t j = 0; j < e.qry.rows(); ++j) {
      const int64_t best = full->matches[j].ref;
      bool has_vote = false;
      for (int k = klo; k <= khi && !has_vote; ++k) {
        const int64_t jj = static_cast<int64_t>(j) + k;
        if (jj < 0 || jj >= static_cast<int64_t>(e.qry.rows())) continue;
        for (size_t r = 0; r < nn.k; ++r) has_vote |= nn.id(static_cast<size_t>(jj), r) - k == best;
      }
      if (!has_vote) continue;
      ++voted;
      EXPECT_EQ(cand->matches[j].ref, best) << "query " << j;
      EXPECT_NEAR(cand->matches[j].score, full->matches[j].score, 1e-5) << "query " << j;
    }
    EXPECT_GT(voted, e.qry.rows() * 9 / 10);  // the condition is the common case, not a corner
  }
}

TEST(CausalSeqMatcherTest, StreamEqualsBatchCausal) {
  const Encoded e = MakeEncoded(0.9, 1.1, 5);
  auto idx = BuildIndex(e.ref, IndexOptions{});
  ASSERT_OK(idx.status());
  Neighbors nn;
  ASSERT_OK((*idx)->Search(e.qry, 4, &nn));
  SeqMatchOptions o;
  o.length = 8;
  o.alignment = SeqAlignment::kCausal;
  auto batch = SeqMatchCandidates((*idx)->vectors(), e.qry, nn, o);
  ASSERT_OK(batch.status());
  CausalSeqMatcher stream((*idx)->vectors(), o);
  for (size_t j = 0; j < e.qry.rows(); ++j) {
    const SeqMatch m = stream.Push(e.qry.row(j), std::span<const int64_t>(&nn.ids[j * 4], 4),
                                   std::span<const float>(&nn.distances[j * 4], 4));
    ASSERT_EQ(m.ref, batch->matches[j].ref) << "frame " << j;
    ASSERT_FLOAT_EQ(m.score, batch->matches[j].score);
    ASSERT_LE(stream.history(), 8u);
  }
}

TEST(SeqMatchTest, SequenceBeatsSingleFrameOnSyntheticRoute) {
  const Encoded e = MakeEncoded(0.8, 1.2, 9);
  Matrix dist;
  ASSERT_OK(CosineDistanceMatrix(e.ref, e.qry, &dist));
  SeqMatchOptions single;
  single.length = 1;
  SeqMatchOptions seq;
  seq.length = 10;
  const double a1 = Accuracy(*SeqMatchFull(dist, single), e.gt, 2);
  const double a10 = Accuracy(*SeqMatchFull(dist, seq), e.gt, 2);
  EXPECT_GT(a10, a1 + 0.2) << "single " << a1 << " seq " << a10;
}

TEST(SeqMatchTest, VelocitySearchHelpsAtConstantSpeedMismatch) {
  const Encoded e = MakeEncoded(1.2, 1.2, 13);  // the query drives 20% faster throughout
  Matrix dist;
  ASSERT_OK(CosineDistanceMatrix(e.ref, e.qry, &dist));
  SeqMatchOptions straight;
  straight.length = 30;
  SeqMatchOptions vel = straight;
  vel.velocity_search = true;
  auto a = SeqMatchFull(dist, straight);
  auto b = SeqMatchFull(dist, vel);
  ASSERT_OK(a.status());
  ASSERT_OK(b.status());
  const double acc_a = Accuracy(*a, e.gt, 2), acc_b = Accuracy(*b, e.gt, 2);
  EXPECT_GE(acc_b, acc_a) << "straight " << acc_a << " velocity " << acc_b;
  size_t fast = 0;
  for (const auto& m : b->matches) fast += m.velocity > 1.05f;
  EXPECT_GT(fast, b->matches.size() / 2);  // most winning slopes are the true, faster ones
}

// An explicit slope list searches exactly those slopes: the range
// 0.8..1.2 step 0.1 written out gives the same answers, and V5's 1.25 is
// found when the query drives 1.25x faster.
TEST(SeqMatchTest, ExplicitVelocitiesAreTheSlopesSearched) {
  const Encoded e = MakeEncoded(1.25, 1.25, 13);
  Matrix dist;
  ASSERT_OK(CosineDistanceMatrix(e.ref, e.qry, &dist));
  SeqMatchOptions range;
  range.length = 20;
  range.alignment = SeqAlignment::kCausal;
  range.velocity_search = true;
  SeqMatchOptions listed = range;
  listed.velocity_search = false;
  listed.velocities = {1.2, 0.8, 1.0, 0.9, 1.1};  // unordered: sorted internally
  auto a = SeqMatchFull(dist, range);
  auto b = SeqMatchFull(dist, listed);
  ASSERT_OK(a.status());
  ASSERT_OK(b.status());
  for (size_t j = 0; j < a->matches.size(); ++j) {
    ASSERT_EQ(a->matches[j].ref, b->matches[j].ref) << j;
    ASSERT_EQ(a->matches[j].velocity, b->matches[j].velocity) << j;
  }
  SeqMatchOptions v5 = listed;
  v5.velocities = {0.8, 0.9, 1.0, 1.1, 1.25};
  auto c = SeqMatchFull(dist, v5);
  ASSERT_OK(c.status());
  size_t at_125 = 0;
  for (const auto& m : c->matches) at_125 += m.velocity == 1.25f;
  EXPECT_GT(at_125, c->matches.size() / 2);
  EXPECT_GE(Accuracy(*c, e.gt, 2), Accuracy(*b, e.gt, 2));
  v5.velocities = {0.0};
  EXPECT_FALSE(SeqMatchFull(dist, v5).ok());
}

TEST(SeqMatchTest, InvalidOptionsAreRejected) {
  SeqMatchOptions o;
  o.length = 0;
  EXPECT_FALSE(SeqMatchFull(kD, o).ok());
  o.length = 3;
  o.min_pairs = 4;
  EXPECT_FALSE(SeqMatchFull(kD, o).ok());
  o.min_pairs = 1;
  o.velocity_search = true;
  o.v_min = 1.1;
  EXPECT_FALSE(SeqMatchFull(kD, o).ok());
}

TEST(SeqMatchTest, MinPairsLeavesShortDiagonalsUnscored) {
  SeqMatchOptions o;
  o.length = 5;
  o.min_pairs = 5;
  auto r = SeqMatchFull(kD, o);
  ASSERT_OK(r.status());
  EXPECT_EQ(r->matches[0].ref, -1);  // query 0 can never have 5 pairs in a centred window
  EXPECT_GE(r->matches[2].ref, 0);
}

}  // namespace
}  // namespace deltamap::index
