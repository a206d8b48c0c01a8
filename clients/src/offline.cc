#include "deltamap/clients/offline.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iomanip>
#include <iostream>
#include <limits>
#include <sstream>

#include "deltamap/index/map_space.h"
#include "deltamap/index/npy.h"
#include "deltamap/index/pca.h"
#include "deltamap/index/sparse_filter.h"

namespace deltamap::clients {
namespace {

using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

std::string FormatDouble(double v) {
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  if (std::isnan(v)) return "nan";
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.7g", v);
  return buf;
}

}  // namespace

namespace {

// Both sides' descriptors, then the map space (PCA fitted on the reference)
// they are matched in: the query normalised, the reference left to the
// index build (which normalises its own copy).
// Also the query deltas' norms before normalisation and the reference's
// median norm (the filter's gate), in the map space.
struct Norms {
  std::vector<double> query;
  double reference_median = 0.0;
};

Status EncodeBoth(index::Matrix ref_frames, index::Matrix qry_frames, const MatchOptions& opts, index::Sequence* ref,
                  index::Sequence* qry, MatchReport* report, Norms* norms) {
  auto t0 = Clock::now();
  auto ref_r = index::ComputeDescriptors(ref_frames.view(), opts.descriptor);
  if (!ref_r.ok()) return Status(ref_r.status().code(), "reference: " + ref_r.status().message());
  const size_t dim = ref_frames.dim();
  ref_frames.Clear();
  auto qry_r = index::ComputeDescriptors(qry_frames.view(), opts.descriptor);
  if (!qry_r.ok()) return Status(qry_r.status().code(), "query: " + qry_r.status().message());
  qry_frames.Clear();
  *ref = std::move(ref_r).value();
  *qry = std::move(qry_r).value();
  report->seconds_descriptors = Since(t0);
  t0 = Clock::now();
  std::shared_ptr<const index::Pca> pca;
  if (opts.pca_components > 0) {
    index::PcaOptions po;
    po.components = opts.pca_components;
    po.centre = index::CentresPca(opts.descriptor.op);
    po.whiten = opts.whiten;
    DELTAMAP_ASSIGN_OR_RETURN(index::Pca fitted, index::Pca::Fit(ref->vectors.view(), po));
    report->explained_variance = fitted.explained_variance_ratio();
    pca = std::make_shared<const index::Pca>(std::move(fitted));
  }
  const index::MapSpace space(opts.descriptor.op, opts.descriptor.length, dim, pca);
  DELTAMAP_RETURN_IF_ERROR(space.ToMapSpace(ref, /*normalise=*/false));
  DELTAMAP_RETURN_IF_ERROR(space.ToMapSpace(qry, /*normalise=*/false));
  norms->reference_median = index::MedianRowNorm(ref->vectors.view());
  norms->query.resize(qry->vectors.rows());
  for (size_t r = 0; r < qry->vectors.rows(); ++r) {
    double s = 0.0;
    for (size_t c = 0; c < qry->vectors.dim(); ++c)
      s += static_cast<double>(qry->vectors.at(r, c)) * qry->vectors.at(r, c);
    norms->query[r] = std::sqrt(s);
  }
  index::NormalizeRows(&qry->vectors);
  if (pca) report->seconds_pca = Since(t0);
  return Status::Ok();
}

// Whether SeqMatch runs on the full distance matrix or on top-K candidates.
bool UseFullMatrix(const MatchOptions& opts, size_t n_ref, size_t n_q) {
  switch (opts.seq_mode) {
    case MatchOptions::SeqMode::kFull: return true;
    case MatchOptions::SeqMode::kCandidates: return false;
    case MatchOptions::SeqMode::kAuto: break;
  }
  return opts.index.type == index::IndexType::kExact && n_ref * n_q <= (size_t{1} << 28);
}

// Each query vector's match and ranked candidates (index rows).
Result<index::SeqMatchResult> MatchVectors(const index::NnIndex& idx, index::MatrixView qry, const MatchOptions& opts,
                                           MatchReport* report) {
  auto t0 = Clock::now();
  index::SeqMatchOptions so = opts.seqmatch;
  so.top_k = std::max(so.top_k, opts.candidates);
  const bool seq = opts.seqmatch.length > 1;
  if (seq && UseFullMatrix(opts, idx.size(), qry.rows())) {
    index::Matrix dist;
    DELTAMAP_RETURN_IF_ERROR(index::CosineDistanceMatrix(idx.vectors(), qry, &dist));
    report->seconds_search = Since(t0);
    t0 = Clock::now();
    DELTAMAP_ASSIGN_OR_RETURN(index::SeqMatchResult sr, index::SeqMatchFull(dist, so));
    report->seconds_seqmatch = Since(t0);
    return sr;
  }
  index::Neighbors nn;
  const size_t k = static_cast<size_t>(std::max(1, opts.candidates));
  DELTAMAP_RETURN_IF_ERROR(idx.Search(qry, k, &nn));
  report->seconds_search = Since(t0);
  if (seq) {
    t0 = Clock::now();
    DELTAMAP_ASSIGN_OR_RETURN(index::SeqMatchResult sr, index::SeqMatchCandidates(idx.vectors(), qry, nn, so));
    report->seconds_seqmatch = Since(t0);
    return sr;
  }
  index::SeqMatchResult sr;
  sr.top_k = k;
  sr.ranked = nn.ids;
  sr.matches.resize(qry.rows());
  for (size_t j = 0; j < qry.rows(); ++j) sr.matches[j] = index::SingleFrameMatch(nn, j, opts.seqmatch.ratio_window);
  return sr;
}

// The filter over the full distance matrix, as a SeqMatchResult: score and
// ratio are 1 - confidence, velocity the posterior mean.
Result<index::SeqMatchResult> FilterVectors(const index::NnIndex& idx, index::MatrixView qry, const Norms& norms,
                                            const MatchOptions& opts, MatchReport* report) {
  auto t0 = Clock::now();
  index::Matrix dist;
  DELTAMAP_RETURN_IF_ERROR(index::CosineDistanceMatrix(idx.vectors(), qry, &dist));
  report->seconds_search = Since(t0);
  t0 = Clock::now();
  DELTAMAP_RETURN_IF_ERROR(index::ValidateFilterOptions(opts.filter));
  std::vector<index::FilterEstimate> est;
  if (opts.sparse) {
    index::Neighbors nn;
    const size_t k = static_cast<size_t>(std::max(1, opts.candidates));
    DELTAMAP_RETURN_IF_ERROR(idx.Search(qry, k, &nn));
    index::SparseFilterOptions so;
    so.filter = opts.filter;
    index::SparseSequenceFilter f(idx.vectors(), so, {}, norms.reference_median);
    for (size_t j = 0; j < qry.rows(); ++j) {
      est.push_back(f.Push(qry.row(j), norms.query[j], std::span<const int64_t>(&nn.ids[j * k], k)));
    }
  } else {
    est = index::FilterAll(dist, norms.query, opts.filter, {}, norms.reference_median);
  }
  report->seconds_seqmatch = Since(t0);
  index::SeqMatchResult sr;
  sr.top_k = 1;
  sr.matches.resize(est.size());
  sr.ranked.assign(est.size(), -1);
  for (size_t j = 0; j < est.size(); ++j) {
    index::SeqMatch& m = sr.matches[j];
    m.ref = est[j].ref;
    m.score = m.ratio = static_cast<float>(1.0 - est[j].confidence);
    m.velocity = static_cast<float>(est[j].velocity);
    float single = std::numeric_limits<float>::infinity();
    for (size_t i = 0; i < dist.rows(); ++i) single = std::min(single, dist.at(i, j));
    m.single_frame_score = single;
    sr.ranked[j] = m.ref;
  }
  return sr;
}

// One row per query frame; frames without a vector (boundaries) get no match.
std::vector<MatchRow> RowsOf(const index::SeqMatchResult& sr, const index::Sequence& ref, const index::Sequence& qry,
                             int64_t n_qry_frames) {
  std::vector<MatchRow> rows(static_cast<size_t>(n_qry_frames));
  for (int64_t f = 0; f < n_qry_frames; ++f) {
    MatchRow& row = rows[static_cast<size_t>(f)];
    row.query = f;
    row.match = -1;
    row.distance = row.single_frame_distance = std::numeric_limits<double>::infinity();
    row.ratio = 1.0;
  }
  for (size_t j = 0; j < sr.matches.size(); ++j) {
    const int64_t f = qry.centre(j);
    if (f < 0 || f >= n_qry_frames) continue;
    MatchRow& row = rows[static_cast<size_t>(f)];
    const index::SeqMatch& m = sr.matches[j];
    if (m.ref >= 0) {
      row.match = ref.centre(static_cast<size_t>(m.ref));
      row.distance = m.score;
      row.single_frame_distance = m.single_frame_score;
      row.ratio = m.ratio;
    }
    for (size_t r = 0; r < sr.top_k; ++r) {
      const int64_t id = sr.ranked[j * sr.top_k + r];
      if (id >= 0) row.ranked.push_back(ref.centre(static_cast<size_t>(id)));
    }
  }
  return rows;
}

}  // namespace

Result<MatchReport> MatchTraverses(index::Matrix ref_frames, index::Matrix qry_frames, const MatchOptions& opts) {
  if (ref_frames.dim() != qry_frames.dim()) {
    return Status::InvalidArgument("reference has dimension " + std::to_string(ref_frames.dim()) + " but query has " +
                                   std::to_string(qry_frames.dim()));
  }
  DELTAMAP_RETURN_IF_ERROR(index::ValidateSeqMatchOptions(opts.seqmatch));
  MatchReport report;
  const int64_t n_qry_frames = static_cast<int64_t>(qry_frames.rows());
  index::Sequence ref, qry;
  Norms norms;
  DELTAMAP_RETURN_IF_ERROR(EncodeBoth(std::move(ref_frames), std::move(qry_frames), opts, &ref, &qry, &report, &norms));
  const auto t0 = Clock::now();
  DELTAMAP_ASSIGN_OR_RETURN(auto idx, index::BuildIndex(std::move(ref.vectors), opts.index));
  report.index_description = idx->Describe();
  DELTAMAP_ASSIGN_OR_RETURN(index::SeqMatchResult sr,
                            opts.sequence == MatchOptions::Sequence::kFilter
                                ? FilterVectors(*idx, qry.vectors.view(), norms, opts, &report)
                                : MatchVectors(*idx, qry.vectors.view(), opts, &report));
  report.seconds_search = Since(t0) - report.seconds_seqmatch;  // index build + search
  report.rows = RowsOf(sr, ref, qry, n_qry_frames);
  return report;
}

std::string MatchesToCsv(const std::vector<MatchRow>& rows) {
  std::string out = "query,match,distance,single_frame_distance,ratio,ranked\n";
  for (const auto& r : rows) {
    out += std::to_string(r.query) + "," + std::to_string(r.match) + "," + FormatDouble(r.distance) + "," +
           FormatDouble(r.single_frame_distance) + "," + FormatDouble(r.ratio) + ",";
    for (size_t i = 0; i < r.ranked.size(); ++i) {
      if (i) out += ";";
      out += std::to_string(r.ranked[i]);
    }
    out += "\n";
  }
  return out;
}

namespace {
std::vector<std::string> Split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : s) {
    if (c == sep) {
      out.push_back(cur);
      cur.clear();
    } else if (c != '\r') {
      cur.push_back(c);
    }
  }
  out.push_back(cur);
  return out;
}
bool ParseDouble(const std::string& s, double* v) {
  if (s == "inf") {
    *v = std::numeric_limits<double>::infinity();
    return true;
  }
  char* end = nullptr;
  *v = std::strtod(s.c_str(), &end);
  return end && *end == '\0' && !s.empty();
}
bool ParseInt(const std::string& s, int64_t* v) {
  char* end = nullptr;
  *v = std::strtoll(s.c_str(), &end, 10);
  return end && *end == '\0' && !s.empty();
}
}  // namespace

