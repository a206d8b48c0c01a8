// Small helpers shared by the benchmark programs.
#pragma once

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "deltamap/index/matrix.h"

namespace deltamap::bench {

// A route in D dims: an OU process, generated chunk by chunk (xorshift +
// Box-Muller, cheap enough for 4G values).
class RouteGenerator {
 public:
  RouteGenerator(size_t dim, uint64_t seed) : dim_(dim), state_(dim, 0.0f), s_(seed | 1) {}
  void Next(deltamap::index::Matrix* out, size_t rows) {
    out->Resize(rows, dim_);
    const float rho = 0.95f, innov = std::sqrt(1 - rho * rho);
    for (size_t r = 0; r < rows; ++r) {
      float* o = out->row(r);
      for (size_t c = 0; c < dim_; ++c) {
        state_[c] = rho * state_[c] + innov * Gauss();
        o[c] = state_[c];
      }
    }
  }

  float Gauss() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const float u = Uniform(), v = Uniform();
    const float r = std::sqrt(-2.0f * std::log(u)), a = 6.2831853f * v;
    spare_ = r * std::sin(a);
    has_spare_ = true;
    return r * std::cos(a);
  }

 private:
  float Uniform() {
    s_ ^= s_ << 13;
    s_ ^= s_ >> 7;
    s_ ^= s_ << 17;
    return (static_cast<float>(s_ >> 40) + 0.5f) * (1.0f / 16777216.0f);
  }
  size_t dim_;
  std::vector<float> state_;
  uint64_t s_;
  bool has_spare_ = false;
  float spare_ = 0;
};

// The query side of a benchmark route: the reference route (RouteGenerator
// with the same seed) seen under another condition: a fixed per-dimension
// offset plus independent per-frame noise, which is what deltas are for.
inline deltamap::index::Matrix QueryRoute(size_t dim, uint64_t seed, size_t frames, float offset, float noise) {
  RouteGenerator route(dim, seed), rng(1, seed * 7919 + 13);
  deltamap::index::Matrix q;
  route.Next(&q, frames);
  std::vector<float> off(dim);
  for (auto& o : off) o = offset * rng.Gauss();
  for (size_t r = 0; r < frames; ++r) {
    float* row = q.row(r);
    for (size_t c = 0; c < dim; ++c) row[c] += off[c] + noise * rng.Gauss();
  }
  return q;
}

inline double Now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

inline double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

// Peak resident set size of this process, in MB (VmHWM).
// A numeric field of /proc/<pid>/status ("VmRSS:", "Threads:", ...); -1 when
// the process or the field is not there.
inline double ProcStatusField(const std::string& pid, const char* field) {
  std::ifstream f("/proc/" + pid + "/status");
  std::string line;
  while (std::getline(f, line)) {
    if (line.rfind(field, 0) == 0) return std::atof(line.c_str() + std::strlen(field));
  }
  return -1.0;
}

inline double PeakRssMb() { return std::max(0.0, ProcStatusField("self", "VmHWM:")) / 1024.0; }

// --name=value or --name value; returns fallback if absent.
inline std::string Flag(int argc, char** argv, const char* name, const std::string& fallback) {
  const size_t n = std::strlen(name);
  for (int i = 1; i < argc; ++i) {
    if (std::strncmp(argv[i], name, n) == 0) {
      if (argv[i][n] == '=') return argv[i] + n + 1;
      if (argv[i][n] == '\0' && i + 1 < argc) return argv[i + 1];
    }
  }
  return fallback;
}

}  // namespace deltamap::bench
