#include "deltamap/index/eval.h"

#include <gtest/gtest.h>

#include <limits>

#include <cmath>

namespace deltamap::index {
namespace {

// docs/algorithms.md, "Worked examples": errors [0,0,3,0,0,4], distances [.10,.20,.25,.30,.50,.60], r = 1.
std::vector<MatchRecord> Example() {
  const int64_t err[] = {0, 0, 3, 0, 0, 4};
  const double dist[] = {.10, .20, .25, .30, .50, .60};
  std::vector<MatchRecord> recs;
  for (int64_t j = 0; j < 6; ++j) {
    MatchRecord r;
    r.query = j;
    r.ref = j + err[j];
    r.distance = dist[j];
    recs.push_back(r);
  }
  return recs;
}

TEST(EvalTest, PublishedExample) {
  const auto recs = Example();
  const GroundTruth gt = GroundTruth::Identity();
  EXPECT_NEAR(TopOneAccuracy(recs, gt, 1), 4.0 / 6.0, 1e-12);
  EXPECT_NEAR(RecallAt100Precision(recs, gt, 1), 0.5, 1e-12);
  const auto curve = PrCurve(recs, gt, 1);
  const double want[6][3] = {{.10, 1, .25},   {.20, 1, .5}, {.25, 2.0 / 3, .5},
                             {.30, .75, .75}, {.50, .8, 1}, {.60, 2.0 / 3, 1}};
  ASSERT_EQ(curve.size(), 6u);
  for (size_t i = 0; i < 6; ++i) {
    EXPECT_NEAR(curve[i].threshold, want[i][0], 1e-12);
    EXPECT_NEAR(curve[i].precision, want[i][1], 1e-12) << i;
    EXPECT_NEAR(curve[i].recall, want[i][2], 1e-12) << i;
  }
  // Step-wise area: .25*1 + .25*1 + 0 + .25*.75 + .25*.8
  EXPECT_NEAR(PrArea(curve), 0.25 + 0.25 + 0.1875 + 0.2, 1e-12);
  EXPECT_NEAR(TopOneAccuracy(recs, gt, 3), 5.0 / 6.0, 1e-12);
}

TEST(EvalTest, TiesArePessimisticForRecallAt100Precision) {
  auto recs = Example();
  recs[2].distance = 0.10;  // the wrong match ties the best correct one
  EXPECT_NEAR(RecallAt100Precision(recs, GroundTruth::Identity(), 1), 0.0, 1e-12);
}

TEST(EvalTest, UnmatchedQueriesCountAsWrong) {
  auto recs = Example();
  recs[0].ref = -1;
  recs[0].distance = std::numeric_limits<double>::infinity();
  EXPECT_NEAR(TopOneAccuracy(recs, GroundTruth::Identity(), 1), 3.0 / 6.0, 1e-12);
}

TEST(EvalTest, RecallAtKUsesRankedLists) {
  std::vector<MatchRecord> recs(2);
  recs[0].query = 10;
  recs[0].ref = 30;
  recs[0].ranked = {30, 20, 10};
  recs[1].query = 5;
  recs[1].ref = 50;
  recs[1].ranked = {50, 60, 70};
  const GroundTruth gt = GroundTruth::Identity();
  EXPECT_NEAR(RecallAtK(recs, gt, 0, 1), 0.0, 1e-12);
  EXPECT_NEAR(RecallAtK(recs, gt, 0, 3), 0.5, 1e-12);
  EXPECT_NEAR(RecallAtK(recs, gt, 10, 2), 0.5, 1e-12);
}

TEST(EvalTest, PositionsGiveMetricRadius) {
  // Reference frames 10 m apart on a line; the query is offset by 3 m.
  std::vector<double> ref, qry;
  for (int i = 0; i < 5; ++i) {
    ref.insert(ref.end(), {10.0 * i, 0.0});
    qry.insert(qry.end(), {10.0 * i + 3.0, 4.0});  // 5 m from its own reference frame
  }
  auto gt = GroundTruth::Positions(ref, qry);
  ASSERT_TRUE(gt.ok());
  EXPECT_NEAR(gt->Error(2, 2), 5.0, 1e-12);
  EXPECT_NEAR(gt->Error(2, 3), std::hypot(7.0, 4.0), 1e-12);
  std::vector<MatchRecord> recs(2);
  recs[0].query = 1;
  recs[0].ref = 1;
  recs[0].distance = .1;
  recs[1].query = 2;
  recs[1].ref = 3;
  recs[1].distance = .2;
  EXPECT_NEAR(TopOneAccuracy(recs, *gt, 5.0), 0.5, 1e-12);
  EXPECT_NEAR(TopOneAccuracy(recs, *gt, 8.1), 1.0, 1e-12);
  EXPECT_FALSE(GroundTruth::Positions({1, 2, 3}, {1, 2}).ok());
}

// Query frames 0..19; jumps at 5 and 14. Correct: 0-4, 8-14: recovered 3
// frames after the first jump (8-13 in its block), and only frame 14 after
// the second (never 5 in a row: counts as the 6 frames to the end).
MatchRecord Rec(int64_t query, int64_t ref) {
  MatchRecord r;
  r.query = query;
  r.ref = ref;
  r.distance = 0.1;
  return r;
}

TEST(EvalTest, RecoveryCountsFramesUntilFiveCorrectInARow) {
  std::vector<MatchRecord> recs;
  for (int64_t q = 0; q < 20; ++q) {
    const bool ok = q < 5 || (q >= 8 && q < 15);
    recs.push_back(Rec(q, ok ? q : q + 50));
  }
  const auto rec = RecoveryAfterJumps(recs, GroundTruth::Identity(), 1, {5, 14});
  ASSERT_EQ(rec.size(), 2u);
  EXPECT_EQ(rec[0], 3);
  EXPECT_EQ(rec[1], 6);
}

TEST(EvalTest, StoppedFramesAreSafeWhenCorrectOrNotAccepted) {
  std::vector<MatchRecord> recs = {Rec(0, 0), Rec(1, 9), Rec(2, 9), Rec(3, 3)};
  recs[2].accepted = false;  // wrong but not accepted: safe
  EXPECT_DOUBLE_EQ(StoppedFramesSafe(recs, GroundTruth::Identity(), 1, {0, 1, 2, 3}), 0.75);  // frame 1 is not
  EXPECT_DOUBLE_EQ(StoppedFramesSafe(recs, GroundTruth::Identity(), 1, {7}), 1.0);  // no answer = not accepted
  EXPECT_DOUBLE_EQ(StoppedFramesSafe(recs, GroundTruth::Identity(), 1, {}), 1.0);
}

// Six answers by confidence (distance = 1 - confidence): the two most
// confident are right, the third wrong, the next two right, the last (never
// acceptable: infinite distance) right. Precision 1 keeps only the first
// two; precision 0.8 reaches down to the fifth.
TEST(EvalTest, CalibrateFindsTheLargestSetAtThePrecision) {
  std::vector<MatchRecord> recs;
  const double dist[] = {0.01, 0.02, 0.03, 0.04, 0.05, std::numeric_limits<double>::infinity()};
  const bool ok[] = {true, true, false, true, true, true};
  for (int64_t q = 0; q < 6; ++q) {
    MatchRecord r = Rec(q, ok[q] ? q : q + 40);
    r.distance = dist[q];
    recs.push_back(r);
  }
  const Calibration all = Calibrate(recs, GroundTruth::Identity(), 1, 1.0);
  ASSERT_TRUE(all.reached);
  EXPECT_DOUBLE_EQ(all.threshold, 0.02);
  EXPECT_EQ(all.accepted, 2u);
  EXPECT_DOUBLE_EQ(all.recall, 2.0 / 5.0);  // of 5 correct answers, the stationary one included
  const Calibration most = Calibrate(recs, GroundTruth::Identity(), 1, 0.8);
  EXPECT_DOUBLE_EQ(most.threshold, 0.05);
  EXPECT_EQ(most.accepted, 5u);
  EXPECT_DOUBLE_EQ(most.precision, 0.8);
  recs[0].ref = 99;  // the most confident answer wrong: precision 1 is out of reach
  EXPECT_FALSE(Calibrate(recs, GroundTruth::Identity(), 1, 1.0).reached);
}

}  // namespace
}  // namespace deltamap::index
