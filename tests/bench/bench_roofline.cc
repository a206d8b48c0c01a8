// The machine's limits and the session path's dense kernels against them
// (docs/performance.md, "Roofline"): GEMM peak on one and on all cores,
// memory bandwidth (copy and read), the cost of a syscall round trip; then
// per streamed frame the projection 4096 -> 128 (the row-stable kernel of a
// 10-frame batch), the streaming delta, a tracked window search (one query
// against 512 contiguous rows of 128-D), and the JSON answer of a 10-frame
// batch. Best of --reps repetitions of each (the limit is what the machine
// can do at best).
//   bench_roofline [--reps 7]
#include <omp.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "deltamap/api/wire.h"
#include "deltamap/index/descriptors.h"
#include "deltamap/index/matrix.h"
#include "gemm.h"

namespace {

using deltamap::index::Matrix;
namespace di = deltamap::index;

double Best(int reps, const std::function<void()>& fn) {
  double best = 1e30;
  for (int r = 0; r < reps; ++r) {
    const auto t = std::chrono::steady_clock::now();
    fn();
    best = std::min(best, std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count());
  }
  return best;
}

Matrix Random(size_t rows, size_t dim) {
  std::mt19937 rng(7);
  std::normal_distribution<float> g;
  Matrix m(rows, dim);
  for (size_t i = 0; i < rows * dim; ++i) m.data()[i] = g(rng);
  return m;
}

double GemmGflops(int reps, int threads) {
  omp_set_num_threads(threads);
  const size_t n = 2048;
  const Matrix a = Random(n, n), b = Random(n, n);
  std::vector<float> c(n * n);
  const double s = Best(reps, [&] { di::SgemmNT(a.view(), b.view(), c.data(), n); });
  omp_set_num_threads(2);
  return 2.0 * n * n * n / s / 1e9;
}

void Limits(int reps) {
  std::printf("limit: GEMM 2048^3, one thread   %7.1f GFLOP/s\n", GemmGflops(reps, 1));
  std::printf("limit: GEMM 2048^3, two threads  %7.1f GFLOP/s\n", GemmGflops(reps, omp_get_num_procs()));
  const size_t bytes = size_t{512} << 20;
  std::vector<char> src(bytes, 1), dst(bytes, 0);
  const double copy = Best(reps, [&] { std::memcpy(dst.data(), src.data(), bytes); });
  std::printf("limit: memcpy 512 MB, one thread %7.1f GB/s (read + write)\n", 2.0 * bytes / copy / 1e9);
  const float* f = reinterpret_cast<const float*>(src.data());
  volatile float sink = 0;
  const double read_s = Best(reps, [&] {
    float acc[16] = {};
    for (size_t i = 0; i + 16 <= bytes / 4; i += 16)
      for (int l = 0; l < 16; ++l) acc[l] += f[i + l];
    sink = acc[0] + acc[15];
  });
  std::printf("limit: read 512 MB, one thread   %7.1f GB/s\n", bytes / read_s / 1e9);
  int sv[2];
  if (socketpair(AF_UNIX, SOCK_STREAM, 0, sv) == 0) {
    const int n = 100000;
    char ch = 'x';
    const double s = Best(reps, [&] {
      for (int i = 0; i < n; ++i) {
        if (::write(sv[0], &ch, 1) != 1 || ::read(sv[1], &ch, 1) != 1) break;
      }
    });
    std::printf("limit: syscall (1-byte write + read on a socketpair) %.2f us per call\n", s / (2.0 * n) * 1e6);
    close(sv[0]);
    close(sv[1]);
  }
}

void HotPaths(int reps) {
  omp_set_num_threads(1);  // a session batch runs on one worker thread
  const Matrix batch = Random(10, 4096), basis = Random(128, 4096);
  std::vector<float> out(10 * 128);
  const int inner = 200;
  double s = Best(reps, [&] {
    for (int i = 0; i < inner; ++i) di::SgemmNTRowStable(batch.view(), basis.view(), out.data(), 128);
  });
  const double per_frame = s / inner / 10;
  std::printf("projection 4096 -> 128, row-stable, 10-frame batch: %6.2f us/frame, %6.1f GFLOP/s\n", per_frame * 1e6,
              2.0 * 4096 * 128 / per_frame / 1e9);
  const Matrix frames = Random(4096, 128);
  std::vector<float> delta(128);
  s = Best(reps, [&] {
    di::StreamingDelta d(128, 8);
    for (size_t i = 0; i < frames.rows(); ++i) (void)d.Push(frames.row(i), delta.data());
  });
  std::printf("streaming delta, 128-D, L = 8:                     %6.3f us/frame, %6.2f GB/s of frames in\n",
              s / frames.rows() * 1e6, frames.rows() * 128 * 4 / s / 1e9);
  const Matrix window = Random(512, 128), q = Random(1, 128);
  std::vector<float> sims(512);
  s = Best(reps, [&] {
    for (int i = 0; i < 2000; ++i) di::SgemmNT(q.view(), window.view(), sims.data(), 512);
  });
  std::printf("window search, 1 x 512 rows of 128-D:             %6.2f us/frame, %6.1f GB/s of rows read\n",
              s / 2000 * 1e6, 512.0 * 128 * 4 / (s / 2000) / 1e9);
  std::vector<deltamap::api::FrameAnswer> answers(10);
  for (size_t i = 0; i < answers.size(); ++i) {
    auto& a = answers[i];
    a.seq = 1000 + i;
    a.status = deltamap::api::FrameStatus::kMatched;
    a.centre = static_cast<int64_t>(997 + i);
    a.has_match = true;
    a.traverse = 0;
    a.traverse_name = "bench";
    a.frame = 123456 + static_cast<int64_t>(i);
    a.score = 0.123456;
    a.single_frame_score = 0.234567;
    a.ratio = 0.8765;
    a.current_frame_estimate = a.frame + 3;
    a.method = deltamap::api::SequenceMethod::kFilter;
    a.confidence = 0.97531;
    a.accepted = true;
    a.velocity = 1.0123;
  }
  size_t len = 0;
  s = Best(reps, [&] {
    for (int i = 0; i < 2000; ++i) len = deltamap::api::wire::EncodeFrames(answers).size();
  });
  std::printf("JSON answer of a 10-frame batch (%zu bytes):        %6.3f us/frame, %6.3f GB/s written\n", len,
              s / 2000 / 10 * 1e6, len / (s / 2000) / 1e9);
  s = Best(reps, [&] {
    for (int i = 0; i < 2000; ++i) len = deltamap::api::wire::EncodeFramesTree(answers).size();
  });
  std::printf("  the same through a JSON tree (baseline):         %6.3f us/frame\n", s / 2000 / 10 * 1e6);
  omp_set_num_threads(2);
}

}  // namespace

int main(int argc, char** argv) {
  int reps = 7;
  for (int i = 1; i + 1 < argc; ++i)
    if (std::string(argv[i]) == "--reps") reps = std::max(1, std::atoi(argv[i + 1]));
  std::printf("machine: %d cores, GEMM kernel %s, best of %d\n", omp_get_num_procs(), di::GemmKernelName(), reps);
  Limits(reps);
  HotPaths(reps);
  return 0;
}
