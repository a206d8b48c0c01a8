#include "deltamap/clients/report.h"

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "deltamap/clients/offline.h"
#include "deltamap/clients/plots.h"
#include "deltamap/index/eval.h"
#include "deltamap/index/npy.h"

namespace deltamap::clients {
namespace {

using json = nlohmann::json;

std::string F4(double v) {
  char b[32];
  std::snprintf(b, sizeof(b), "%.4f", v);
  return b;
}

const char* OpTitle(const std::string& op) {
  return op == "raw" ? "Raw" : op == "smooth" ? "Smoothed" : "Delta";
}

Status Ok2xx(const Result<HttpReply>& r, const std::string& what) {
  if (!r.ok()) return r.status();
  const Status s = ReplyStatus(*r);
  return s.ok() ? s : Status(s.code(), what + ": " + s.message());
}

// A fresh map holding the reference traverse, built and ready.
Status BuildMap(HttpClient& c, const std::string& name, const std::string& op, const ReportOptions& o, int pca,
                const Terminal& term, json* status) {
  (void)c.Request("DELETE", "/v1/maps/" + name);  // a leftover from an interrupted report
  UploadOptions uo;
  json cfg = {{"descriptor", op},      {"delta_length", o.delta_length}, {"pca_components", pca},
              {"seqmatch_length", o.seqmatch_length}, {"index", "exact"}};
  uo.create_config = cfg.dump();
  auto up = Upload(c, name, "reference", o.reference, uo, term);
  if (!up.ok()) return Status(up.status().code(), "map " + name + ": " + up.status().message());
  auto st = c.Request("GET", "/v1/maps/" + name);
  DELTAMAP_RETURN_IF_ERROR(Ok2xx(st, "status of " + name));
  *status = json::parse(st->body, nullptr, false);
  return Status::Ok();
}

Result<std::vector<index::MatchRecord>> BatchMatch(HttpClient& c, const std::string& name, const std::string& query_bytes,
                                                   int seqmatch, size_t candidates) {
  auto r = c.Request("POST",
                     "/v1/maps/" + name + "/match?ranked=1&seqmatch_length=" + std::to_string(seqmatch) +
                         "&candidates=" + std::to_string(candidates),
                     query_bytes, "application/x-npy");
  DELTAMAP_RETURN_IF_ERROR(Ok2xx(r, "match on " + name));
  return ParseAnswers(r->body, false);
}

ReportRow Score(const std::string& name, const std::string& op, bool seq, bool stream,
                const std::vector<index::MatchRecord>& recs, const index::GroundTruth& gt, const ReportOptions& o,
                std::vector<index::PrPoint>* curve) {
  ReportRow row;
  row.name = name;
  row.descriptor = op;
  row.seqmatch = seq;
  row.stream = stream;
  row.queries = recs.size();
  row.top1 = index::TopOneAccuracy(recs, gt, o.radius);
  row.r100p = index::RecallAt100Precision(recs, gt, o.radius);
  for (size_t k : o.recall_k) row.recall_at_k.push_back(index::RecallAtK(recs, gt, o.radius, k));
  *curve = index::PrCurve(recs, gt, o.radius);
  row.pr_auc = index::PrArea(*curve);
  return row;
}

}  // namespace

Result<Report> RunReport(HttpClient& c, const ReportOptions& o, const Terminal& term) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::create_directories(o.dir, ec);
  if (ec) return Status::InvalidArgument("cannot create '" + o.dir + "': " + ec.message());
  DELTAMAP_ASSIGN_OR_RETURN(auto ref_reader, NpyRowReader::Open(o.reference));
  DELTAMAP_ASSIGN_OR_RETURN(auto qry_reader, NpyRowReader::Open(o.query));
  const uint64_t dim = ref_reader->dim(), n_ref = ref_reader->rows(), n_qry = qry_reader->rows();
  if (qry_reader->dim() != dim) return Status::InvalidArgument("reference and query dimensions differ");
  DELTAMAP_ASSIGN_OR_RETURN(std::string query_bytes, ReadFile(o.query));
  DELTAMAP_ASSIGN_OR_RETURN(const index::GroundTruth gt, LoadGroundTruth(o.ref_positions, o.query_positions));
  const bool positions = gt.uses_positions();
  const size_t kmax = *std::max_element(o.recall_k.begin(), o.recall_k.end());
  const size_t candidates = std::max<size_t>(10, kmax);
  Report rep;
  std::vector<ChartSeries> pr_series;
  std::vector<std::pair<int64_t, int64_t>> delta_seq_matches;
  std::string delta_map;
  std::vector<std::string> made;
  const std::string Ls = std::to_string(o.seqmatch_length), L = std::to_string(o.delta_length);
  for (const std::string op : {"raw", "smooth", "delta"}) {
    const std::string name = o.prefix + "-" + op;
    json st;
    DELTAMAP_RETURN_IF_ERROR(BuildMap(c, name, op, o, o.pca_components, term, &st));
    made.push_back(name);
    const std::string base = std::string(OpTitle(op)) + (op == "raw" ? "" : " L=" + L);
    // One table row and one PR curve (dashed: single-frame) per way of matching.
    auto add = [&](const std::string& row_name, const std::string& legend, bool seq, bool stream,
                   const std::vector<index::MatchRecord>& recs) {
      std::vector<index::PrPoint> curve;
      rep.rows.push_back(Score(row_name, op, seq, stream, recs, gt, o, &curve));
      pr_series.push_back({legend, {}, !seq});
      for (const auto& p : curve) pr_series.back().xy.emplace_back(p.recall, p.precision);
    };
    DELTAMAP_ASSIGN_OR_RETURN(auto single, BatchMatch(c, name, query_bytes, 1, candidates));
    add(base, base, false, false, single);
    DELTAMAP_ASSIGN_OR_RETURN(auto seq, BatchMatch(c, name, query_bytes, o.seqmatch_length, candidates));
    add(base + " + SeqMatch " + Ls, base + " + SeqMatch " + Ls, true, false, seq);
    if (op == "delta") {
      delta_map = name;
      for (const auto& r : seq) delta_seq_matches.emplace_back(r.query, r.ref);
      // The streaming path: a vehicle session, causal SeqMatch.
      StreamOptions so;
      so.batch = o.stream_batch;
      so.print = false;
      std::string answers;
      so.answers = &answers;
      std::ostringstream sink;
      DELTAMAP_RETURN_IF_ERROR(Stream(c, name, o.query, so, sink, term).status());
      DELTAMAP_ASSIGN_OR_RETURN(auto streamed, ParseAnswers(answers, false));
      add(base + " + SeqMatch " + Ls + " (stream, batches of " + std::to_string(o.stream_batch) + ")",
          base + " + SeqMatch " + Ls + " (stream)", true, true, streamed);
    }
  }
  // Figures: PR curves, distance matrix.
  Chart pr;
  pr.title = "Precision-recall (radius " + F4(o.radius).substr(0, F4(o.radius).find('.') + 2) + (positions ? " m)" : " frames)");
  pr.x_label = "recall";
  pr.y_label = "precision";
  pr.series = std::move(pr_series);
  DELTAMAP_RETURN_IF_ERROR(WriteChart(pr, (fs::path(o.dir) / "pr_curves.svg").string(),
                                      (fs::path(o.dir) / "pr_curves.png").string()));
  {
    auto r = c.Request("POST", "/v1/maps/" + delta_map + "/distances", query_bytes, "application/x-npy");
    DELTAMAP_RETURN_IF_ERROR(Ok2xx(r, "distances on " + delta_map));
    DELTAMAP_ASSIGN_OR_RETURN(index::Matrix d, index::ParseNpyMatrix(r->body));
    MatrixOverlay ov;
    ov.title = "Delta L=" + L + " cosine distances, SeqMatch " + Ls + " matches";
    ov.match_label = "Delta + SeqMatch " + Ls + " matches";
    for (uint64_t q = 0; q < n_qry; ++q) {
      int64_t truth = static_cast<int64_t>(q);
      if (positions) {
        double best = std::numeric_limits<double>::infinity();
        for (uint64_t r2 = 0; r2 < n_ref; ++r2) {
          const double e = gt.Error(static_cast<int64_t>(q), static_cast<int64_t>(r2));
          if (e < best) {
            best = e;
            truth = static_cast<int64_t>(r2);
          }
        }
      }
      if (truth < static_cast<int64_t>(n_ref)) ov.truth.emplace_back(static_cast<int64_t>(q), truth);
    }
    ov.matches = delta_seq_matches;
    DELTAMAP_RETURN_IF_ERROR(WriteDistanceImage(d, ov, (fs::path(o.dir) / "distance_matrix.png").string()));
  }
  // PCA sweep: single-frame top-1 for Raw and Delta against k.
  for (const std::string op : {"raw", "delta"}) {
    for (int k : o.pca_sweep) {
      if (k < 0 || (k > 0 && static_cast<uint64_t>(k) >= dim)) continue;
      const std::string name = o.prefix + "-pca-" + op + "-" + std::to_string(k);
      json st;
      DELTAMAP_RETURN_IF_ERROR(BuildMap(c, name, op, o, k, term, &st));
      DELTAMAP_ASSIGN_OR_RETURN(auto single, BatchMatch(c, name, query_bytes, 1, candidates));
      PcaPoint p;
      p.descriptor = op;
      p.k = k;
      p.stored_dim = st.value("stored_dim", 0);
      p.explained_variance = st.value("explained_variance", 0.0);
      p.top1 = index::TopOneAccuracy(single, gt, o.radius);
      rep.pca.push_back(p);
      if (!o.keep_maps) (void)c.Request("DELETE", "/v1/maps/" + name);
    }
  }
  if (!rep.pca.empty()) {
    Chart ch;
    ch.title = "Single-frame top-1 against PCA dimension";
    ch.x_label = "PCA components k (full = no PCA, " + std::to_string(dim) + "-D)";
    ch.y_label = "top-1 within radius";
    ch.log2_x = true;
    double kmin = 1e9, kmax_d = 0;
    for (const auto& p : rep.pca) {
      const double x = p.k == 0 ? static_cast<double>(dim) : p.k;
      kmin = std::min(kmin, x);
      kmax_d = std::max(kmax_d, x);
    }
    ch.x_min = kmin / 1.2;
    ch.x_max = kmax_d * 1.2;
    double ymax = 0;
    for (const auto& p : rep.pca) ymax = std::max(ymax, p.top1);
    ch.y_max = std::min(1.0, std::ceil(ymax * 10 + 0.5) / 10);
    for (const std::string op : {"raw", "delta"}) {
      ChartSeries s;
      s.label = op == "raw" ? "Raw" : "Delta L=" + L;
      s.markers = true;
      for (const auto& p : rep.pca) {
        if (p.descriptor != op) continue;
        const double x = p.k == 0 ? static_cast<double>(dim) : p.k;
        s.xy.emplace_back(x, p.top1);
        if (op == "raw") {
          ch.x_ticks.push_back(x);
          ch.x_tick_labels.push_back(p.k == 0 ? "full" : std::to_string(p.k));
        }
      }
      ch.series.push_back(s);
    }
    DELTAMAP_RETURN_IF_ERROR(WriteChart(ch, (fs::path(o.dir) / "pca_sweep.svg").string(),
                                        (fs::path(o.dir) / "pca_sweep.png").string()));
  }
  if (!o.keep_maps) {
    for (const auto& m : made) (void)c.Request("DELETE", "/v1/maps/" + m);
  }
  // results.json and report.md
  json res = {{"reference", o.reference}, {"query", o.query}, {"reference_frames", n_ref}, {"query_frames", n_qry},
              {"dim", dim}, {"delta_length", o.delta_length}, {"seqmatch_length", o.seqmatch_length},
              {"pca_components", o.pca_components}, {"radius", o.radius},
              {"radius_unit", positions ? "m" : "frames"}, {"recall_k", o.recall_k}, {"server", c.base_url()}};
  json rows = json::array();
  for (const auto& r : rep.rows) {
    rows.push_back({{"name", r.name}, {"descriptor", r.descriptor}, {"seqmatch", r.seqmatch}, {"stream", r.stream},
                    {"queries", r.queries}, {"top1", r.top1}, {"r_at_100p", r.r100p}, {"recall_at_k", r.recall_at_k},
                    {"pr_auc", r.pr_auc}});
  }
  res["rows"] = rows;
  json pca = json::array();
  for (const auto& p : rep.pca) {
    pca.push_back({{"descriptor", p.descriptor}, {"k", p.k}, {"stored_dim", p.stored_dim}, {"top1", p.top1},
                   {"explained_variance", p.explained_variance}});
  }
  res["pca_sweep"] = pca;
  DELTAMAP_RETURN_IF_ERROR(WriteFile((fs::path(o.dir) / "results.json").string(), res.dump(2) + "\n"));

