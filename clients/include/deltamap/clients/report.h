// `deltamap eval --report DIR`: the paper's comparison run through a
// deltamapd's API. For Raw, Smoothed and Delta it creates a map from the
// reference traverse (exact index), matches the query single-frame and with
// SeqMatch through the batch match endpoint, and streams it through a
// session for Delta + SeqMatch; then it sweeps the PCA dimension for Raw
// and Delta. It writes into DIR:
//   report.md            the tables and figures, with the command that made them
//   results.json         every number in the tables
//   pr_curves.svg/.png   precision-recall, one curve per row of the table
//   distance_matrix.png  query x reference cosine distances of the delta
//                        descriptors, ground truth and SeqMatch matches drawn on
//   pca_sweep.svg/.png   single-frame top-1 against PCA dimension
//   stress-<kind>/       the query's stress streams (deltamap synth resample,
//                        seed 1: piecewise speed, kidnap, stops) with their
//                        ground truth, streamed with the filter and SeqMatch 20
//                        V5 on the Delta map (frame-identity ground truth only)
// The maps it creates (named PREFIX-...) are deleted at the end unless keep_maps.
#pragma once

#include <string>
#include <vector>

#include "deltamap/base/status.h"
#include "deltamap/clients/http_client.h"
#include "deltamap/clients/online.h"

namespace deltamap::clients {

struct ReportOptions {
  std::string dir;
  std::string reference, query;                // .npy N x D
  std::string ref_positions, query_positions;  // optional N x 2 .npy (radius in metres)
  std::string title = "deltamap evaluation";
  std::string command;       // recorded in report.md
  int delta_length = 4;      // L (smoothing and delta)
  int seqmatch_length = 10;  // Ls
  int pca_components = 0;    // for the main table; 0 = none
  double radius = 1;         // frames (or metres with positions)
  std::vector<size_t> recall_k = {1, 5, 10};
  std::vector<int> pca_sweep = {8, 16, 32, 64, 128, 256, 512, 0};  // 0 = full (no PCA); empty = skip
  size_t stream_batch = 10;
  std::string prefix = "report";
  bool keep_maps = false;
  bool stress = true;  // the stress-stream rows (skipped when the ground truth is positions)
};

struct ReportRow {
  std::string name;        // e.g. "Delta L=4 + SeqMatch 10 (stream)"
  std::string descriptor;  // raw | smooth | delta
  bool seqmatch = false, stream = false;
  size_t queries = 0;
  double top1 = 0, r100p = 0, pr_auc = 0;
  std::vector<double> recall_at_k;  // aligned with ReportOptions::recall_k
};

struct PcaPoint {
  std::string descriptor;
  int k = 0;  // 0 = full
  int stored_dim = 0;
  double top1 = 0;
  double explained_variance = 0;
};

// One stress stream, streamed on the Delta map by both methods.
struct StressRow {
  std::string kind;  // piecewise | kidnap | stops
  size_t frames = 0;
  double filter_top1 = 0, filter_r100p = 0, v5_top1 = 0;
  std::vector<int64_t> recovery;  // kidnap: the filter's frames to recover after each jump, sorted
  double stopped_safe = -1;       // stops: the filter's stopped frames at the place or not accepted
  size_t stopped = 0;
};

struct Report {
  std::vector<ReportRow> rows;
  std::vector<PcaPoint> pca;
  std::vector<StressRow> stress;
};

Result<Report> RunReport(HttpClient& c, const ReportOptions& opts, const Terminal& term);

}  // namespace deltamap::clients
