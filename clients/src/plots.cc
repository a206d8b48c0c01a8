#include "deltamap/clients/plots.h"

#include <cairo-svg.h>
#include <cairo.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

namespace deltamap::clients {
namespace {

constexpr double kW = 900, kH = 520, kLeft = 72, kRight = 330, kTop = 44, kBottom = 60;

struct Rgb {
  double r, g, b;
};
const Rgb kPalette[] = {{0.12, 0.47, 0.71}, {0.84, 0.15, 0.16}, {0.17, 0.63, 0.17}, {1.00, 0.50, 0.05},
                        {0.58, 0.40, 0.74}, {0.55, 0.34, 0.29}, {0.89, 0.47, 0.76}, {0.50, 0.50, 0.50}};

void Text(cairo_t* cr, double x, double y, const std::string& s, double size, double align_x = 0, bool bold = false,
          double angle = 0) {
  cairo_save(cr);
  cairo_select_font_face(cr, "sans-serif", CAIRO_FONT_SLANT_NORMAL,
                         bold ? CAIRO_FONT_WEIGHT_BOLD : CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr, size);
  cairo_text_extents_t e;
  cairo_text_extents(cr, s.c_str(), &e);
  cairo_translate(cr, x, y);
  cairo_rotate(cr, angle);
  cairo_move_to(cr, -align_x * e.x_advance, 0);
  cairo_show_text(cr, s.c_str());
  cairo_restore(cr);
}

std::string Num(double v) {
  char b[32];
  if (std::fabs(v) >= 1000) {
    std::snprintf(b, sizeof(b), "%.0f", v);  // frame numbers, not 3.58e+03
  } else {
    std::snprintf(b, sizeof(b), "%.3g", std::fabs(v) < 1e-12 ? 0.0 : v);
  }
  return b;
}

// A marker of one of five shapes centred on (x, y).
void Marker(cairo_t* cr, int shape, double x, double y, double r) {
  switch (shape % 5) {
    case 0: cairo_arc(cr, x, y, r, 0, 2 * M_PI); break;
    case 1: cairo_rectangle(cr, x - r, y - r, 2 * r, 2 * r); break;
    case 2:
      cairo_move_to(cr, x, y - 1.2 * r);
      cairo_line_to(cr, x + 1.1 * r, y + 0.8 * r);
      cairo_line_to(cr, x - 1.1 * r, y + 0.8 * r);
      cairo_close_path(cr);
      break;
    case 3:
      cairo_move_to(cr, x, y - 1.3 * r);
      cairo_line_to(cr, x + 1.3 * r, y);
      cairo_line_to(cr, x, y + 1.3 * r);
      cairo_line_to(cr, x - 1.3 * r, y);
      cairo_close_path(cr);
      break;
    default:
      cairo_rectangle(cr, x - r, y - 0.35 * r, 2 * r, 0.7 * r);
      cairo_rectangle(cr, x - 0.35 * r, y - r, 0.7 * r, 2 * r);
      break;
  }
  cairo_fill(cr);
}

void DrawChart(cairo_t* cr, const Chart& c) {
  cairo_set_source_rgb(cr, 1, 1, 1);
  cairo_paint(cr);
  const double pw = kW - kLeft - kRight, ph = kH - kTop - kBottom;
  auto tx = [&](double x) { return c.log2_x ? std::log2(std::max(x, 1e-12)) : x; };
  const double x0 = tx(c.x_min), x1 = tx(c.x_max);
  auto X = [&](double x) { return kLeft + (tx(x) - x0) / (x1 - x0) * pw; };
  auto Y = [&](double y) { return kTop + (1 - (y - c.y_min) / (c.y_max - c.y_min)) * ph; };
  // grid and ticks
  cairo_set_line_width(cr, 1);
  std::vector<double> xt = c.x_ticks;
  if (xt.empty()) {
    for (int i = 0; i <= 5; ++i) xt.push_back(c.x_min + (c.x_max - c.x_min) * i / 5.0);
  }
  for (size_t i = 0; i < xt.size(); ++i) {
    cairo_set_source_rgb(cr, 0.9, 0.9, 0.9);
    cairo_move_to(cr, X(xt[i]), kTop);
    cairo_line_to(cr, X(xt[i]), kTop + ph);
    cairo_stroke(cr);
    cairo_set_source_rgb(cr, 0.2, 0.2, 0.2);
    Text(cr, X(xt[i]), kTop + ph + 18, i < c.x_tick_labels.size() ? c.x_tick_labels[i] : Num(xt[i]), 12, 0.5);
  }
  for (double y : NiceTicks(c.y_min, c.y_max, 7)) {
    cairo_set_source_rgb(cr, 0.9, 0.9, 0.9);
    cairo_move_to(cr, kLeft, Y(y));
    cairo_line_to(cr, kLeft + pw, Y(y));
    cairo_stroke(cr);
    cairo_set_source_rgb(cr, 0.2, 0.2, 0.2);
    Text(cr, kLeft - 8, Y(y) + 4, Num(y), 12, 1.0);
  }
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_rectangle(cr, kLeft, kTop, pw, ph);
  cairo_stroke(cr);
  Text(cr, kLeft + pw / 2, kH - 16, c.x_label, 14, 0.5);
  Text(cr, 22, kTop + ph / 2, c.y_label, 14, 0.5, false, -M_PI / 2);
  Text(cr, kW / 2, 26, c.title, 15, 0.5, true);
  // series, clipped to the plot area
  for (size_t s = 0; s < c.series.size(); ++s) {
    const ChartSeries& se = c.series[s];
    constexpr size_t kColours = sizeof(kPalette) / sizeof(kPalette[0]);
    const Rgb col = kPalette[(se.colour >= 0 ? static_cast<size_t>(se.colour) : s) % kColours];
    cairo_save(cr);
    cairo_rectangle(cr, kLeft, kTop, pw, ph);
    cairo_clip(cr);
    cairo_set_source_rgb(cr, col.r, col.g, col.b);
    cairo_set_line_width(cr, 2);
    const double dash[] = {6, 4};
    cairo_set_dash(cr, dash, se.dashed ? 2 : 0, 0);
    for (size_t i = 0; i < se.xy.size() && !se.points_only; ++i) {
      if (i == 0)
        cairo_move_to(cr, X(se.xy[i].first), Y(se.xy[i].second));
      else
        cairo_line_to(cr, X(se.xy[i].first), Y(se.xy[i].second));
    }
    cairo_stroke(cr);
    const int shape = static_cast<int>(s);
    if (se.points_only) {
      for (const auto& p : se.xy) {
        cairo_arc(cr, X(p.first), Y(p.second), 1.6, 0, 2 * M_PI);
        cairo_fill(cr);
      }
    } else if (se.markers) {
      for (const auto& p : se.xy) Marker(cr, shape, X(p.first), Y(p.second), 3.5);
    } else if (!se.xy.empty()) {
      // About ten, staggered by the series' position so coinciding curves
      // alternate their markers.
      const size_t step = std::max<size_t>(1, se.xy.size() / 10);
      const size_t first = step * s / std::max<size_t>(1, c.series.size());
      for (size_t i = first; i < se.xy.size(); i += step) Marker(cr, shape, X(se.xy[i].first), Y(se.xy[i].second), 3.5);
    }
    cairo_restore(cr);
    // legend
    const double ly = kTop + 14 + 22 * static_cast<double>(s);
    cairo_save(cr);
    cairo_set_source_rgb(cr, col.r, col.g, col.b);
    cairo_set_line_width(cr, 2);
    cairo_set_dash(cr, dash, se.dashed ? 2 : 0, 0);
    if (se.points_only) {
      cairo_arc(cr, kLeft + pw + 24, ly - 4, 2.5, 0, 2 * M_PI);
      cairo_fill(cr);
    } else {
      cairo_move_to(cr, kLeft + pw + 12, ly - 4);
      cairo_line_to(cr, kLeft + pw + 36, ly - 4);
      cairo_stroke(cr);
      Marker(cr, static_cast<int>(s), kLeft + pw + 24, ly - 4, 3.5);
    }
    cairo_restore(cr);
    cairo_set_source_rgb(cr, 0.1, 0.1, 0.1);
    Text(cr, kLeft + pw + 42, ly, se.label, 12);
  }
}

Status CheckSurface(cairo_surface_t* s, const std::string& path) {
  const cairo_status_t st = cairo_surface_status(s);
  if (st != CAIRO_STATUS_SUCCESS) {
    return Status::Internal("cannot draw '" + path + "': " + cairo_status_to_string(st));
  }
  return Status::Ok();
}

}  // namespace

std::vector<double> NiceTicks(double lo, double hi, int max_ticks) {
  std::vector<double> out;
  if (!(hi > lo) || max_ticks < 2) return {lo};
  const double raw = (hi - lo) / (max_ticks - 1);
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  double step = mag * 10;
  for (double m : {1.0, 2.0, 5.0, 10.0}) {
    if (m * mag >= raw) {
      step = m * mag;
      break;
    }
  }
  for (double t = std::ceil(lo / step - 1e-9) * step; t <= hi + 1e-9 * step; t += step) out.push_back(t);
  return out;
}

Status WriteChart(const Chart& chart, const std::string& svg_path, const std::string& png_path) {
  if (!(chart.x_max > chart.x_min) || !(chart.y_max > chart.y_min)) return Status::InvalidArgument("empty chart range");
  if (!svg_path.empty()) {
    cairo_surface_t* s = cairo_svg_surface_create(svg_path.c_str(), kW, kH);
    Status st = CheckSurface(s, svg_path);
    if (st.ok()) {
      cairo_t* cr = cairo_create(s);
      DrawChart(cr, chart);
      cairo_destroy(cr);
      cairo_surface_finish(s);
      st = CheckSurface(s, svg_path);
    }
    cairo_surface_destroy(s);
    DELTAMAP_RETURN_IF_ERROR(st);
  }
  if (!png_path.empty()) {
    cairo_surface_t* s = cairo_image_surface_create(CAIRO_FORMAT_RGB24, static_cast<int>(kW), static_cast<int>(kH));
    cairo_t* cr = cairo_create(s);
    DrawChart(cr, chart);
    cairo_destroy(cr);
    const cairo_status_t w = cairo_surface_write_to_png(s, png_path.c_str());
    cairo_surface_destroy(s);
    if (w != CAIRO_STATUS_SUCCESS)
      return Status::Internal("cannot write '" + png_path + "': " + cairo_status_to_string(w));
  }
  return Status::Ok();
}

namespace {

// The block minimum of each block x block tile (NaN where a tile has no
// finite entry) and the 2nd and 98th percentiles of the finite tiles.
Status BlockMinimum(const index::Matrix& dist, size_t block, int w, int h, std::vector<float>* img, float* lo,
                    float* hi) {
  img->assign(static_cast<size_t>(w) * static_cast<size_t>(h), std::numeric_limits<float>::quiet_NaN());
  for (size_t q = 0; q < dist.rows(); ++q) {
    for (size_t r = 0; r < dist.dim(); ++r) {
      const float v = dist.at(q, r);
      if (std::isnan(v)) continue;
      float& px = (*img)[(q / block) * static_cast<size_t>(w) + r / block];
      if (std::isnan(px) || v < px) px = v;
    }
  }
  std::vector<float> finite;
  for (float v : *img)
    if (!std::isnan(v)) finite.push_back(v);
  if (finite.empty()) return Status::InvalidArgument("distance matrix has no finite entries");
  std::sort(finite.begin(), finite.end());
  *lo = finite[finite.size() * 2 / 100];
  *hi = finite[std::min(finite.size() - 1, finite.size() * 98 / 100)];
  return Status::Ok();
}

// The grey scale of the image, lo (black) at the bottom to hi (white) at the
// top, with round-number labels and its name.
void DrawColourBar(cairo_t* cr, double x, double y, int h, float lo, float hi) {
  const double bw = 14;
  for (int i = 0; i < h; ++i) {
    const double g = 1.0 - static_cast<double>(i) / std::max(1, h - 1);
    cairo_set_source_rgb(cr, g, g, g);
    cairo_rectangle(cr, x, y + i, bw, 1.2);
    cairo_fill(cr);
  }
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_set_line_width(cr, 1);
  cairo_rectangle(cr, x - 0.5, y - 0.5, bw + 1, h + 1);
  cairo_stroke(cr);
  if (!(hi > lo)) return;
  for (double v : NiceTicks(lo, hi, 5)) {
    const double ty = y + (1.0 - (v - lo) / (hi - lo)) * (h - 1);
    cairo_move_to(cr, x + bw, ty);
    cairo_line_to(cr, x + bw + 4, ty);
    cairo_stroke(cr);
    Text(cr, x + bw + 6, ty + 4, Num(v), 10);
  }
  Text(cr, x + bw + 52, y + h / 2.0, "cosine distance (clipped to 2nd-98th pct)", 11, 0.5, false, -M_PI / 2);
}

}  // namespace

Status WriteDistanceImage(const index::Matrix& dist, const MatrixOverlay& ov, const std::string& png_path, int max_px) {
  const size_t nq = dist.rows(), nr = dist.dim();
  if (nq == 0 || nr == 0) return Status::InvalidArgument("empty distance matrix");
  const size_t block =
      std::max<size_t>(1, (std::max(nq, nr) + static_cast<size_t>(max_px) - 1) / static_cast<size_t>(max_px));
  const int w = static_cast<int>((nr + block - 1) / block), h = static_cast<int>((nq + block - 1) / block);
  // Block minimum, then a contrast stretch between the 2nd and 98th percentiles.
  std::vector<float> img;
  float lo = 0, hi = 0;
  DELTAMAP_RETURN_IF_ERROR(BlockMinimum(dist, block, w, h, &img, &lo, &hi));
  const int ml = 70, mr = 110, mt = 44, mb = 64;  // the right margin holds the colour bar
  const int W = w + ml + mr, H = h + mt + mb;
  cairo_surface_t* s = cairo_image_surface_create(CAIRO_FORMAT_RGB24, W, H);
  cairo_t* cr = cairo_create(s);
  cairo_set_source_rgb(cr, 1, 1, 1);
  cairo_paint(cr);
  cairo_surface_flush(s);
  unsigned char* data = cairo_image_surface_get_data(s);
  const int stride = cairo_image_surface_get_stride(s);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const float v = img[static_cast<size_t>(y) * static_cast<size_t>(w) + static_cast<size_t>(x)];
      uint32_t* p = reinterpret_cast<uint32_t*>(data + (y + mt) * stride) + (x + ml);
      if (std::isnan(v)) {
        *p = 0xffe8e0ff;  // no descriptor: pale blue
        continue;
      }
      const double t = hi > lo ? std::clamp((v - lo) / (hi - lo), 0.0f, 1.0f) : 0.5;
      const uint32_t g = static_cast<uint32_t>(std::lround(255 * t));
      *p = (g << 16) | (g << 8) | g;
    }
  }
  cairo_surface_mark_dirty(s);
  auto X = [&](double r) { return ml + (r + 0.5) / static_cast<double>(block); };
  auto Y = [&](double q) { return mt + (q + 0.5) / static_cast<double>(block); };
  cairo_save(cr);
  cairo_rectangle(cr, ml, mt, w, h);
  cairo_clip(cr);
  // ground truth: a wide translucent band through consecutive points (broken
  // where it jumps), under the matches so both stay visible
  cairo_set_source_rgba(cr, 0.1, 0.85, 0.1, 0.45);
  cairo_set_line_width(cr, 7);
  cairo_set_line_cap(cr, CAIRO_LINE_CAP_ROUND);
  for (size_t i = 0; i < ov.truth.size(); ++i) {
    const auto& [q, r] = ov.truth[i];
    const bool cont = i > 0 && std::llabs(ov.truth[i - 1].second - r) <= 20 && ov.truth[i - 1].first + 1 >= q;
    if (cont)
      cairo_line_to(cr, X(static_cast<double>(r)), Y(static_cast<double>(q)));
    else
      cairo_move_to(cr, X(static_cast<double>(r)), Y(static_cast<double>(q)));
  }
  cairo_stroke(cr);
  cairo_set_source_rgba(cr, 0.95, 0.1, 0.1, 0.85);
  for (const auto& [q, r] : ov.matches) {
    if (r < 0) continue;
    cairo_rectangle(cr, X(static_cast<double>(r)) - 1.25, Y(static_cast<double>(q)) - 1.25, 2.5, 2.5);
  }
  cairo_fill(cr);
  cairo_restore(cr);
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_set_line_width(cr, 1);
  cairo_rectangle(cr, ml - 0.5, mt - 0.5, w + 1, h + 1);
  cairo_stroke(cr);
  for (double r : NiceTicks(0, static_cast<double>(nr - 1))) {
    Text(cr, X(r), mt + h + 16, std::to_string(std::llround(r)), 11, 0.5);
  }
  for (double q : NiceTicks(0, static_cast<double>(nq - 1))) {
    Text(cr, ml - 6, Y(q) + 4, std::to_string(std::llround(q)), 11, 1.0);
  }
  DrawColourBar(cr, ml + w + 22, mt, h, lo, hi);
  Text(cr, ml + w / 2.0, H - 28, "reference frame", 13, 0.5);
  Text(cr, 18, mt + h / 2.0, "query frame", 13, 0.5, false, -M_PI / 2);
  Text(cr, W / 2.0, 24, ov.title, 14, 0.5, true);
  // legend
  const double ly = H - 10;
  cairo_set_source_rgb(cr, 0.1, 0.85, 0.1);
  cairo_rectangle(cr, ml, ly - 8, 14, 4);
  cairo_fill(cr);
  cairo_set_source_rgb(cr, 0.1, 0.1, 0.1);
  Text(cr, ml + 18, ly - 3, ov.truth_label, 11);
  cairo_set_source_rgb(cr, 0.95, 0.1, 0.1);
  cairo_rectangle(cr, ml + 150, ly - 9, 5, 5);
  cairo_fill(cr);
  cairo_set_source_rgb(cr, 0.1, 0.1, 0.1);
  Text(cr, ml + 160, ly - 3, ov.match_label + " (darker = smaller cosine distance)", 11);
  cairo_destroy(cr);
  const cairo_status_t st = cairo_surface_write_to_png(s, png_path.c_str());
  cairo_surface_destroy(s);
  if (st != CAIRO_STATUS_SUCCESS)
    return Status::Internal("cannot write '" + png_path + "': " + cairo_status_to_string(st));
  return Status::Ok();
}

}  // namespace deltamap::clients
