// The sequence stages alone (api/src/sequence_stage.h), each against a case
// small enough to compute by hand: a map of 12 unit vectors in the plane,
// row i at angle 15 i degrees, one traverse, an exact index.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "candidate_search.h"
#include "deltamap/api/frame_stream.h"
#include "deltamap/api/wire.h"
#include "sequence_stage.h"
#include "store_test_util.h"

namespace deltamap::api {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr size_t kRows = 12;

std::vector<float> At(double degrees) {
  return {static_cast<float>(std::cos(degrees * kDeg)), static_cast<float>(std::sin(degrees * kDeg))};
}

// Row i at 15 i degrees; frames == rows (first_centre 0), delta norm 1.
MapSnapshot PlaneMap() {
  MapSnapshot m;
  m.name = "plane";
  m.config.dim = 2;
  m.stored_dim = 2;
  index::Matrix v(kRows, 2);
  for (size_t i = 0; i < kRows; ++i) {
    const std::vector<float> p = At(15.0 * static_cast<double>(i));
    std::copy(p.begin(), p.end(), v.row(i));
  }
  index::IndexOptions io;
  io.type = index::IndexType::kExact;
  m.index = std::move(index::BuildIndex(std::move(v), io)).value();
  TraverseInfo t;
  t.name = "ref";
  t.frames = t.rows = kRows;
  m.traverses = {t};
  m.segment_starts = {0};
  m.positions = {{}};
  m.delta_norm = 1.0;
  return m;
}

struct StageRun {
  MapSnapshot map = PlaneMap();
  StageOptions o;
  explicit StageRun(SequenceMethod method, SessionOptions s = {}) {
    s.sequence = method;
    o = ResolveStageOptions(map, s);
  }
  std::vector<FrameAnswer> Step(const std::vector<float>& q, uint64_t seq, float norm = 1.0f) {
    if (!stage) {
      stage = MakeSequenceStage(map, o);
      search = std::make_unique<CandidateSearch>(map, o.session);
    }
    StageFrame f;
    f.query = q.data();
    f.norm = norm;
    f.seq = seq;
    f.centre = static_cast<int64_t>(seq);
    std::vector<FrameAnswer> out;
    stage->Step(f, *search, &out);
    return out;
  }
  std::unique_ptr<SequenceStage> stage;
  std::unique_ptr<CandidateSearch> search;
};

TEST(StageTest, TheMethodsDefaultsResolve) {
  const MapSnapshot m = PlaneMap();
  SessionOptions s;
  s.sequence = SequenceMethod::kRaw;
  EXPECT_EQ(ResolveStageOptions(m, s).min_confidence, 0.5f);
  s.sequence = SequenceMethod::kFilter;
  EXPECT_EQ(ResolveStageOptions(m, s).min_confidence, 0.9f);
  s.min_confidence = 0.25f;
  EXPECT_EQ(ResolveStageOptions(m, s).min_confidence, 0.25f);
  s.sequence.reset();
  EXPECT_EQ(ResolveStageOptions(m, s).method, m.config.sequence);
}

// The query at 47 degrees: nearest row 3 (45), 2 degrees off. The top 10
// by distance are rows 3, 4, 2, 5, 1, 6, 0, 7, 8, 9; the first more than
// ratio_window / 2 = 5 rows from 3 is row 9 (135 degrees, 88 away).
TEST(StageTest, RawAnswersTheBestCandidateWithItsDistinctiveness) {
  StageRun r(SequenceMethod::kRaw);
  const auto out = r.Step(At(47.0), 5);
  ASSERT_EQ(out.size(), 1u);
  const FrameAnswer& a = out[0];
  const double d3 = 1.0 - std::cos(2.0 * kDeg), d9 = 1.0 - std::cos(88.0 * kDeg);
  EXPECT_EQ(a.method, SequenceMethod::kRaw);
  EXPECT_EQ(a.status, FrameStatus::kMatched);
  EXPECT_TRUE(a.has_match);
  EXPECT_EQ(a.frame, 3);
  EXPECT_EQ(a.traverse_name, "ref");
  EXPECT_NEAR(a.score, d3, 1e-6);
  EXPECT_NEAR(a.single_frame_score, d3, 1e-6);
  EXPECT_NEAR(a.ratio, d3 / d9, 1e-5);
  EXPECT_NEAR(a.confidence, 1.0 - d3 / d9, 1e-5);
  EXPECT_TRUE(a.accepted);
  EXPECT_EQ(a.velocity, 1.0f);
  EXPECT_EQ(a.current_frame_estimate, 3) << "centre == seq: no frames ahead";
}

// The query at 82.5 degrees ties rows 5 and 6 (7.5 away; the index takes
// the smaller id). With all 12 candidates the first more than 5 rows from
// row 5 is row 11 (165 degrees, 82.5 away): ratio (1 - cos 7.5) / (1 -
// cos 82.5), about 0.0098. A session whose max_ratio is below that answers
// no_match and accepts nothing.
TEST(StageTest, RawRefusesAMatchLessDistinctThanMaxRatio) {
  SessionOptions s;
  s.candidates = 12;
  const double ratio = (1.0 - std::cos(7.5 * kDeg)) / (1.0 - std::cos(82.5 * kDeg));
  const auto kept = StageRun(SequenceMethod::kRaw, s).Step(At(82.5), 0);
  ASSERT_EQ(kept.size(), 1u);
  EXPECT_EQ(kept[0].frame, 5);
  EXPECT_NEAR(kept[0].ratio, ratio, 1e-5);
  EXPECT_EQ(kept[0].status, FrameStatus::kMatched);
  s.max_ratio = 0.005f;
  const auto refused = StageRun(SequenceMethod::kRaw, s).Step(At(82.5), 0);
  ASSERT_EQ(refused.size(), 1u);
  EXPECT_EQ(refused[0].status, FrameStatus::kNoMatch);
  EXPECT_FALSE(refused[0].accepted);
  EXPECT_EQ(refused[0].frame, 5) << "the match is still named";
}

// SeqMatch of length 3 on the queries at rows 2, 3, 4 exactly: at the third
// frame the causal window ends at row 4 with every distance 0.
TEST(StageTest, SeqMatchFollowsTheDiagonal) {
  SessionOptions s;
  s.seqmatch_length = 3;
  StageRun r(SequenceMethod::kSeqMatch, s);
  std::vector<FrameAnswer> out;
  for (int i = 0; i < 3; ++i) out = r.Step(At(15.0 * (2 + i)), static_cast<uint64_t>(i));
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].method, SequenceMethod::kSeqMatch);
  EXPECT_TRUE(out[0].has_match);
  EXPECT_EQ(out[0].frame, 4);
  EXPECT_NEAR(out[0].score, 0.0, 1e-6);
  EXPECT_NEAR(out[0].single_frame_score, 0.0, 1e-6);
  EXPECT_EQ(out[0].status, FrameStatus::kMatched);
}