Result<std::vector<index::MatchRecord>> ParseMatchesCsv(const std::string& text, bool by_ratio) {
  std::istringstream in(text);
  std::string line;
  if (!std::getline(in, line)) return Status::InvalidArgument("matches file is empty");
  const auto header = Split(line, ',');
  auto col = [&](const std::string& name) -> int {
    for (size_t i = 0; i < header.size(); ++i)
      if (header[i] == name) return static_cast<int>(i);
    return -1;
  };
  const int cq = col("query"), cm = col("match"), cd = col(by_ratio ? "ratio" : "distance"), cr = col("ranked");
  if (cq < 0 || cm < 0 || cd < 0) {
    return Status::InvalidArgument(std::string("matches file needs columns query,match,") +
                                   (by_ratio ? "ratio" : "distance"));
  }
  std::vector<index::MatchRecord> recs;
  size_t lineno = 1;
  while (std::getline(in, line)) {
    ++lineno;
    if (line.empty() || line == "\r") continue;
    const auto f = Split(line, ',');
    index::MatchRecord r;
    const size_t need = static_cast<size_t>(std::max({cq, cm, cd})) + 1;
    if (f.size() < need || !ParseInt(f[static_cast<size_t>(cq)], &r.query) ||
        !ParseInt(f[static_cast<size_t>(cm)], &r.ref) || !ParseDouble(f[static_cast<size_t>(cd)], &r.distance)) {
      return Status::InvalidArgument("matches file line " + std::to_string(lineno) + " is malformed");
    }
    if (cr >= 0 && static_cast<size_t>(cr) < f.size() && !f[static_cast<size_t>(cr)].empty()) {
      for (const auto& t : Split(f[static_cast<size_t>(cr)], ';')) {
        int64_t id;
        if (!ParseInt(t, &id)) return Status::InvalidArgument("bad ranked list on line " + std::to_string(lineno));
        r.ranked.push_back(id);
      }
    }
    recs.push_back(std::move(r));
  }
  return recs;
}

