// FLANN index types against exact search on route-like synthetic data.
//
// Reference: normalised delta descriptors (L = 8) of a synthetic traverse of
// --n frames in --dim dimensions (the PCA-reduced space of a map); queries:
// --queries frames of a second traverse of the same route under a changed
// condition. Prints one Markdown row per configuration: build seconds,
// search ms/query on one thread (median of --repeats), recall@1 against the
// exact index, and the exact index's own ms/query as the baseline.
#include <cstdio>
#include <string>
#include <vector>

#include "bench_common.h"
#include "deltamap/index/descriptors.h"
#include "deltamap/index/nn_index.h"
#include "deltamap/index/synthetic.h"

using namespace deltamap;
using namespace deltamap::index;

int main(int argc, char** argv) {
  const size_t n = std::stoul(bench::Flag(argc, argv, "--n", "100000"));
  const size_t dim = std::stoul(bench::Flag(argc, argv, "--dim", "128"));
  const size_t nq = std::stoul(bench::Flag(argc, argv, "--queries", "2000"));
  const int repeats = std::stoi(bench::Flag(argc, argv, "--repeats", "3"));
  const std::string only = bench::Flag(argc, argv, "--only", "");
  const int only_branching = std::stoi(bench::Flag(argc, argv, "--branching", "0"));
  SetGemmThreads(1);

  SyntheticOptions so;
  so.reference_frames = n;
  so.dim = dim;
  so.spectrum_decay = std::stod(bench::Flag(argc, argv, "--decay", "0"));
  so.query_noise = std::stod(bench::Flag(argc, argv, "--noise", "0.2"));
  so.appearance = 0.0;  // deltas cancel it anyway
  so.offset = 0.0;
  SyntheticPair p = MakeSyntheticPair(so);
  DescriptorOptions d;
  d.length = 8;
  auto ref = ComputeDescriptors(p.reference, d);
  auto qry_all = ComputeDescriptors(p.query, d);
  if (!ref.ok() || !qry_all.ok()) return 1;
  p.reference.Clear();
  p.query.Clear();
  // Evenly spaced query rows along the route.
  Matrix qry(nq, dim);
  for (size_t i = 0; i < nq; ++i) {
    const size_t r = i * (qry_all->vectors.rows() - 1) / std::max<size_t>(1, nq - 1);
    std::copy(qry_all->vectors.row(r), qry_all->vectors.row(r) + dim, qry.row(i));
  }
  qry_all->vectors.Clear();
  NormalizeRows(&qry);

  std::printf("n=%zu dim=%zu queries=%zu threads=1 spectrum_decay=%.2f query_noise=%.2f\n\n", n, dim, nq,
              so.spectrum_decay, so.query_noise);
  std::printf("| index | build s | ms/query | recall@1 vs exact | speed-up vs exact |\n|---|---|---|---|---|\n");
  double t0 = bench::Now();
  auto exact = BuildIndex(ref->vectors, IndexOptions{});
  const double exact_build = bench::Now() - t0;
  Neighbors truth;
  std::vector<double> et;
  for (int r = 0; r < repeats; ++r) {
    t0 = bench::Now();
    if (!(*exact)->Search(qry, 1, &truth).ok()) return 1;
    et.push_back(bench::Now() - t0);
  }
  const double exact_ms = bench::Median(et) * 1000.0 / static_cast<double>(nq);
  std::printf("| exact (%s) | %.2f | %.4f | 1.000 | 1.0x |\n", (*exact)->Describe().c_str(), exact_build, exact_ms);
  std::fflush(stdout);

  struct Config {
    IndexType type;
    int branching_or_trees;
    std::vector<int> checks;
  };
  std::vector<Config> configs = {
      {IndexType::kFlannKMeans, 16, {64, 128, 256, 512, 1024}},
      {IndexType::kFlannKMeans, 32, {64, 128, 256, 512, 1024}},
      {IndexType::kFlannKMeans, 64, {128, 256, 512, 1024}},
      {IndexType::kFlannKdTree, 4, {128, 512, 2048}},
  };
  for (const auto& c : configs) {
    IndexOptions o;
    o.type = c.type;
    if (c.type == IndexType::kFlannKMeans)
      o.branching = c.branching_or_trees;
    else
      o.trees = c.branching_or_trees;
    if (!only.empty() && only != IndexTypeName(c.type)) continue;
    if (only_branching && c.type == IndexType::kFlannKMeans && c.branching_or_trees != only_branching) continue;
    t0 = bench::Now();
    auto idx = BuildIndex(ref->vectors, o);
    const double build = bench::Now() - t0;
    if (!idx.ok()) {
      std::fprintf(stderr, "%s\n", idx.status().ToString().c_str());
      return 1;
    }
    // One build, several search budgets (checks are a per-call parameter).
    for (int checks : c.checks) {
      Neighbors got;
      std::vector<double> ts;
      for (int r = 0; r < repeats; ++r) {
        t0 = bench::Now();
        if (!(*idx)->Search(qry, 1, &got, checks).ok()) return 1;
        ts.push_back(bench::Now() - t0);
      }
      const double ms = bench::Median(ts) * 1000.0 / static_cast<double>(nq);
      std::printf("| %s checks=%d | %.2f | %.4f | %.3f | %.1fx |\n", (*idx)->Describe().c_str(), checks, build, ms,
                  RecallAt1(got, truth), exact_ms / ms);
      std::fflush(stdout);
    }
  }
  std::printf("\npeak RSS %.0f MB\n", bench::PeakRssMb());
  return 0;
}