// The filter's first step is the emission alone: p_i proportional to
// exp(-lambda (d_i - d_min) / sd(d)), d_i = 1 - cos(angle to row i), and
// the confidence is p's mass within +-5 rows of its peak. The dense and
// the sparse filter (seeded with every row, as its first search does on a
// map this small) both give it.
double FirstStepConfidence(double query_deg, int64_t* peak) {
  std::vector<double> d(kRows);
  for (size_t i = 0; i < kRows; ++i) d[i] = 1.0 - std::cos((query_deg - 15.0 * static_cast<double>(i)) * kDeg);
  double mean = 0, sq = 0;
  for (double x : d) mean += x / kRows;
  for (double x : d) sq += (x - mean) * (x - mean) / kRows;
  const double sd = std::sqrt(sq), dmin = *std::min_element(d.begin(), d.end());
  std::vector<double> p(kRows);
  double total = 0;
  for (size_t i = 0; i < kRows; ++i) total += p[i] = std::exp(-0.2 * (d[i] - dmin) / sd);
  *peak = std::max_element(p.begin(), p.end()) - p.begin();
  double near = 0;
  for (int64_t i = std::max<int64_t>(0, *peak - 5); i <= std::min<int64_t>(kRows - 1, *peak + 5); ++i) near += p[i];
  return near / total;
}

TEST(StageTest, TheDenseAndSparseFiltersFirstStepIsTheEmission) {
  int64_t peak = -1;
  const double want = FirstStepConfidence(100.0, &peak);
  ASSERT_EQ(peak, 7);  // 105 degrees
  SessionOptions dense;
  dense.lag = 0;
  SessionOptions sparse = dense;
  sparse.dense_filter_max_rows = 4;  // 12 rows count as a large map
  sparse.candidates = 12;
  for (const SessionOptions& s : {dense, sparse}) {
    StageRun r(SequenceMethod::kFilter, s);
    const auto out = r.Step(At(100.0), 9);
    EXPECT_EQ(r.stage->sparse(), s.dense_filter_max_rows == 4);
    ASSERT_EQ(out.size(), 1u);
    EXPECT_EQ(out[0].method, SequenceMethod::kFilter);
    EXPECT_EQ(out[0].status, FrameStatus::kMatched);
    EXPECT_EQ(out[0].frame, 7);
    EXPECT_NEAR(out[0].confidence, want, 1e-6) << "sparse " << r.stage->sparse();
    EXPECT_NEAR(out[0].score, 1.0 - want, 1e-6);
    EXPECT_EQ(out[0].accepted, want >= 0.9);
    EXPECT_NEAR(out[0].single_frame_score, 1.0 - std::cos(5.0 * kDeg), 1e-6);
  }
}