Status RunEval(const std::string& matches_csv, const EvalOptions& opts, std::ostream& out) {
  DELTAMAP_ASSIGN_OR_RETURN(std::string text, ReadFile(matches_csv));
  DELTAMAP_ASSIGN_OR_RETURN(auto recs, ParseMatchesCsv(text, opts.threshold_by_ratio));
  return RunEvalRecords(recs, opts, out);
}

Result<index::GroundTruth> LoadGroundTruth(const std::string& ref_positions, const std::string& query_positions) {
  if (ref_positions.empty() && query_positions.empty()) return index::GroundTruth::Identity();
  if (ref_positions.empty() || query_positions.empty()) {
    return Status::InvalidArgument("--ref-positions and --query-positions go together");
  }
  std::vector<double> xy[2];
  const std::string* paths[2] = {&ref_positions, &query_positions};
  for (int i = 0; i < 2; ++i) {
    DELTAMAP_ASSIGN_OR_RETURN(std::string bytes, ReadFile(*paths[i]));
    auto p = index::ParseNpyDoubles(bytes, 2, nullptr);
    if (!p.ok()) return Status(p.status().code(), *paths[i] + ": " + p.status().message());
    xy[i] = std::move(p).value();
  }
  return index::GroundTruth::Positions(std::move(xy[0]), std::move(xy[1]));
}

