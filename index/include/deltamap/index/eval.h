// Evaluation metrics for place recognition (docs/algorithms.md, "Evaluation").
//
// Ground truth is either the frame identity (query frame j is reference frame
// j + offset, the Nordland protocol) with radius in frames, or positions
// (n x 2, e.g. metres) with radius in the same unit. Queries with no match
// (ref -1) are never accepted and always count as wrong.
#pragma once

#include <cstdint>
#include <limits>
#include <vector>

#include "deltamap/base/status.h"

namespace deltamap::index {

struct MatchRecord {
  int64_t query = 0;                                          // query frame index
  int64_t ref = -1;                                           // matched reference frame index, -1 = none
  double distance = std::numeric_limits<double>::infinity();  // lower = more confident
  std::vector<int64_t> ranked;                                // optional top-K reference frames, best first
  bool accepted = true;  // a session answer's "accepted" (answers without one count as accepted)
};

// Computes the localisation error of (query, ref) pairs.
class GroundTruth {
 public:
  // Frame identity: error = |query + offset - ref| frames.
  static GroundTruth Identity(int64_t offset = 0);
  // Positions: error = Euclidean distance. REQUIRES sizes 2 * frames.
  static Result<GroundTruth> Positions(std::vector<double> ref_xy, std::vector<double> query_xy);
  // +inf for ref < 0 or out-of-range frames.
  double Error(int64_t query, int64_t ref) const;
  bool uses_positions() const { return positions_; }

 private:
  bool positions_ = false;
  int64_t offset_ = 0;
  std::vector<double> ref_xy_, query_xy_;
};

// Fraction of all records whose top-1 error is <= radius (the published
// code's "precision at 100% recall").
double TopOneAccuracy(const std::vector<MatchRecord>& recs, const GroundTruth& gt, double radius);
// Fraction of records with any of the first K ranked refs within radius
// (falls back to the top-1 when `ranked` is empty).
double RecallAtK(const std::vector<MatchRecord>& recs, const GroundTruth& gt, double radius, size_t k);
// Exact recall at 100% precision: sort by distance (ties pessimistic),
// correct matches before the first wrong one over all correct matches.
double RecallAt100Precision(const std::vector<MatchRecord>& recs, const GroundTruth& gt, double radius);

struct PrPoint {
  double threshold = 0, precision = 0, recall = 0, f1 = 0;
};
// The exact PR curve: one point per distinct distance, accept iff distance <= threshold.
std::vector<PrPoint> PrCurve(const std::vector<MatchRecord>& recs, const GroundTruth& gt, double radius);
// Area under the PR curve: step-wise average precision (sum of precision x recall increments).
double PrArea(const std::vector<PrPoint>& curve);

// The acceptance threshold that reaches a precision on a labelled run:
// records accepted when distance <= threshold (for session answers,
// distance = 1 - confidence), the largest accepted set whose precision is
// >= `precision`. reached = false when even the most confident answers miss it.
struct Calibration {
  bool reached = false;
  double threshold = 0.0;                // distance; the confidence threshold is 1 - threshold
  double precision = 0.0, recall = 0.0;  // of the accepted set; recall over all correct answers (any distance)
  size_t accepted = 0, total = 0;
};
Calibration Calibrate(const std::vector<MatchRecord>& recs, const GroundTruth& gt, double radius, double precision);

// Relocalisation after jumps (kidnap streams): for each jump frame, the
// frames from it until `run` consecutive query frames are correct (within
// radius); a jump never recovered before the next one (or the end) counts
// as the frames to it. Query frames without a record count as wrong.
std::vector<int64_t> RecoveryAfterJumps(const std::vector<MatchRecord>& recs, const GroundTruth& gt, double radius,
                                        const std::vector<int64_t>& jumps, int run = 5);
// Stops: the fraction of the stopped query frames whose answer is correct
// (within radius) or not accepted (a frame without a record counts as not
// accepted). 1 when there are none.
double StoppedFramesSafe(const std::vector<MatchRecord>& recs, const GroundTruth& gt, double radius,
                         const std::vector<int64_t>& stopped);

}  // namespace deltamap::index
