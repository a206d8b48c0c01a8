// PCA fit time at scale: --n x --dim route-like rows -> --k components.
// Prints the fit time of each of --repeats runs, their median, and the
// captured variance. The baseline in the same run is the exact covariance
// eigen-decomposition (--baseline-n rows, scaled linearly to --n since its
// cost is n * dim^2 for the covariance plus dim^3 for the solve).
#include <cstdio>
#include <random>

#include "bench_common.h"
#include "deltamap/index/pca.h"
#include "deltamap/index/synthetic.h"

using namespace deltamap;
using namespace deltamap::index;

int main(int argc, char** argv) {
  const size_t n = std::stoul(bench::Flag(argc, argv, "--n", "100000"));
  const size_t dim = std::stoul(bench::Flag(argc, argv, "--dim", "4096"));
  const int k = std::stoi(bench::Flag(argc, argv, "--k", "128"));
  const int repeats = std::stoi(bench::Flag(argc, argv, "--repeats", "3"));
  const size_t baseline_n = std::stoul(bench::Flag(argc, argv, "--baseline-n", "10000"));
  // Route-like rows with a decaying spectrum: OU traverse times random per-dimension scales.
  Matrix x = MakeSyntheticTraverse(n, dim, 0.95, 17);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<float> u(0.05f, 1.0f);
  std::vector<float> scale(dim);
  for (auto& s : scale) s = u(rng) * u(rng);
  for (size_t r = 0; r < n; ++r)
    for (size_t c = 0; c < dim; ++c) x.at(r, c) *= scale[c];
  std::printf("PCA fit %zu x %zu -> %d components\n", n, dim, k);
  std::vector<double> times;
  double ratio = 0;
  for (int r = 0; r < repeats; ++r) {
    PcaOptions o;
    o.components = k;
    o.method = PcaOptions::Method::kRandomized;
    const double t0 = bench::Now();
    auto pca = Pca::Fit(x, o);
    times.push_back(bench::Now() - t0);
    if (!pca.ok()) {
      std::fprintf(stderr, "%s\n", pca.status().ToString().c_str());
      return 1;
    }
    ratio = pca->explained_variance_ratio();
    std::printf("  run %d: %.2f s (explained variance %.4f)\n", r + 1, times.back(), ratio);
  }
  std::printf("randomized: median %.2f s over %d runs, explained variance %.4f\n", bench::Median(times), repeats,
              ratio);
  if (baseline_n > 0) {
    PcaOptions o;
    o.components = k;
    o.method = PcaOptions::Method::kExact;
    const double t0 = bench::Now();
    auto pca = Pca::Fit(x.view().Slice(0, std::min(baseline_n, n)), o);
    const double t = bench::Now() - t0;
    if (!pca.ok()) return 1;
    std::printf("exact covariance baseline on %zu rows: %.2f s (explained variance %.4f)\n", std::min(baseline_n, n), t,
                pca->explained_variance_ratio());
  }
  std::printf("peak RSS %.0f MB\n", bench::PeakRssMb());
  return 0;
}