// A delta below tau (0.25) x the map's delta norm is a vehicle standing
// still: no emission, status stationary, never accepted.
TEST(StageTest, TheFilterCallsAStillFrameStationary) {
  SessionOptions s;
  s.lag = 0;
  s.min_confidence = 0.0f;
  StageRun r(SequenceMethod::kFilter, s);
  const auto moving = r.Step(At(100.0), 0, 1.0f);
  ASSERT_EQ(moving.size(), 1u);
  EXPECT_TRUE(moving[0].accepted);
  const auto still = r.Step(At(100.0), 1, 0.1f);
  ASSERT_EQ(still.size(), 1u);
  EXPECT_EQ(still[0].status, FrameStatus::kStationary);
  EXPECT_FALSE(still[0].accepted);
}

// With lag 2 the dense filter answers each step and, from the third step
// on, revises the centre two steps back.
TEST(StageTest, TheDenseFilterRevisesLagStepsBack) {
  SessionOptions s;
  s.lag = 2;
  StageRun r(SequenceMethod::kFilter, s);
  for (uint64_t i = 0; i < 5; ++i) {
    const auto out = r.Step(At(15.0 * static_cast<double>(i + 2)), i);
    ASSERT_EQ(out.size(), i >= 2 ? 2u : 1u) << "step " << i;
    EXPECT_FALSE(out[0].revised);
    EXPECT_EQ(out[0].centre, static_cast<int64_t>(i));
    if (i >= 2) {
      EXPECT_TRUE(out[1].revised);
      EXPECT_EQ(out[1].centre, static_cast<int64_t>(i) - 2);
      EXPECT_EQ(out[1].seq, i) << "a revision comes under the seq that caused it";
    }
  }
}

// Stream = batch, per stage: a synthetic route's answers, every field, are
// the same bytes whether the frames come one at a time, in batches of 7 or
// in one batch.
TEST(StageTest, EveryStageAnswersTheSameWhateverTheBatching) {
  testing::TempDir dir;
  auto store = testing::OpenStore(dir.path());
  const index::SyntheticPair pair = testing::Pair(1500, 48, 31);
  ASSERT_TRUE(store->CreateMap("m", testing::SmallConfig(48, IndexChoice::kFlann), nullptr).ok());
  ASSERT_TRUE(testing::Upload(*store, "m", "ref", pair.reference, 256).ok());
  const auto snap = store->Snapshot("m");
  const index::MatrixView q = pair.query.view().Slice(0, 600);
  SessionOptions sparse;
  sparse.sequence = SequenceMethod::kFilter;
  sparse.dense_filter_max_rows = 100;
  std::vector<SessionOptions> stages(4);
  stages[0].sequence = SequenceMethod::kRaw;
  stages[1].sequence = SequenceMethod::kSeqMatch;
  stages[2].sequence = SequenceMethod::kFilter;
  stages[3] = sparse;
  for (const SessionOptions& o : stages) {
    std::vector<std::string> runs;
    for (size_t batch : {size_t{1}, size_t{7}, q.rows()}) {
      FrameStream fs(snap, o);
      std::vector<FrameAnswer> out;
      for (size_t off = 0; off < q.rows(); off += batch) fs.PushBatch(q.Slice(off, std::min(batch, q.rows() - off)), off, &out);
      size_t matched = 0;
      for (const FrameAnswer& a : out) matched += a.has_match;
      EXPECT_GT(matched, q.rows() / 2) << SequenceMethodName(*o.sequence);
      runs.push_back(wire::EncodeFrames(out));
    }
    EXPECT_EQ(runs[0], runs[1]) << SequenceMethodName(*o.sequence) << " sparse " << o.dense_filter_max_rows;
    EXPECT_EQ(runs[0], runs[2]) << SequenceMethodName(*o.sequence) << " sparse " << o.dense_filter_max_rows;
  }
}

}  // namespace
}  // namespace deltamap::api
