#include "deltamap/index/eval.h"

#include <algorithm>
#include <cmath>

namespace deltamap::index {

GroundTruth GroundTruth::Identity(int64_t offset) {
  GroundTruth g;
  g.offset_ = offset;
  return g;
}

Result<GroundTruth> GroundTruth::Positions(std::vector<double> ref_xy, std::vector<double> query_xy) {
  if (ref_xy.size() % 2 || query_xy.size() % 2) return Status::InvalidArgument("positions must be N x 2");
  for (double v : ref_xy)
    if (!std::isfinite(v)) return Status::InvalidArgument("reference positions contain NaN/Inf");
  for (double v : query_xy)
    if (!std::isfinite(v)) return Status::InvalidArgument("query positions contain NaN/Inf");
  GroundTruth g;
  g.positions_ = true;
  g.ref_xy_ = std::move(ref_xy);
  g.query_xy_ = std::move(query_xy);
  return g;
}

double GroundTruth::Error(int64_t query, int64_t ref) const {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  if (ref < 0 || query < 0) return kInf;
  if (!positions_) return static_cast<double>(std::llabs(query + offset_ - ref));
  const size_t q = static_cast<size_t>(query), r = static_cast<size_t>(ref);
  if (2 * q + 1 >= query_xy_.size() || 2 * r + 1 >= ref_xy_.size()) return kInf;
  return std::hypot(query_xy_[2 * q] - ref_xy_[2 * r], query_xy_[2 * q + 1] - ref_xy_[2 * r + 1]);
}

double TopOneAccuracy(const std::vector<MatchRecord>& recs, const GroundTruth& gt, double radius) {
  if (recs.empty()) return 0.0;
  size_t ok = 0;
  for (const auto& r : recs) ok += gt.Error(r.query, r.ref) <= radius;
  return static_cast<double>(ok) / static_cast<double>(recs.size());
}

double RecallAtK(const std::vector<MatchRecord>& recs, const GroundTruth& gt, double radius, size_t k) {
  if (recs.empty()) return 0.0;
  size_t ok = 0;
  for (const auto& r : recs) {
    bool hit = false;
    if (r.ranked.empty()) {
      hit = gt.Error(r.query, r.ref) <= radius;
    } else {
      for (size_t i = 0; i < std::min(k, r.ranked.size()) && !hit; ++i) hit = gt.Error(r.query, r.ranked[i]) <= radius;
    }
    ok += hit;
  }
  return static_cast<double>(ok) / static_cast<double>(recs.size());
}

namespace {
struct Scored {
  double distance;
  bool correct;
};
// Accepted candidates (those with a match), sorted by distance, wrong first on ties.
std::vector<Scored> SortedMatches(const std::vector<MatchRecord>& recs, const GroundTruth& gt, double radius,
                                  size_t* total_correct) {
  std::vector<Scored> s;
  *total_correct = 0;
  for (const auto& r : recs) {
    if (r.ref < 0 || !std::isfinite(r.distance)) continue;
    const bool c = gt.Error(r.query, r.ref) <= radius;
    *total_correct += c;
    s.push_back({r.distance, c});
  }
  std::sort(s.begin(), s.end(), [](const Scored& a, const Scored& b) {
    if (a.distance != b.distance) return a.distance < b.distance;
    return !a.correct && b.correct;  // pessimistic
  });
  return s;
}
}  // namespace

double RecallAt100Precision(const std::vector<MatchRecord>& recs, const GroundTruth& gt, double radius) {
  size_t total = 0;
  const std::vector<Scored> s = SortedMatches(recs, gt, radius, &total);
  if (total == 0) return 0.0;
  size_t before = 0;
  for (const auto& x : s) {
    if (!x.correct) break;
    ++before;
  }
  return static_cast<double>(before) / static_cast<double>(total);
}

std::vector<PrPoint> PrCurve(const std::vector<MatchRecord>& recs, const GroundTruth& gt, double radius) {
  size_t total = 0;
  const std::vector<Scored> s = SortedMatches(recs, gt, radius, &total);
  std::vector<PrPoint> curve;
  size_t tp = 0, fp = 0;
  for (size_t i = 0; i < s.size(); ++i) {
    (s[i].correct ? tp : fp)++;
    if (i + 1 < s.size() && s[i + 1].distance == s[i].distance) continue;  // one point per threshold
    PrPoint p;
    p.threshold = s[i].distance;
    p.precision = static_cast<double>(tp) / static_cast<double>(tp + fp);
    p.recall = total ? static_cast<double>(tp) / static_cast<double>(total) : 0.0;
    p.f1 = (p.precision + p.recall) > 0 ? 2 * p.precision * p.recall / (p.precision + p.recall) : 0.0;
    if (tp == 0) p = PrPoint{s[i].distance, 0, 0, 0};  // the published code's TP = 0 convention
    curve.push_back(p);
  }
  return curve;
}

Calibration Calibrate(const std::vector<MatchRecord>& recs, const GroundTruth& gt, double radius, double precision) {
  Calibration c;
  c.total = recs.size();
  size_t finite_correct = 0, total_correct = 0;  // recall over every correct answer, acceptable or not
  for (const auto& r : recs) total_correct += r.ref >= 0 && gt.Error(r.query, r.ref) <= radius;
  const std::vector<Scored> s = SortedMatches(recs, gt, radius, &finite_correct);
  size_t tp = 0, fp = 0;
  for (size_t i = 0; i < s.size(); ++i) {
    (s[i].correct ? tp : fp)++;
    if (i + 1 < s.size() && s[i + 1].distance == s[i].distance) continue;  // equal distances go together
    const double p = static_cast<double>(tp) / static_cast<double>(tp + fp);
    if (p >= precision && tp > 0) {
      c.reached = true;
      c.threshold = s[i].distance;
      c.precision = p;
      c.recall = total_correct ? static_cast<double>(tp) / static_cast<double>(total_correct) : 0.0;
      c.accepted = tp + fp;
    }
  }
  return c;
}

double PrArea(const std::vector<PrPoint>& curve) {
  double area = 0.0, prev_recall = 0.0;
  for (const auto& p : curve) {
    area += p.precision * (p.recall - prev_recall);
    prev_recall = p.recall;
  }
  return area;
}

namespace {

// Correctness of each query frame 0..n-1 (no record = wrong), and the record's acceptance.
std::vector<int8_t> CorrectByQuery(const std::vector<MatchRecord>& recs, const GroundTruth& gt, double radius,
                                   int64_t n) {
  std::vector<int8_t> ok(static_cast<size_t>(std::max<int64_t>(n, 0)), 0);
  for (const auto& r : recs) {
    if (r.query >= 0 && r.query < n) ok[static_cast<size_t>(r.query)] = gt.Error(r.query, r.ref) <= radius;
  }
  return ok;
}

}  // namespace

std::vector<int64_t> RecoveryAfterJumps(const std::vector<MatchRecord>& recs, const GroundTruth& gt, double radius,
                                        const std::vector<int64_t>& jumps, int run) {
  int64_t n = 0;
  for (const auto& r : recs) n = std::max(n, r.query + 1);
  const std::vector<int8_t> ok = CorrectByQuery(recs, gt, radius, n);
  std::vector<int64_t> out;
  for (size_t j = 0; j < jumps.size(); ++j) {
    const int64_t from = jumps[j], to = j + 1 < jumps.size() ? jumps[j + 1] : n;
    int64_t rec = to - from, streak = 0;
    for (int64_t t = from; t < to; ++t) {
      streak = ok[static_cast<size_t>(t)] ? streak + 1 : 0;
      if (streak == run) {
        rec = t - run + 1 - from;
        break;
      }
    }
    out.push_back(rec);
  }
  return out;
}

double StoppedFramesSafe(const std::vector<MatchRecord>& recs, const GroundTruth& gt, double radius,
                         const std::vector<int64_t>& stopped) {
  if (stopped.empty()) return 1.0;
  std::vector<const MatchRecord*> by_query;
  for (const auto& r : recs) {
    if (r.query < 0) continue;
    if (static_cast<size_t>(r.query) >= by_query.size()) by_query.resize(static_cast<size_t>(r.query) + 1, nullptr);
    by_query[static_cast<size_t>(r.query)] = &r;
  }
  size_t safe = 0;
  for (int64_t q : stopped) {
    const MatchRecord* r =
        q >= 0 && static_cast<size_t>(q) < by_query.size() ? by_query[static_cast<size_t>(q)] : nullptr;
    safe += !r || !r->accepted || gt.Error(r->query, r->ref) <= radius;
  }
  return static_cast<double>(safe) / static_cast<double>(stopped.size());
}

}  // namespace deltamap::index