  std::ostringstream md;
  const std::string unit = positions ? " m" : " frames";
  std::string radius = F4(o.radius);
  while (radius.back() == '0') radius.pop_back();
  if (radius.back() == '.') radius.pop_back();
  md << "# " << o.title << "\n\n";
  if (!o.command.empty()) md << "Made by:\n\n```sh\n" << o.command << "\n```\n\n";
  md << "- Reference: `" << fs::path(o.reference).filename().string() << "` (" << n_ref << " × " << dim
     << "), query: `" << fs::path(o.query).filename().string() << "` (" << n_qry << " × " << dim << ").\n";
  md << "- Ground truth: " << (positions ? "positions (N × 2), " : "frame identity (query frame i is reference frame i), ")
     << "a match is correct within " << radius << unit << ".\n";
  md << "- Every row went through the deltamapd API (`" << c.base_url() << "`): one map per descriptor (L = " << L
     << (o.pca_components ? ", PCA k = " + std::to_string(o.pca_components) : ", no PCA")
     << ", exact search), the query matched by `POST /v1/maps/{map}/match` single-frame (`seqmatch_length=1`) and "
        "with SeqMatch Ls = "
     << Ls << " (centred diagonals, as the published code), and streamed through a session in batches of "
     << o.stream_batch << " (causal SeqMatch: the window ends at the newest frame).\n";
  md << "- Metrics are over the query frames that have a descriptor (all frames for Raw, N − L + 1 for Smoothed "
        "and Delta): top-1 within the radius; R@100P, the recall at 100% precision with matches sorted by score "
        "(ties pessimistic); recall@K, any of the top K candidates correct; PR-AUC, the area under the exact PR "
        "curve.\n\n";
  md << "| method | queries | top-1 | R@100P |";
  for (size_t k : o.recall_k) md << " R@" << k << " |";
  md << " PR-AUC |\n|---|---|---|---|";
  for (size_t i = 0; i < o.recall_k.size(); ++i) md << "---|";
  md << "---|\n";
  for (const auto& r : rep.rows) {
    md << "| " << r.name << " | " << r.queries << " | " << F4(r.top1) << " | " << F4(r.r100p) << " |";
    for (double v : r.recall_at_k) md << " " << F4(v) << " |";
    md << " " << F4(r.pr_auc) << " |\n";
  }
  md << "\n![PR curves](pr_curves.png)\n\n"
     << "*Precision against recall as the acceptance threshold on the match score sweeps from strict to loose, one "
        "curve per row above (dashed: single-frame). Curves that stay high to the right are better. Vector "
        "version: [pr_curves.svg](pr_curves.svg).*\n\n";
  md << "![distance matrix](distance_matrix.png)\n\n"
     << "*Cosine distances between the query's and the reference's Delta L=" << L
     << " descriptors (rows: query frames, columns: reference frames; darker = closer"
     << (std::max(n_qry, n_ref) > 900 ? ", each pixel the minimum of a block" : "")
     << "). Green: the ground truth; red: the Delta + SeqMatch " << Ls
     << " matches. Red points on the green line are correct matches; points off it are wrong.*\n\n";
  if (!rep.pca.empty()) {
    md << "## PCA dimension\n\nSingle-frame top-1 within " << radius << unit
       << " when the map's PCA keeps k components (fitted on the map's reference descriptors; \"full\" = no "
          "PCA). The paper's claim: delta descriptors degrade less than raw ones as k shrinks.\n\n";
    md << "| k | Raw top-1 | Raw kept | Raw PCA explained variance | Delta top-1 | Delta kept | Delta PCA explained "
          "variance |\n|---|---|---|---|---|---|---|\n";
    std::vector<int> ks;
    for (const auto& p : rep.pca) {
      if (std::find(ks.begin(), ks.end(), p.k) == ks.end()) ks.push_back(p.k);
    }
    auto find = [&](int k, const std::string& op) -> const PcaPoint* {
      for (const auto& p : rep.pca) {
        if (p.k == k && p.descriptor == op) return &p;
      }
      return nullptr;
    };
    for (int k : ks) {
      md << "| " << (k == 0 ? "full (" + std::to_string(dim) + ")" : std::to_string(k)) << " |";
      for (const std::string op : {"raw", "delta"}) {
        const PcaPoint* pp = find(k, op);
        const PcaPoint* full = find(0, op);
        // "kept": the fraction of the full-dimension top-1 that survives the reduction.
        const std::string kept = pp && full && full->top1 > 0 ? F4(pp->top1 / full->top1) : std::string("");
        md << " " << (pp ? F4(pp->top1) : std::string("")) << " | " << kept << " | "
           << (pp ? (k == 0 ? std::string("1") : F4(pp->explained_variance)) : std::string("")) << " |";
      }
      md << "\n";
    }
    md << "\n![PCA sweep](pca_sweep.png)\n\n*Single-frame top-1 (y) against the number of PCA components (x, log "
          "scale). Vector version: [pca_sweep.svg](pca_sweep.svg).*\n";
  }
  DELTAMAP_RETURN_IF_ERROR(WriteFile((fs::path(o.dir) / "report.md").string(), md.str()));
  return rep;
}

}  // namespace deltamap::clients
