// The offline pipeline (clients/offline) end to end on synthetic traverses.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <sstream>

#include "../testing/temp_dir.h"
#include "../testing/test_util.h"
#include "deltamap/clients/offline.h"
#include "deltamap/index/eval.h"
#include "deltamap/index/npy.h"
#include "deltamap/index/synthetic.h"

namespace deltamap::clients {
namespace {

namespace fs = std::filesystem;

struct Fixture {
  index::SyntheticPair pair;
  index::GroundTruth gt = index::GroundTruth::Identity();
};

const Fixture& Data() {
  static const Fixture* f = [] {
    auto* x = new Fixture;
    index::SyntheticOptions o;
    o.reference_frames = 2000;
    o.dim = 64;
    x->pair = index::MakeSyntheticPair(o);
    x->gt = *index::GroundTruth::Positions(x->pair.reference_xy, x->pair.query_xy);
    return x;
  }();
  return *f;
}

std::vector<index::MatchRecord> Records(const MatchReport& r) {
  std::vector<index::MatchRecord> out;
  for (const auto& row : r.rows) {
    index::MatchRecord m;
    m.query = row.query;
    m.ref = row.match;
    m.distance = row.distance;
    m.ranked = row.ranked;
    out.push_back(m);
  }
  return out;
}

double Top1(const MatchOptions& o, double radius_m = 10.0) {
  auto r = MatchTraverses(Data().pair.reference, Data().pair.query, o);
  EXPECT_TRUE(r.ok()) << r.status().ToString();
  return index::TopOneAccuracy(Records(*r), Data().gt, radius_m);
}

MatchOptions Opts(index::DescriptorOp op, int L, int ls) {
  MatchOptions o;
  o.descriptor.op = op;
  o.descriptor.length = L;
  o.seqmatch.length = ls;
  return o;
}

TEST(PipelineTest, DeltaBeatsRawAndSeqMatchBeatsDelta) {
  const double raw = Top1(Opts(index::DescriptorOp::kRaw, 2, 1));
  const double delta = Top1(Opts(index::DescriptorOp::kDelta, 8, 1));
  const double seq = Top1(Opts(index::DescriptorOp::kDelta, 8, 10));
  // Measured 0.14, 0.50, 0.99 (radius 10 m = 2 frames); the margins leave room for noise.
  EXPECT_GT(delta, raw + 0.2) << "raw " << raw << " delta " << delta;
  EXPECT_GT(seq, delta + 0.2) << "delta " << delta << " seq " << seq;
  EXPECT_GT(seq, 0.9);
  EXPECT_LT(raw, 0.3);  // the condition offset must really break raw matching
}

TEST(PipelineTest, FlannCandidatesMatchExactFullMatrix) {
  MatchOptions exact = Opts(index::DescriptorOp::kDelta, 8, 10);
  MatchOptions flann = exact;
  flann.index.type = index::IndexType::kFlannKMeans;
  flann.index.checks = 512;
  auto a = MatchTraverses(Data().pair.reference, Data().pair.query, exact);
  auto b = MatchTraverses(Data().pair.reference, Data().pair.query, flann);
  ASSERT_OK(a.status());
  ASSERT_OK(b.status());
  ASSERT_EQ(a->rows.size(), b->rows.size());
  size_t same = 0;
  for (size_t i = 0; i < a->rows.size(); ++i) same += a->rows[i].match == b->rows[i].match;
  EXPECT_GT(same, a->rows.size() * 95 / 100);
}

TEST(PipelineTest, PcaAccuracyGrowsWithComponentsAndFullRankIsLossless) {
  // The synthetic route has a flat spectrum, so dropping components loses signal
  // (measured: k=8 0.31, k=32 0.96, k=64 0.99 top-1 at 10 m).
  auto run = [](int k, double* explained) {
    MatchOptions o = Opts(index::DescriptorOp::kDelta, 8, 10);
    o.pca_components = k;
    auto r = MatchTraverses(Data().pair.reference, Data().pair.query, o);
    EXPECT_TRUE(r.ok()) << r.status().ToString();
    if (explained) *explained = r->explained_variance;
    return index::TopOneAccuracy(Records(*r), Data().gt, 10.0);
  };
  double ev8 = 0, ev64 = 0;
  const double none = run(0, nullptr), k8 = run(8, &ev8), k32 = run(32, nullptr), k64 = run(64, &ev64);
  EXPECT_LT(k8, k32);
  EXPECT_GT(k32, 0.9);
  EXPECT_NEAR(k64, none, 0.01);  // a full-rank PCA is a rotation of centred data
  EXPECT_NEAR(ev64, 1.0, 1e-3);
  EXPECT_LT(ev8, 0.5);
}

TEST(PipelineTest, DefaultModeLeavesBoundaryFramesUnmatched) {
  auto r = MatchTraverses(Data().pair.reference, Data().pair.query, Opts(index::DescriptorOp::kDelta, 8, 1));
  ASSERT_OK(r.status());
  ASSERT_EQ(r->rows.size(), Data().pair.query.rows());
  for (size_t f = 0; f < r->rows.size(); ++f) {
    const bool boundary = f < 4 || f + 3 >= r->rows.size();  // centres l .. N-l only
    EXPECT_EQ(r->rows[f].match < 0, boundary) << "frame " << f;
    if (!boundary) {
      EXPECT_GE(r->rows[f].match, 4);  // reference centres start at l too
    }
  }
  MatchOptions compat = Opts(index::DescriptorOp::kDelta, 8, 1);
  compat.descriptor.mode = index::DescriptorMode::kReferenceCompat;
  auto c = MatchTraverses(Data().pair.reference, Data().pair.query, compat);
  ASSERT_OK(c.status());
  for (const auto& row : c->rows) EXPECT_GE(row.match, 0);
}

TEST(PipelineTest, DimensionMismatchIsAnError) {
  index::Matrix other(100, 32);
  auto r = MatchTraverses(Data().pair.reference, other, MatchOptions{});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("dimension"), std::string::npos);
}

TEST(EvalOutputTest, CsvRoundTripAndReportValuesEqualIndependentMetrics) {
  MatchOptions o = Opts(index::DescriptorOp::kDelta, 8, 10);
  auto r = MatchTraverses(Data().pair.reference, Data().pair.query, o);
  ASSERT_OK(r.status());
  const std::string csv = MatchesToCsv(r->rows);
  auto parsed = ParseMatchesCsv(csv, false);
  ASSERT_OK(parsed.status());
  ASSERT_EQ(parsed->size(), r->rows.size());
  for (size_t i = 0; i < r->rows.size(); ++i) {
    EXPECT_EQ((*parsed)[i].ref, r->rows[i].match);
    EXPECT_EQ((*parsed)[i].ranked, r->rows[i].ranked);
  }
  const deltamap::testing::TempDir tmp("deltamap_eval");
  const fs::path& dir = tmp.root();
  ASSERT_OK(WriteFile((dir / "m.csv").string(), csv));
  ASSERT_OK(WriteFile((dir / "r.npy").string(),
                      index::EncodeNpyDoubles(Data().pair.reference_xy, Data().pair.reference.rows(), 2)));
  ASSERT_OK(
      WriteFile((dir / "q.npy").string(), index::EncodeNpyDoubles(Data().pair.query_xy, Data().pair.query.rows(), 2)));
  EvalOptions eo;
  eo.radii = {10};
  eo.recall_k = {1, 5};
  eo.ref_positions = (dir / "r.npy").string();
  eo.query_positions = (dir / "q.npy").string();
  eo.pr_csv = (dir / "pr.csv").string();
  eo.pr_svg = (dir / "pr.svg").string();
  eo.json = true;
  std::ostringstream out;
  ASSERT_OK(RunEval((dir / "m.csv").string(), eo, out));
  const auto recs = Records(*r);
  char want[64];
  std::snprintf(want, sizeof(want), "\"top1\": %.7g", index::TopOneAccuracy(recs, Data().gt, 10));
  EXPECT_NE(out.str().find(want), std::string::npos) << out.str();
  std::snprintf(want, sizeof(want), "\"5\": %.7g", index::RecallAtK(recs, Data().gt, 10, 5));
  EXPECT_NE(out.str().find(want), std::string::npos) << out.str();
  auto svg = ReadFile(eo.pr_svg);
  ASSERT_OK(svg.status());
  EXPECT_NE(svg->find("<polyline"), std::string::npos);
  auto pr = ReadFile(eo.pr_csv);
  ASSERT_OK(pr.status());
  EXPECT_EQ(pr->rfind("threshold,precision,recall,f1\n", 0), 0u);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace deltamap::clients