namespace {

// The integers of the array `"key": [...]` in a stress.json.
Result<std::vector<int64_t>> JsonInts(const std::string& text, const std::string& key) {
  const size_t at = text.find("\"" + key + "\"");
  if (at == std::string::npos) return Status::InvalidArgument("stress file has no '" + key + "'");
  const size_t open = text.find('[', at), close = text.find(']', at);
  if (open == std::string::npos || close == std::string::npos || close < open) {
    return Status::InvalidArgument("stress file: '" + key + "' is not an array");
  }
  std::vector<int64_t> v;
  std::istringstream in(text.substr(open + 1, close - open - 1));
  for (std::string tok; std::getline(in, tok, ',');) {
    if (tok.find_first_not_of(" \n\t") == std::string::npos) continue;
    try {
      v.push_back(std::stoll(tok));
    } catch (const std::exception&) {
      return Status::InvalidArgument("stress file: '" + key + "' holds a non-integer");
    }
  }
  return v;
}

Status StressLines(const std::vector<index::MatchRecord>& recs, const index::GroundTruth& gt, const EvalOptions& opts,
                   std::ostream& out) {
  DELTAMAP_ASSIGN_OR_RETURN(const std::string text, ReadFile(opts.stress));
  DELTAMAP_ASSIGN_OR_RETURN(const std::vector<int64_t> jumps, JsonInts(text, "jumps"));
  DELTAMAP_ASSIGN_OR_RETURN(const std::vector<int64_t> stopped, JsonInts(text, "stopped"));
  const double r = opts.radii[0];
  if (!jumps.empty()) {
    std::vector<int64_t> rec = index::RecoveryAfterJumps(recs, gt, r, jumps);
    std::sort(rec.begin(), rec.end());
    out << "recovery after " << rec.size() << " jumps (frames until 5 correct in a row, radius " << FormatDouble(r)
        << "): median " << rec[rec.size() / 2] << ", p90 " << rec[std::min(rec.size() - 1, rec.size() * 9 / 10)]
        << ", max " << rec.back() << "\n";
  }
  if (!stopped.empty()) {
    out << "stopped frames answered within radius " << FormatDouble(r) << " or not accepted: " << std::fixed
        << std::setprecision(4) << index::StoppedFramesSafe(recs, gt, r, stopped) << " of " << stopped.size() << "\n";
  }
  return Status::Ok();
}

}  // namespace

