#include "deltamap/index/stress.h"

#include <algorithm>
#include <cmath>
#include <string>

namespace deltamap::index {
namespace {

// SplitMix64: small, fast, and the same sequence on every platform (the
// standard distributions are not).
class Rng {
 public:
  explicit Rng(uint64_t seed) : s_(seed) {}
  uint64_t Next() {
    uint64_t z = (s_ += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * static_cast<double>(Next() >> 11) * 0x1.0p-53; }
  int64_t Int(int64_t lo, int64_t hi) {  // inclusive
    return lo + static_cast<int64_t>(Next() % static_cast<uint64_t>(hi - lo + 1));
  }

 private:
  uint64_t s_;
};

StressStream Constant(int64_t n, double ratio) {
  StressStream s;
  for (int64_t t = 0;; ++t) {
    const int64_t r = std::llround(static_cast<double>(t) * ratio);
    if (r >= n) break;
    s.rows.push_back(r);
  }
  return s;
}

StressStream Piecewise(int64_t n, const StressOptions& o, Rng& rng) {
  StressStream s;
  double pos = 0.0;
  while (true) {
    const int64_t len = rng.Int(o.segment_min, o.segment_max);
    const double ratio = rng.Uniform(o.ratio_min, o.ratio_max);
    for (int64_t t = 0; t < len; ++t) {
      const int64_t r = std::llround(pos);
      if (r >= n) return s;
      s.rows.push_back(r);
      pos += ratio;
    }
  }
}

StressStream Kidnap(int64_t n, const StressOptions& o, Rng& rng) {
  StressStream s;
  while (static_cast<int64_t>(s.rows.size()) < n) {
    const int64_t len = std::min<int64_t>(rng.Int(o.block_min, o.block_max), n - static_cast<int64_t>(s.rows.size()));
    const int64_t start = rng.Int(0, n - len);
    if (!s.rows.empty()) s.jumps.push_back(static_cast<int64_t>(s.rows.size()));
    for (int64_t t = 0; t < len; ++t) s.rows.push_back(start + t);
  }
  return s;
}

StressStream Stops(int64_t n, const StressOptions& o, Rng& rng) {
  const int64_t count = std::llround(static_cast<double>(n) * o.stops_per_1000 / 1000.0);
  std::vector<int64_t> at;
  for (int64_t i = 0; i < count; ++i) at.push_back(rng.Int(0, n - 1));
  std::sort(at.begin(), at.end());
  at.erase(std::unique(at.begin(), at.end()), at.end());
  StressStream s;
  size_t next = 0;
  for (int64_t r = 0; r < n; ++r) {
    s.rows.push_back(r);
    s.stopped.push_back(0);
    if (next < at.size() && at[next] == r) {
      const int64_t len = rng.Int(o.stop_min, o.stop_max);
      for (int64_t t = 0; t < len; ++t) {
        s.rows.push_back(r);
        s.stopped.push_back(1);
      }
      ++next;
    }
  }
  return s;
}

}  // namespace

Result<StressKind> ParseStressKind(std::string_view name) {
  if (name == "constant") return StressKind::kConstant;
  if (name == "piecewise") return StressKind::kPiecewise;
  if (name == "kidnap") return StressKind::kKidnap;
  if (name == "stops") return StressKind::kStops;
  return Status::InvalidArgument("stress kind must be constant, piecewise, kidnap or stops, not '" + std::string(name) +
                                 "'");
}

const char* StressKindName(StressKind k) {
  switch (k) {
    case StressKind::kConstant: return "constant";
    case StressKind::kPiecewise: return "piecewise";
    case StressKind::kKidnap: return "kidnap";
    case StressKind::kStops: return "stops";
  }
  return "?";
}

Status ValidateStressOptions(const StressOptions& o) {
  if (!(o.ratio > 0.0 && o.ratio <= 10.0)) return Status::InvalidArgument("ratio must be in (0, 10]");
  if (!(o.ratio_min > 0.0 && o.ratio_min <= o.ratio_max && o.ratio_max <= 10.0)) {
    return Status::InvalidArgument("ratio range must satisfy 0 < min <= max <= 10");
  }
  auto range = [](int lo, int hi, const char* what) {
    return lo >= 1 && lo <= hi && hi <= 1000000
               ? Status::Ok()
               : Status::InvalidArgument(std::string(what) + " lengths must satisfy 1 <= min <= max");
  };
  DELTAMAP_RETURN_IF_ERROR(range(o.segment_min, o.segment_max, "segment"));
  DELTAMAP_RETURN_IF_ERROR(range(o.block_min, o.block_max, "block"));
  DELTAMAP_RETURN_IF_ERROR(range(o.stop_min, o.stop_max, "stop"));
  if (!(o.stops_per_1000 >= 0.0 && o.stops_per_1000 <= 100.0)) {
    return Status::InvalidArgument("stops per 1000 frames must be in [0, 100]");
  }
  return Status::Ok();
}

Result<StressStream> MakeStressStream(size_t source_rows, const StressOptions& o) {
  DELTAMAP_RETURN_IF_ERROR(ValidateStressOptions(o));
  const int64_t n = static_cast<int64_t>(source_rows);
  if (n < 2) return Status::Unprocessable("a stress stream needs a source of at least 2 frames");
  if (o.kind == StressKind::kKidnap && n < o.block_min) {
    return Status::Unprocessable("the source is shorter than a kidnap block (" + std::to_string(o.block_min) +
                                 " frames)");
  }
  Rng rng(o.seed);
  switch (o.kind) {
    case StressKind::kConstant: return Constant(n, o.ratio);
    case StressKind::kPiecewise: return Piecewise(n, o, rng);
    case StressKind::kKidnap: return Kidnap(n, o, rng);
    case StressKind::kStops: return Stops(n, o, rng);
  }
  return Status::InvalidArgument("unknown stress kind");
}

}  // namespace deltamap::index
