// Stress streams: each generator's ground truth is what it says it is.
#include "deltamap/index/stress.h"

#include <gtest/gtest.h>

#include <cmath>

#include "../../testing/test_util.h"

namespace deltamap::index {
namespace {

StressStream Make(size_t n, StressOptions o) {
  auto s = MakeStressStream(n, o);
  EXPECT_TRUE(s.ok()) << s.status().ToString();
  return s.ok() ? std::move(s).value() : StressStream{};
}

TEST(StressTest, ConstantRatioDropsOrRepeatsFrames) {
  StressOptions o;
  o.kind = StressKind::kConstant;
  o.ratio = 1.25;
  const StressStream s = Make(1000, o);
  ASSERT_EQ(s.rows.size(), 800u);  // t * 1.25 < 1000
  for (size_t t = 0; t < s.rows.size(); ++t) ASSERT_EQ(s.rows[t], std::llround(t * 1.25));
  o.ratio = 0.8;
  const StressStream slow = Make(100, o);
  EXPECT_EQ(slow.rows.size(), 125u);
  EXPECT_EQ(slow.rows.back(), 99);
}

TEST(StressTest, PiecewiseSegmentsHaveRatiosInRangeAndPositionsStayContinuous) {
  StressOptions o;  // piecewise, U(0.75, 1.33), 150-300
  const StressStream s = Make(3576, o);
  ASSERT_GT(s.rows.size(), 2000u);
  EXPECT_EQ(s.rows.front(), 0);
  double seen_min = 10, seen_max = 0;
  for (size_t t = 1; t < s.rows.size(); ++t) {
    const int64_t step = s.rows[t] - s.rows[t - 1];
    ASSERT_GE(step, 0) << t;  // never backwards
    ASSERT_LE(step, 2) << t;  // never a jump
  }
  // The ratio over each 100-frame window lies in the range (up to rounding).
  for (size_t t = 0; t + 100 < s.rows.size(); t += 100) {
    const double r = (s.rows[t + 100] - s.rows[t]) / 100.0;
    seen_min = std::min(seen_min, r), seen_max = std::max(seen_max, r);
    ASSERT_GE(r, 0.74);
    ASSERT_LE(r, 1.34);
  }
  EXPECT_LT(seen_min, 0.95);  // the speed really changes
  EXPECT_GT(seen_max, 1.1);
  EXPECT_GE(s.rows.back(), 3570);  // covers the traverse
  // Same seed, same stream; another seed, another stream.
  EXPECT_EQ(Make(3576, o).rows, s.rows);
  o.seed = 2;
  EXPECT_NE(Make(3576, o).rows, s.rows);
}

TEST(StressTest, KidnapBlocksAreContiguousAndJumpsAreWhereTheyStart) {
  StressOptions o;
  o.kind = StressKind::kKidnap;
  o.seed = 4;
  const StressStream s = Make(3000, o);
  EXPECT_EQ(s.rows.size(), 3000u);
  ASSERT_GE(s.jumps.size(), 10u);
  size_t j = 0;
  for (size_t t = 1; t < s.rows.size(); ++t) {
    const bool jump = j < s.jumps.size() && s.jumps[j] == static_cast<int64_t>(t);
    if (jump) {
      ++j;
    } else {
      ASSERT_EQ(s.rows[t], s.rows[t - 1] + 1) << t;
    }
  }
  EXPECT_EQ(j, s.jumps.size());
  for (size_t b = 1; b < s.jumps.size(); ++b) {
    const int64_t len = s.jumps[b] - s.jumps[b - 1];
    EXPECT_GE(len, 60);
    EXPECT_LE(len, 250);
  }
}

TEST(StressTest, StopsRepeatOneFrameAndMarkIt) {
  StressOptions o;
  o.kind = StressKind::kStops;
  o.stops_per_1000 = 5;
  const StressStream s = Make(2000, o);
  ASSERT_EQ(s.stopped.size(), s.rows.size());
  size_t stopped = 0, runs = 0;
  for (size_t t = 0; t < s.rows.size(); ++t) {
    if (!s.stopped[t]) continue;
    ++stopped;
    ASSERT_GT(t, 0u);
    ASSERT_EQ(s.rows[t], s.rows[t - 1]) << t;  // the same place as the frame before
    if (!s.stopped[t - 1]) ++runs;
  }
  EXPECT_EQ(s.rows.size(), 2000u + stopped);  // every source frame once, plus the stops
  EXPECT_GE(runs, 8u);
  EXPECT_LE(runs, 10u);
  EXPECT_GE(stopped, runs * 20);
  EXPECT_LE(stopped, runs * 100);
}

TEST(StressTest, BadOptionsAndShortSourcesAreErrors) {
  StressOptions o;
  o.ratio_min = 1.5;  // > max
  EXPECT_EQ(MakeStressStream(100, o).status().code(), StatusCode::kInvalidArgument);
  o = StressOptions{};
  o.kind = StressKind::kKidnap;
  EXPECT_EQ(MakeStressStream(30, o).status().code(), StatusCode::kUnprocessable);
  EXPECT_EQ(MakeStressStream(1, StressOptions{}).status().code(), StatusCode::kUnprocessable);
  EXPECT_FALSE(ParseStressKind("fast").ok());
  EXPECT_EQ(*ParseStressKind("stops"), StressKind::kStops);
}

}  // namespace
}  // namespace deltamap::index