Status RunEvalRecords(const std::vector<index::MatchRecord>& recs, const EvalOptions& opts, std::ostream& out) {
  DELTAMAP_ASSIGN_OR_RETURN(const index::GroundTruth gt, LoadGroundTruth(opts.ref_positions, opts.query_positions));
  const std::string unit = gt.uses_positions() ? "m" : "frames";
  if (opts.radii.empty()) return Status::InvalidArgument("at least one radius is needed");
  if (opts.json) {
    out << "{\"queries\": " << recs.size() << ", \"unit\": \"" << unit << "\", \"radii\": [";
  } else {
    out << "queries: " << recs.size() << "  (radius in " << unit << ")\n";
    out << std::left << std::setw(8) << "radius" << std::setw(10) << "top1" << std::setw(10) << "R@100P";
    for (size_t k : opts.recall_k) out << std::setw(10) << ("R@" + std::to_string(k));
    out << "PR-AUC\n";
  }
  std::vector<index::PrPoint> first_curve;
  for (size_t i = 0; i < opts.radii.size(); ++i) {
    const double r = opts.radii[i];
    const double top1 = index::TopOneAccuracy(recs, gt, r);
    const double r100 = index::RecallAt100Precision(recs, gt, r);
    const auto curve = index::PrCurve(recs, gt, r);
    const double auc = index::PrArea(curve);
    if (i == 0) first_curve = curve;
    if (opts.json) {
      out << (i ? ", " : "") << "{\"radius\": " << r << ", \"top1\": " << FormatDouble(top1)
          << ", \"recall_at_100_precision\": " << FormatDouble(r100) << ", \"pr_auc\": " << FormatDouble(auc)
          << ", \"recall_at_k\": {";
      for (size_t j = 0; j < opts.recall_k.size(); ++j) {
        out << (j ? ", " : "") << "\"" << opts.recall_k[j]
            << "\": " << FormatDouble(index::RecallAtK(recs, gt, r, opts.recall_k[j]));
      }
      out << "}}";
    } else {
      std::ostringstream row;
      row << std::fixed << std::setprecision(4);
      row << std::left << std::setw(8) << FormatDouble(r) << std::setw(10) << top1 << std::setw(10) << r100;
      for (size_t k : opts.recall_k) row << std::setw(10) << index::RecallAtK(recs, gt, r, k);
      row << auc;
      out << row.str() << "\n";
    }
  }
  if (opts.json) out << "]}\n";
  if (!opts.stress.empty()) DELTAMAP_RETURN_IF_ERROR(StressLines(recs, gt, opts, out));
  if (!opts.pr_csv.empty()) {
    std::string csv = "threshold,precision,recall,f1\n";
    for (const auto& p : first_curve) {
      csv += FormatDouble(p.threshold) + "," + FormatDouble(p.precision) + "," + FormatDouble(p.recall) + "," +
             FormatDouble(p.f1) + "\n";
    }
    DELTAMAP_RETURN_IF_ERROR(WriteFile(opts.pr_csv, csv));
  }
  if (!opts.pr_svg.empty()) {
    std::ostringstream title;
    title << "PR curve, radius " << FormatDouble(opts.radii[0]) << " " << unit << " (" << recs.size() << " queries)";
    DELTAMAP_RETURN_IF_ERROR(WriteFile(opts.pr_svg, PrCurvesSvg({{"matches", first_curve}}, title.str())));
  }
  return Status::Ok();
}

