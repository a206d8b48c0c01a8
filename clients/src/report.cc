#include "deltamap/clients/report.h"
#include "deltamap/clients/stress_files.h"
#include "deltamap/index/stress.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>

#include "deltamap/api/wire.h"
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

const char* OpTitle(const std::string& op) { return op == "raw" ? "Raw" : op == "smooth" ? "Smoothed" : "Delta"; }

Status Ok2xx(const Result<HttpReply>& r, const std::string& what) {
  if (!r.ok()) return r.status();
  const Status s = ReplyStatus(*r);
  return s.ok() ? s : Status(s.code(), what + ": " + s.message());
}

// A fresh map holding the reference traverse, built and ready; its status.
Result<api::MapStatus> BuildMap(HttpClient& c, const std::string& name, const std::string& op, const ReportOptions& o,
                                int pca, const Terminal& term) {
  (void)c.Request("DELETE", "/v1/maps/" + name);  // a leftover from an interrupted report
  UploadOptions uo;
  api::MapConfig cfg;
  DELTAMAP_ASSIGN_OR_RETURN(cfg.descriptor, index::ParseDescriptorOp(op));
  cfg.delta_length = o.delta_length;
  cfg.pca_components = pca;
  cfg.seqmatch_length = o.seqmatch_length;
  cfg.index = api::IndexChoice::kExact;
  uo.create = cfg;
  auto up = Upload(c, name, "reference", o.reference, uo, term);
  if (!up.ok()) return Status(up.status().code(), "map " + name + ": " + up.status().message());
  auto st = c.Request("GET", "/v1/maps/" + name);
  DELTAMAP_RETURN_IF_ERROR(Ok2xx(st, "status of " + name));
  return api::wire::DecodeMapStatus(st->body);
}

