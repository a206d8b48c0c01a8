// Figures for evaluation reports, drawn once with cairo onto an SVG and a PNG
// surface (so the two always show the same thing). cairo stays in plots.cc.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "deltamap/base/status.h"
#include "deltamap/index/matrix.h"

namespace deltamap::clients {

// A line (or scatter) of a chart. Every line also gets about ten markers of
// its own shape (circle, square, triangle, diamond, cross, by its position),
// staggered between series, so curves that coincide stay visible.
struct ChartSeries {
  std::string label;
  std::vector<std::pair<double, double>> xy;
  bool dashed = false;
  bool markers = false;      // a marker at every point instead of about ten
  bool points_only = false;  // a scatter: small dots, no line
  int colour = -1;           // palette index (0 blue, 1 red, 2 green, 3 orange, 4 purple, 7 grey); -1 = by position
};

struct Chart {
  std::string title, x_label, y_label;
  double x_min = 0, x_max = 1, y_min = 0, y_max = 1;
  bool log2_x = false;          // x axis in powers of two (PCA dimensions)
  std::vector<double> x_ticks;  // empty = 0, 0.2, ..., 1 over the range
  std::vector<std::string> x_tick_labels;
  std::vector<ChartSeries> series;
};

// Writes the chart as SVG and/or PNG (an empty path skips that format).
Status WriteChart(const Chart& chart, const std::string& svg_path, const std::string& png_path);

// A distance matrix (rows = query frames, columns = reference frames; NaN =
// no descriptor) as a grey-scale PNG, darker = closer, with a colour bar of
// the distances, round-number frame ticks, and the ground truth (green line)
// and the matches (red points) drawn over it. Large matrices are reduced by
// block minimum to at most max_px pixels a side.
struct MatrixOverlay {
  std::vector<std::pair<int64_t, int64_t>> truth;    // (query, reference)
  std::vector<std::pair<int64_t, int64_t>> matches;  // (query, reference)
  std::string title, truth_label = "ground truth", match_label = "matches";
};
Status WriteDistanceImage(const index::Matrix& dist, const MatrixOverlay& overlay, const std::string& png_path,
                          int max_px = 900);

// Round tick positions (steps of 1, 2 or 5 times a power of ten) covering
// [lo, hi] with at most max_ticks ticks, e.g. 0, 1000, 2000, 3000 for 0..3575.
std::vector<double> NiceTicks(double lo, double hi, int max_ticks = 6);

}  // namespace deltamap::clients