std::string PrCurvesSvg(const std::vector<PrSeries>& series, const std::string& title) {
  const double W = 640, H = 480, L = 70, R = 20, T = 40, B = 60;
  const double pw = W - L - R, ph = H - T - B;
  auto X = [&](double r) { return L + r * pw; };
  auto Y = [&](double p) { return T + (1 - p) * ph; };
  static const char* colours[] = {"#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b"};
  std::ostringstream s;
  s << std::fixed << std::setprecision(2);
  s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << W << "\" height=\"" << H << "\" viewBox=\"0 0 " << W
    << " " << H << "\" font-family=\"sans-serif\" font-size=\"12\">\n";
  s << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  std::string esc;
  for (char c : title) {
    if (c == '<')
      esc += "&lt;";
    else if (c == '>')
      esc += "&gt;";
    else if (c == '&')
      esc += "&amp;";
    else
      esc += c;
  }
  s << "<text x=\"" << W / 2 << "\" y=\"22\" text-anchor=\"middle\" font-size=\"14\">" << esc << "</text>\n";
  for (int i = 0; i <= 10; ++i) {
    const double v = i / 10.0;
    s << "<line x1=\"" << X(v) << "\" y1=\"" << Y(0) << "\" x2=\"" << X(v) << "\" y2=\"" << Y(1)
      << "\" stroke=\"#eee\"/><line x1=\"" << X(0) << "\" y1=\"" << Y(v) << "\" x2=\"" << X(1) << "\" y2=\"" << Y(v)
      << "\" stroke=\"#eee\"/>\n";
    s << "<text x=\"" << X(v) << "\" y=\"" << Y(0) + 16 << "\" text-anchor=\"middle\">" << std::setprecision(1) << v
      << "</text><text x=\"" << X(0) - 6 << "\" y=\"" << Y(v) + 4 << "\" text-anchor=\"end\">" << v << "</text>\n"
      << std::setprecision(2);
  }
  s << "<rect x=\"" << L << "\" y=\"" << T << "\" width=\"" << pw << "\" height=\"" << ph
    << "\" fill=\"none\" stroke=\"black\"/>\n";
  s << "<text x=\"" << L + pw / 2 << "\" y=\"" << H - 18 << "\" text-anchor=\"middle\">recall</text>\n";
  s << "<text transform=\"translate(18," << T + ph / 2 << ") rotate(-90)\" text-anchor=\"middle\">precision</text>\n";
  for (size_t i = 0; i < series.size(); ++i) {
    const char* col = colours[i % 6];
    s << "<polyline fill=\"none\" stroke=\"" << col << "\" stroke-width=\"2\" points=\"";
    for (const auto& p : series[i].points) s << X(p.recall) << "," << Y(p.precision) << " ";
    s << "\"/>\n";
    const double ly = T + 18 + 18.0 * static_cast<double>(i);
    s << "<line x1=\"" << X(0.62) << "\" y1=\"" << ly << "\" x2=\"" << X(0.68) << "\" y2=\"" << ly << "\" stroke=\""
      << col << "\" stroke-width=\"2\"/><text x=\"" << X(0.7) << "\" y=\"" << ly + 4 << "\">" << series[i].label
      << "</text>\n";
  }
  s << "</svg>\n";
  return s.str();
}

}  // namespace deltamap::clients