Result<std::vector<index::MatchRecord>> BatchMatch(HttpClient& c, const std::string& name,
                                                   const std::string& query_bytes, int seqmatch, size_t candidates) {
  auto r =
      c.Request("POST",
                "/v1/maps/" + name + "/match?sequence=seqmatch&ranked=1&seqmatch_length=" + std::to_string(seqmatch) +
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

// What every step of a report reads: the options, the server, the data.
struct Ctx {
  Ctx(HttpClient& client, const ReportOptions& opts, const Terminal& t) : c(client), o(opts), term(t) {}
  HttpClient& c;
  const ReportOptions& o;
  const Terminal& term;
  uint64_t dim = 0, n_ref = 0, n_qry = 0;
  std::string query_bytes;
  index::GroundTruth gt;
  bool positions = false;
  size_t candidates = 10;
  std::string L, Ls;
  std::chrono::steady_clock::time_point t0 = std::chrono::steady_clock::now();
  std::string Path(const std::string& file) const { return (std::filesystem::path(o.dir) / file).string(); }
  // One line per step on stderr when it is not a terminal (a terminal has
  // the uploads' and streams' own progress lines).
  void Step(const std::string& what) const {
    if (term.progress) return;
    std::fprintf(stderr, "eval --report: %6.1f s  %s\n",
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), what.c_str());
  }
};

// Deletes the maps a report made, on every way out, unless keep_maps.
class MadeMaps {
 public:
  MadeMaps(HttpClient& c, bool keep) : c_(c), keep_(keep) {}
  ~MadeMaps() {
    if (keep_) return;
    for (const auto& m : names_) (void)c_.Request("DELETE", "/v1/maps/" + m);
  }
  void Add(const std::string& name) { names_.push_back(name); }
  void Delete(const std::string& name) {
    if (keep_) return;
    (void)c_.Request("DELETE", "/v1/maps/" + name);
    names_.erase(std::remove(names_.begin(), names_.end(), name), names_.end());
  }

 private:
  HttpClient& c_;
  bool keep_;
  std::vector<std::string> names_;
};

// The rows' inputs that later figures need.
struct MatchOutputs {
  std::vector<ChartSeries> pr_series;
  std::vector<std::pair<int64_t, int64_t>> delta_seq_matches;
  std::string delta_map;
  std::vector<index::MatchRecord> filter;  // the filter's stream, distance = 1 - confidence
};

// The PR curve's colour: one per descriptor for the batch rows (grey raw,
// orange smoothed, blue delta; dashed single-frame), its own for each
// streamed method, so coinciding curves keep their group and their marker.
int CurveColour(const std::string& op, const std::string& legend, bool stream) {
  if (stream) return legend.find("filter") != std::string::npos ? 2 : legend.find("V5") != std::string::npos ? 4 : 1;
  return op == "raw" ? 7 : op == "smooth" ? 3 : 0;
}

// One table row and one PR curve (dashed: single-frame) per way of matching.
void AddRow(const Ctx& x, Report* rep, MatchOutputs* mo, const std::string& op, const std::string& row_name,
            const std::string& legend, bool seq, bool stream, const std::vector<index::MatchRecord>& recs) {
  std::vector<index::PrPoint> curve;
  rep->rows.push_back(Score(row_name, op, seq, stream, recs, x.gt, x.o, &curve));
  mo->pr_series.push_back({legend, {}, !seq, false, false, CurveColour(op, legend, stream)});
  for (const auto& p : curve) mo->pr_series.back().xy.emplace_back(p.recall, p.precision);
  x.Step(row_name + ": top-1 " + F4(rep->rows.back().top1));
}

// The streaming path: a vehicle session with these options (JSON), its
// answers scored by the SeqMatch score, or by confidence (1 - confidence,
// stationary frames never accepted) when by_confidence.
Result<std::vector<index::MatchRecord>> StreamQuery(const Ctx& x, const std::string& map,
                                                    const std::string& session_json = "", bool by_confidence = false,
                                                    const std::string& query_npy = "") {
  StreamOptions so;
  so.batch = x.o.stream_batch;
  so.print = false;
  so.session_json = session_json;
  std::string answers;
  so.answers = &answers;
  std::ostringstream sink;
  DELTAMAP_RETURN_IF_ERROR(Stream(x.c, map, query_npy.empty() ? x.o.query : query_npy, so, sink, x.term).status());
  return by_confidence ? ParseAnswersByConfidence(answers) : ParseAnswers(answers, false);
}

constexpr char kV5Session[] =
    R"({"sequence": "seqmatch", "seqmatch_length": 20, "velocities": [0.8, 0.9, 1, 1.1, 1.25]})";

// The sequence methods beyond the paper, streamed on the Delta map: the
// velocity-state filter, and SeqMatch Ls 20 searching the V5 slopes.
Status BeyondRows(const Ctx& x, const std::string& map, const std::string& base, Report* rep, MatchOutputs* mo) {
  const std::string batches = " (stream, batches of " + std::to_string(x.o.stream_batch) + ")";
  DELTAMAP_ASSIGN_OR_RETURN(mo->filter, StreamQuery(x, map, R"({"sequence": "filter"})", true));
  AddRow(x, rep, mo, "delta", base + " + filter" + batches, base + " + filter (stream)", true, true, mo->filter);
  DELTAMAP_ASSIGN_OR_RETURN(auto v5, StreamQuery(x, map, kV5Session));
  AddRow(x, rep, mo, "delta", base + " + SeqMatch 20, velocities V5" + batches, base + " + SeqMatch 20 V5 (stream)",
         true, true, v5);
  return Status::Ok();
}

// One stress stream of the query (seed 1), written under DIR/stress-<kind>,
// streamed on the Delta map with the filter and with SeqMatch 20 V5.
Result<StressRow> StressStreamRow(const Ctx& x, const std::string& map, index::StressKind kind) {
  StressRow row;
  row.kind = index::StressKindName(kind);
  const std::string dir = x.Path("stress-" + row.kind);  // WriteStressStream creates it
  x.Step("stress stream " + row.kind + ": filter and SeqMatch 20 V5");
  index::StressOptions so;
  so.kind = kind;
  so.seed = 1;
  std::string summary;
  index::StressStream s;
  DELTAMAP_RETURN_IF_ERROR(WriteStressStream(x.o.query, so, dir, &summary, &s));
  DELTAMAP_ASSIGN_OR_RETURN(const index::GroundTruth gt,
                            LoadGroundTruth(dir + "/ref_positions.npy", dir + "/query_positions.npy"));
  DELTAMAP_ASSIGN_OR_RETURN(auto filter, StreamQuery(x, map, R"({"sequence": "filter"})", true, dir + "/query.npy"));
  DELTAMAP_ASSIGN_OR_RETURN(auto v5, StreamQuery(x, map, kV5Session, false, dir + "/query.npy"));
  // The frames are the query's, re-ordered (as large as the query): not kept
  // in the report; the same command with the seed remakes them.
  std::error_code ec;
  std::filesystem::remove(dir + "/query.npy", ec);
  row.frames = filter.size();
  row.filter_top1 = index::TopOneAccuracy(filter, gt, x.o.radius);
  row.filter_r100p = index::RecallAt100Precision(filter, gt, x.o.radius);
  row.v5_top1 = index::TopOneAccuracy(v5, gt, x.o.radius);
  if (!s.jumps.empty()) {
    row.recovery = index::RecoveryAfterJumps(filter, gt, x.o.radius, s.jumps);
    std::sort(row.recovery.begin(), row.recovery.end());
  }
  std::vector<int64_t> stopped;
  for (size_t t = 0; t < s.stopped.size(); ++t)
    if (s.stopped[t]) stopped.push_back(static_cast<int64_t>(t));
  if (!stopped.empty()) {
    row.stopped = stopped.size();
    row.stopped_safe = index::StoppedFramesSafe(filter, gt, x.o.radius, stopped);
  }
  return row;
}

// The stress rows, when the ground truth is frame identity (the streams'
// ground truth is the query frame each stream frame shows).
Status StressRows(const Ctx& x, const std::string& map, Report* rep) {
  if (!x.o.stress || x.positions) return Status::Ok();
  for (auto kind : {index::StressKind::kPiecewise, index::StressKind::kKidnap, index::StressKind::kStops}) {
    auto row = StressStreamRow(x, map, kind);
    if (row.status().code() == StatusCode::kUnprocessable) continue;  // the query is too short for this kind
    DELTAMAP_RETURN_IF_ERROR(row.status());
    rep->stress.push_back(std::move(*row));
  }
  return Status::Ok();
}

// Raw, Smoothed and Delta, each single-frame and with SeqMatch by the batch
// endpoint; Delta + SeqMatch also streamed.
Status MatchRows(const Ctx& x, MadeMaps* made, Report* rep, MatchOutputs* mo) {
  for (const std::string op : {"raw", "smooth", "delta"}) {
    const std::string name = x.o.prefix + "-" + op;
    made->Add(name);
    x.Step("map " + name + ": uploading and building");
    DELTAMAP_RETURN_IF_ERROR(BuildMap(x.c, name, op, x.o, x.o.pca_components, x.term).status());
    const std::string base = std::string(OpTitle(op)) + (op == "raw" ? "" : " L=" + x.L);
    const std::string with_seq = base + " + SeqMatch " + x.Ls;
    DELTAMAP_ASSIGN_OR_RETURN(auto single, BatchMatch(x.c, name, x.query_bytes, 1, x.candidates));
    AddRow(x, rep, mo, op, base, base, false, false, single);
    DELTAMAP_ASSIGN_OR_RETURN(auto seq, BatchMatch(x.c, name, x.query_bytes, x.o.seqmatch_length, x.candidates));
    AddRow(x, rep, mo, op, with_seq, with_seq, true, false, seq);
    if (op != "delta") continue;
    mo->delta_map = name;
    for (const auto& r : seq) mo->delta_seq_matches.emplace_back(r.query, r.ref);
    DELTAMAP_ASSIGN_OR_RETURN(auto streamed, StreamQuery(x, name, R"({"sequence": "seqmatch"})"));
    AddRow(x, rep, mo, op, with_seq + " (stream, batches of " + std::to_string(x.o.stream_batch) + ")",
           with_seq + " (stream)", true, true, streamed);
    DELTAMAP_RETURN_IF_ERROR(BeyondRows(x, name, base, rep, mo));
    DELTAMAP_RETURN_IF_ERROR(StressRows(x, name, rep));
  }
  return Status::Ok();
}

Status WritePrChart(const Ctx& x, std::vector<ChartSeries> series) {
  Chart pr;
  pr.title = "Precision-recall (radius " + F4(x.o.radius).substr(0, F4(x.o.radius).find('.') + 2) +
             (x.positions ? " m)" : " frames)");
  pr.x_label = "recall";
  pr.y_label = "precision";
  pr.series = std::move(series);
  return WriteChart(pr, x.Path("pr_curves.svg"), x.Path("pr_curves.png"));
}

// The reference frame nearest to each query frame (frame identity without positions).
std::vector<std::pair<int64_t, int64_t>> TruthLine(const Ctx& x) {
  std::vector<std::pair<int64_t, int64_t>> out;
  for (uint64_t q = 0; q < x.n_qry; ++q) {
    int64_t truth = static_cast<int64_t>(q);
    if (x.positions) {
      double best = std::numeric_limits<double>::infinity();
      for (uint64_t r = 0; r < x.n_ref; ++r) {
        const double e = x.gt.Error(static_cast<int64_t>(q), static_cast<int64_t>(r));
        if (e < best) {
          best = e;
          truth = static_cast<int64_t>(r);
        }
      }
    }
    if (truth < static_cast<int64_t>(x.n_ref)) out.emplace_back(static_cast<int64_t>(q), truth);
  }
  return out;
}

Status WriteDistanceFigure(const Ctx& x, const MatchOutputs& mo) {
  auto r = x.c.Request("POST", "/v1/maps/" + mo.delta_map + "/distances", x.query_bytes, "application/x-npy");
  DELTAMAP_RETURN_IF_ERROR(Ok2xx(r, "distances on " + mo.delta_map));
  DELTAMAP_ASSIGN_OR_RETURN(index::Matrix d, index::ParseNpyMatrix(r->body));
  MatrixOverlay ov;
  ov.title = "Delta L=" + x.L + " cosine distances, SeqMatch " + x.Ls + " matches";
  ov.match_label = "Delta + SeqMatch " + x.Ls + " matches";
  ov.truth = TruthLine(x);
  ov.matches = mo.delta_seq_matches;
  return WriteDistanceImage(d, ov, x.Path("distance_matrix.png"));
}

// The filter's answers over time: query frame against matched reference
// frame, by confidence (accepted at the default 0.9 / below / stationary),
// with the ground truth.
Status WriteTraceFigure(const Ctx& x, const MatchOutputs& mo) {
  Chart c;
  c.title = "Filter (stream): matched reference frame of each query frame";
  c.x_label = "query frame";
  c.y_label = "reference frame";
  c.x_max = static_cast<double>(std::max<uint64_t>(x.n_qry, 1));
  c.y_max = static_cast<double>(std::max<uint64_t>(x.n_ref, 1));
  ChartSeries truth{"ground truth", {}, false, false, false, 7};
  for (const auto& [q, r] : TruthLine(x)) truth.xy.emplace_back(static_cast<double>(q), static_cast<double>(r));
  ChartSeries hi{"confidence >= 0.9", {}, false, false, true, 2}, lo{"confidence < 0.9", {}, false, false, true, 3},
      still{"stationary (never accepted)", {}, false, false, true, 4};
  for (const auto& r : mo.filter) {
    if (r.ref < 0) continue;
    const std::pair<double, double> p(static_cast<double>(r.query), static_cast<double>(r.ref));
    (!std::isfinite(r.distance) ? still : 1.0 - r.distance >= 0.9 ? hi : lo).xy.push_back(p);
  }
  c.series = {truth, hi, lo, still};
  return WriteChart(c, x.Path("match_trace.svg"), x.Path("match_trace.png"));
}

// Single-frame top-1 for Raw and Delta against the PCA dimension k.
Status PcaSweep(const Ctx& x, MadeMaps* made, Report* rep) {
  for (const std::string op : {"raw", "delta"}) {
    for (int k : x.o.pca_sweep) {
      if (k < 0 || (k > 0 && static_cast<uint64_t>(k) >= x.dim)) continue;
      const std::string name = x.o.prefix + "-pca-" + op + "-" + std::to_string(k);
      made->Add(name);
      x.Step("PCA sweep: " + op + " k = " + (k == 0 ? std::string("full") : std::to_string(k)));
      DELTAMAP_ASSIGN_OR_RETURN(api::MapStatus st, BuildMap(x.c, name, op, x.o, k, x.term));
      DELTAMAP_ASSIGN_OR_RETURN(auto single, BatchMatch(x.c, name, x.query_bytes, 1, x.candidates));
      PcaPoint p;
      p.descriptor = op;
      p.k = k;
      p.stored_dim = static_cast<int>(st.stored_dim);
      p.explained_variance = st.explained_variance;
      p.top1 = index::TopOneAccuracy(single, x.gt, x.o.radius);
      rep->pca.push_back(p);
      made->Delete(name);
    }
  }
  return Status::Ok();
}

Status WritePcaChart(const Ctx& x, const Report& rep) {
  Chart ch;
  ch.title = "Single-frame top-1 kept against PCA dimension";
  ch.x_label = "PCA components k (full = no PCA, " + std::to_string(x.dim) + "-D)";
  ch.y_label = "top-1 at k / top-1 at full dimension";
  ch.log2_x = true;
  auto x_of = [&](const PcaPoint& p) { return p.k == 0 ? static_cast<double>(x.dim) : p.k; };
  // The claim is about the share of full-dimension top-1 a small k keeps;
  // without a full-dimension point (--pca-sweep without "full") the chart
  // shows top-1 itself.
  std::map<std::string, double> full;
  for (const auto& p : rep.pca) {
    if (p.k == 0 && p.top1 > 0) full[p.descriptor] = p.top1;
  }
  const bool relative = full.size() == 2;
  if (!relative) {
    ch.title = "Single-frame top-1 against PCA dimension";
    ch.y_label = "top-1 within radius";
  }
  auto kept = [&](const PcaPoint& p) { return relative ? p.top1 / full[p.descriptor] : p.top1; };
  double kmin = 1e9, kmax = 0, ymax = 1;
  for (const auto& p : rep.pca) {
    kmin = std::min(kmin, x_of(p));
    kmax = std::max(kmax, x_of(p));
    ymax = std::max(ymax, kept(p));
  }
  ch.x_min = kmin / 1.2;
  ch.x_max = kmax * 1.2;
  ch.y_max = std::ceil(ymax * 10 + 0.5) / 10;
  for (const std::string op : {"raw", "delta"}) {
    ChartSeries s;
    s.label = op == "raw" ? "Raw" : "Delta L=" + x.L;
    s.markers = true;
    for (const auto& p : rep.pca) {
      if (p.descriptor != op) continue;
      s.xy.emplace_back(x_of(p), kept(p));
      if (op == "raw") {
        ch.x_ticks.push_back(x_of(p));
        ch.x_tick_labels.push_back(p.k == 0 ? "full" : std::to_string(p.k));
      }
    }
    ch.series.push_back(s);
  }
  return WriteChart(ch, x.Path("pca_sweep.svg"), x.Path("pca_sweep.png"));
}

Status WriteResultsJson(const Ctx& x, const Report& rep) {
  const ReportOptions& o = x.o;
  json res = {{"reference", o.reference},
              {"query", o.query},
              {"reference_frames", x.n_ref},
              {"query_frames", x.n_qry},
              {"dim", x.dim},
              {"delta_length", o.delta_length},
              {"seqmatch_length", o.seqmatch_length},
              {"pca_components", o.pca_components},
              {"radius", o.radius},
              {"radius_unit", x.positions ? "m" : "frames"},
              {"recall_k", o.recall_k},
              {"server", x.c.base_url()}};
  json rows = json::array();
  for (const auto& r : rep.rows) {
    rows.push_back({{"name", r.name},
                    {"descriptor", r.descriptor},
                    {"seqmatch", r.seqmatch},
                    {"stream", r.stream},
                    {"queries", r.queries},
                    {"top1", r.top1},
                    {"r_at_100p", r.r100p},
                    {"recall_at_k", r.recall_at_k},
                    {"pr_auc", r.pr_auc}});
  }
  res["rows"] = rows;
  json pca = json::array();
  for (const auto& p : rep.pca) {
    pca.push_back({{"descriptor", p.descriptor},
                   {"k", p.k},
                   {"stored_dim", p.stored_dim},
                   {"top1", p.top1},
                   {"explained_variance", p.explained_variance}});
  }
  res["pca_sweep"] = pca;
  json stress = json::array();
  for (const auto& r : rep.stress) {
    json j = {{"kind", r.kind},
              {"frames", r.frames},
              {"filter_top1", r.filter_top1},
              {"filter_r_at_100p", r.filter_r100p},
              {"seqmatch20_v5_top1", r.v5_top1}};
    if (!r.recovery.empty()) j["filter_recovery_frames"] = r.recovery;
    if (r.stopped_safe >= 0) j["filter_stopped_safe"] = r.stopped_safe;
    stress.push_back(std::move(j));
  }
  res["stress"] = stress;
  return WriteFile(x.Path("results.json"), res.dump(2) + "\n");
}

std::string RadiusText(double radius) {
  std::string r = F4(radius);
  while (r.back() == '0') r.pop_back();
  if (r.back() == '.') r.pop_back();
  return r;
}

// report.md: what was run, then the table of rows and the figures.
void MarkdownStress(const Ctx& x, const Report& rep, std::ostringstream& md) {
  if (rep.stress.empty()) return;
  md << "**Stress streams** (`deltamap synth resample QUERY --kind K --seed 1`, their ground truth "
        "and stress.json under `stress-<kind>/`; the frames are not kept, the command remakes them): the query "
        "replayed as a fleet drives it, streamed on the Delta map in batches of "
     << x.o.stream_batch << ".\n\n"
     << "| stream | frames | filter top-1 | filter R@100P | SeqMatch 20 V5 top-1 | |\n|---|---|---|---|---|---|\n";
  for (const StressRow& r : rep.stress) {
    md << "| " << r.kind << " | " << r.frames << " | " << F4(r.filter_top1) << " | " << F4(r.filter_r100p) << " | "
       << F4(r.v5_top1) << " | ";
    if (!r.recovery.empty()) {
      md << "filter recovery after " << r.recovery.size() << " jumps (frames to 5 correct in a row): median "
         << r.recovery[r.recovery.size() / 2] << ", max " << r.recovery.back();
    }
    if (r.stopped_safe >= 0) {
      md << "stopped frames at the place or not accepted: " << F4(r.stopped_safe) << " of " << r.stopped;
    }
    md << " |\n";
  }
  md << "\n*Piecewise: the speed changes every 150-300 frames, ratio U(0.75, 1.33); kidnap: blocks of 60-250 "
        "frames from random places; stops: 4 stops per 1,000 frames of 20-100 repeated frames. Stopped frames "
        "count as wrong in top-1 unless answered at the place.*\n\n";
}

void MarkdownMain(const Ctx& x, const Report& rep, std::ostringstream& md) {
  namespace fs = std::filesystem;
  const ReportOptions& o = x.o;
  const std::string unit = x.positions ? " m" : " frames";
  md << "# " << o.title << "\n\n";
  if (!o.command.empty()) md << "Made by:\n\n```sh\n" << o.command << "\n```\n\n";
  md << "- Reference: `" << fs::path(o.reference).filename().string() << "` (" << x.n_ref << " × " << x.dim
     << "), query: `" << fs::path(o.query).filename().string() << "` (" << x.n_qry << " × " << x.dim << ").\n";
  md << "- Ground truth: "
     << (x.positions ? "positions (N × 2), " : "frame identity (query frame i is reference frame i), ")
     << "a match is correct within " << RadiusText(o.radius) << unit << ".\n";
  md << "- Every row went through the deltamapd API (`" << x.c.base_url() << "`): one map per descriptor (L = " << x.L
     << (o.pca_components ? ", PCA k = " + std::to_string(o.pca_components) : ", no PCA")
     << ", exact search), the query matched by `POST /v1/maps/{map}/match` single-frame (`seqmatch_length=1`) and "
        "with SeqMatch Ls = "
     << x.Ls << " (centred diagonals, as the published code), and streamed through a session in batches of "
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
     << "*Cosine distances between the query's and the reference's Delta L=" << x.L
     << " descriptors (rows: query frames, columns: reference frames; darker = closer"
     << (std::max(x.n_qry, x.n_ref) > 900 ? ", each pixel the minimum of a block" : "")
     << "). Green: the ground truth; red: the Delta + SeqMatch " << x.Ls
     << " matches. Red points on the green line are correct matches; points off it are wrong.*\n\n";
  MarkdownStress(x, rep, md);
  md << "![match trace](match_trace.png)\n\n"
     << "*The velocity-state filter's final answers through a session (`{\"sequence\": \"filter\"}`): each query "
        "frame against the reference frame it was matched to, by confidence; stationary frames (the vehicle stands "
        "still, the delta carries no place) are never accepted. The filter's row above orders its PR curve by "
        "confidence. Vector version: [match_trace.svg](match_trace.svg).*\n\n";
}

const PcaPoint* FindPca(const Report& rep, int k, const std::string& op) {
  for (const auto& p : rep.pca) {
    if (p.k == k && p.descriptor == op) return &p;
  }
  return nullptr;
}

void MarkdownPca(const Ctx& x, const Report& rep, std::ostringstream& md) {
  const std::string unit = x.positions ? " m" : " frames";
  md << "## PCA dimension\n\nSingle-frame top-1 within " << RadiusText(x.o.radius) << unit
     << " when the map's PCA keeps k components (fitted on the map's reference descriptors; \"full\" = no "
        "PCA). The paper's claim: delta descriptors degrade less than raw ones as k shrinks.\n\n";
  md << "| k | Raw top-1 | Raw kept | Raw PCA explained variance | Delta top-1 | Delta kept | Delta PCA explained "
        "variance |\n|---|---|---|---|---|---|---|\n";
  std::vector<int> ks;
  for (const auto& p : rep.pca) {
    if (std::find(ks.begin(), ks.end(), p.k) == ks.end()) ks.push_back(p.k);
  }
  for (int k : ks) {
    md << "| " << (k == 0 ? "full (" + std::to_string(x.dim) + ")" : std::to_string(k)) << " |";
    for (const std::string op : {"raw", "delta"}) {
      const PcaPoint* pp = FindPca(rep, k, op);
      const PcaPoint* full = FindPca(rep, 0, op);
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

// The context: readers checked, query bytes and ground truth loaded.
Status MakeCtx(Ctx* x) {
  std::error_code ec;
  std::filesystem::create_directories(x->o.dir, ec);
  if (ec) return Status::InvalidArgument("cannot create '" + x->o.dir + "': " + ec.message());
  DELTAMAP_ASSIGN_OR_RETURN(auto ref_reader, NpyRowReader::Open(x->o.reference));
  DELTAMAP_ASSIGN_OR_RETURN(auto qry_reader, NpyRowReader::Open(x->o.query));
  x->dim = ref_reader->dim();
  x->n_ref = ref_reader->rows();
  x->n_qry = qry_reader->rows();
  if (qry_reader->dim() != x->dim) return Status::InvalidArgument("reference and query dimensions differ");
  DELTAMAP_ASSIGN_OR_RETURN(x->query_bytes, ReadFile(x->o.query));
  DELTAMAP_ASSIGN_OR_RETURN(x->gt, LoadGroundTruth(x->o.ref_positions, x->o.query_positions));
  x->positions = x->gt.uses_positions();
  x->candidates = std::max<size_t>(10, *std::max_element(x->o.recall_k.begin(), x->o.recall_k.end()));
  x->L = std::to_string(x->o.delta_length);
  x->Ls = std::to_string(x->o.seqmatch_length);
  return Status::Ok();
}

}  // namespace

Result<Report> RunReport(HttpClient& c, const ReportOptions& o, const Terminal& term) {
  Ctx x(c, o, term);
  DELTAMAP_RETURN_IF_ERROR(MakeCtx(&x));
  MadeMaps made(c, o.keep_maps);
  Report rep;
  MatchOutputs mo;
  DELTAMAP_RETURN_IF_ERROR(MatchRows(x, &made, &rep, &mo));
  x.Step("figures: PR curves, distance matrix, match trace");
  DELTAMAP_RETURN_IF_ERROR(WritePrChart(x, std::move(mo.pr_series)));
  DELTAMAP_RETURN_IF_ERROR(WriteDistanceFigure(x, mo));
  DELTAMAP_RETURN_IF_ERROR(WriteTraceFigure(x, mo));
  DELTAMAP_RETURN_IF_ERROR(PcaSweep(x, &made, &rep));
  if (!rep.pca.empty()) DELTAMAP_RETURN_IF_ERROR(WritePcaChart(x, rep));
  DELTAMAP_RETURN_IF_ERROR(WriteResultsJson(x, rep));
  std::ostringstream md;
  MarkdownMain(x, rep, md);
  if (!rep.pca.empty()) MarkdownPca(x, rep, md);
  DELTAMAP_RETURN_IF_ERROR(WriteFile(x.Path("report.md"), md.str()));
  x.Step("done: " + x.Path("report.md"));
  return rep;
}

}  // namespace deltamap::clients
