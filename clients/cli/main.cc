// deltamap: the command-line client. Offline subcommands (describe, match,
// eval, synth, store) link index/ (store: api/) and work on local files;
// online subcommands (maps, upload, stream, eval --report) talk HTTP only.
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "args.h"
#include "deltamap/clients/convert.h"
#include "deltamap/clients/offline.h"
#include "deltamap/clients/online.h"
#include "deltamap/clients/report.h"
#include "deltamap/clients/store_commands.h"
#include "deltamap/clients/stress_files.h"
#include "deltamap/index/npy.h"
#include "deltamap/index/synthetic.h"

namespace dm = deltamap;
namespace di = deltamap::index;
namespace dc = deltamap::clients;

#if defined(DELTAMAP_ASAN)
// fontconfig (under cairo's text) keeps its caches for the process lifetime;
// LeakSanitizer should not report them as this program's leaks.
extern "C" const char* __lsan_default_suppressions() { return "leak:libfontconfig\n"; }
#endif

namespace {

const char* kUsage = R"(usage: deltamap <command> [options]   (deltamap <command> --help: its options and defaults)

online commands (talk to a deltamapd over HTTP; --server URL or DELTAMAP_SERVER,
default http://127.0.0.1:8080; --key KEY or DELTAMAP_API_KEY for a bearer key):
  maps [list] [--json]                  one line per map: name, state, frames, traverses, index
  maps status MAP                       the map's status as JSON
  maps create MAP --dim D [--op delta] [-L 4] [--pca 128] [--seqmatch 10] [--index auto|exact|flann]
                  [--sequence seqmatch|filter] [--whiten]  (sessions' default method; PCA whitening)
  maps delete MAP
  upload MAP TRAVERSE frames.npy [--chunk-frames 1000] [--positions P.npy] [--no-wait] [--min-replicas K]
         [--failover-seconds 120]
         [--create [--op delta] [-L 4] [--pca 128] [--seqmatch 10] [--index auto] [--sequence seqmatch]]
      chunked upload with a progress bar (frames/s, ETA), then the build with its
      progress; an interrupted upload resumes where the server's staged frames end;
      in a replica group it follows the writer through a failover, and with
      --min-replicas K returns once K followers serve the new generation
  stream MAP query.npy [--batch 10] [--fps F] [--session-json '{...}'] [--answers out.jsonl] [--quiet]
      replays a traverse through a session as a vehicle would; one line per answer:
      seq, status, centre, traverse, frame, score, ratio, current_frame_estimate
      (the filter's revision of an earlier centre ends with "revised")
  eval --report DIR --reference REF.npy --query QUERY.npy [-L 4] [--seqmatch 10] [--pca 0]
       [--radius 1] [--recall-k 1,5,10] [--pca-sweep 8,16,32,64,128,256,512,full|none]
       [--ref-positions R.npy --query-positions Q.npy] [--batch 10] [--title T] [--prefix report] [--keep-maps]
       [--no-stress]
      the paper's comparison through the API: Raw, Smoothed and Delta, each without and
      with SeqMatch, plus Delta + SeqMatch, the filter and SeqMatch 20 V5 streamed through
      sessions, and the query's stress streams (piecewise, kidnap, stops; frame-identity
      ground truth); writes report.md, results.json, PR curves (SVG, PNG), a distance-matrix
      image, a match trace and a PCA sweep

offline commands (local files, no server):
  describe --op raw|smooth|delta [-L 16] [--reference-compat] IN.npy OUT.npy
      compute per-frame descriptors; OUT holds one row per centre frame
  match REF.npy QUERY.npy [options] --out matches.csv
      --op raw|smooth|delta   descriptor (default delta)
      -L N                    filter length, even (default 16)
      --pca K                 PCA components fitted on the reference (default off)
      --seqmatch LS           sequence length (default 1 = single frame)
      --causal                SeqMatch window ends at the query frame (streaming semantics)
      --velocity              search slopes 0.8..1.2 as well as 1
      --velocities V,V,...    search these slopes (e.g. 0.8,0.9,1,1.1,1.25)
      --min-pairs N           shortest truncated diagonal scored (default 1)
      --index exact|flann|kdtree|linear   search backend (default exact)
      --checks N              FLANN checks (default: auto, clamp(N_ref/1000, 128, 4096))
      --candidates K          top-K per frame for candidate SeqMatch and recall@K (default 10)
      --seqmatch-mode auto|full|candidates
      --sequence seqmatch|filter  sequence method (default seqmatch; filter: the
                              velocity-state filter on the full distance matrix)
      --lag N                 the filter's fixed lag (default 3; 0 = filtered only)
      --sparse                the filter on a sparse support, seeded by each frame's top --candidates (lag 0)
      --whiten                shrinkage-whiten the PCA components (a = 3; needs --pca)
      --reference-compat      the published code's zero padding and zero-sum fallback
      --verbose               timings on stderr
  eval matches.csv|answers.json [--radius 1,5,10,20] [--recall-k 1,5,10]
      (answers: saved server answers, JSON lines from stream --answers or clients/curl)
                   [--ref-positions R.npy --query-positions Q.npy]  (N x 2, radius in metres)
                   [--by-ratio] [--pr-csv pr.csv] [--pr-svg pr.svg] [--json]
                   [--stress stress.json]  (synth resample: recovery after jumps, stopped frames)
  calibrate answers.jsonl [--precision 0.99] [--radius 1] [--ref-positions R.npy --query-positions Q.npy]
      the smallest session min_confidence that reaches that precision on a
      labelled run, and the share of correct answers it keeps (JSON on stdout)
  convert IMAGE_DIR OUT.npy [--size 64x32] [--patch-norm P] [--list files.txt]
      a folder of images (PNG/JPEG, sorted by name) into one row per image: grey,
      resized to W x H, row-major, uint8; --patch-norm P: each P x P block to zero
      mean and unit variance, float32 (SeqSLAM's patch normalisation)
  slice IN.npy START COUNT OUT.npy
      rows START..START+COUNT-1 of a traverse (fewer at its end) into a new .npy of
      the same dtype, e.g. a batch to post with curl
  store <command> --data-dir DIR ...   offline administration of a map store
      (the embedded RocksDB a deltamapd serves; not while a server holds it)
    create MAP --dim D [--op delta] [-L 4] [--pca 128] [--seqmatch 10] [--index auto|exact|flann]
    ingest MAP TRAVERSE frames.npy [--chunk 4096]   chunked, resumable, then commit
    positions MAP TRAVERSE positions.npy            N x 2
    frame-ids MAP TRAVERSE ids.npy                  N x 1 external frame ids or timestamps
    status [MAP]
    delete MAP [TRAVERSE]
    backup OUT_DIR                                  consistent checkpoint; open it with --data-dir
    restore BACKUP_DIR [--id N]                     a backup of POST /v1/admin/backups into a new --data-dir
    match MAP query.npy [--seqmatch LS] [--candidates K] [--causal] [--out matches.csv]
  synth --out-dir DIR [--frames 2000] [--dim 64] [--seed 7] [--speed 0.8,1.2]
        [--offset 3] [--noise 2] [--correlation 0.9]
      write a synthetic reference/query pair with positions (ref.npy, query.npy,
      ref_positions.npy, query_positions.npy)
  synth resample QUERY.npy --kind constant|piecewise|kidnap|stops --out-dir DIR
        [--seed 1] [--ratio 1.25] [--ratio-range 0.75,1.33] [--stops-per-1000 4]
      replay a frame-aligned query as a fleet drives: query.npy, its ground truth
      (query_positions.npy, ref_positions.npy: score with eval --ref-positions
      --query-positions --radius 1) and stress.json (jumps, stopped frames)
)";

[[noreturn]] void Fail(const std::string& msg) {
  std::fprintf(stderr, "deltamap: %s\n", msg.c_str());
  std::exit(1);
}

void FailIf(const dm::Status& s) {
  if (!s.ok()) Fail(s.message());
}

using deltamap::cli::Args;

long ToInt(const std::string& name, const std::string& v) {
  char* end = nullptr;
  const long x = std::strtol(v.c_str(), &end, 10);
  if (!end || *end || v.empty()) Fail("option " + name + " expects an integer, got '" + v + "'");
  return x;
}

std::vector<std::string> SplitCommas(const std::string& v) {
  std::vector<std::string> out;
  size_t p = 0;
  while (p <= v.size()) {
    size_t e = v.find(',', p);
    if (e == std::string::npos) e = v.size();
    out.push_back(v.substr(p, e - p));
    p = e + 1;
  }
  return out;
}

std::vector<double> ToDoubles(const std::string& name, const std::string& v) {
  std::vector<double> out;
  for (const std::string& t : SplitCommas(v)) {
    char* end = nullptr;
    const double x = std::strtod(t.c_str(), &end);
    if (t.empty() || !end || *end) Fail("option " + name + " expects numbers separated by commas, got '" + v + "'");
    out.push_back(x);
  }
  return out;
}

// --recall-k 1,5,10 (each >= 1), or the fallback when absent.
std::vector<size_t> RecallKs(const Args& a, std::vector<size_t> fallback) {
  if (!a.values.count("--recall-k")) return fallback;
  std::vector<size_t> out;
  for (double k : ToDoubles("--recall-k", a.values.at("--recall-k"))) {
    if (k < 1) Fail("--recall-k values must be >= 1");
    out.push_back(static_cast<size_t>(k));
  }
  return out;
}

di::DescriptorOptions DescriptorFrom(const Args& a) {
  di::DescriptorOptions d;
  if (a.values.count("--op")) {
    auto op = di::ParseDescriptorOp(a.values.at("--op"));
    FailIf(op.status());
    d.op = *op;
  }
  if (a.values.count("-L")) d.length = static_cast<int>(ToInt("-L", a.values.at("-L")));
  if (a.flags.count("--reference-compat")) d.mode = di::DescriptorMode::kReferenceCompat;
  FailIf(di::ValidateLength(d.op, d.length));
  return d;
}

int Describe(int argc, char** argv) {
  Args a = deltamap::cli::Parse(argc, argv, 2, "describe", {"--op", "-L"}, {"--reference-compat"});
  if (a.positional.size() != 2) Fail("describe needs IN.npy and OUT.npy");
  const di::DescriptorOptions d = DescriptorFrom(a);
  auto in = dc::ReadNpyFile(a.positional[0]);
  FailIf(in.status());
  auto seq = di::ComputeDescriptors(in->view(), d);
  FailIf(seq.status());
  FailIf(dc::WriteFile(a.positional[1], di::EncodeNpy(seq->vectors.view())));
  std::fprintf(
      stderr, "deltamap: %zu frames -> %zu %s descriptors, first centre frame %lld%s\n", in->rows(),
      seq->vectors.rows(), di::DescriptorOpName(d.op), static_cast<long long>(seq->first_centre),
      seq->fallback_frames ? (", " + std::to_string(seq->fallback_frames) + " zero-sum fallbacks").c_str() : "");
  return 0;
}

int Match(int argc, char** argv) {
  Args a = deltamap::cli::Parse(argc, argv, 2, "match",
                                {"--op", "-L", "--pca", "--seqmatch", "--min-pairs", "--index", "--checks",
                                 "--candidates", "--seqmatch-mode", "--sequence", "--lag", "--velocities", "--out"},
                                {"--reference-compat", "--causal", "--velocity", "--verbose", "--whiten", "--sparse"});
  if (a.positional.size() != 2) Fail("match needs REF.npy and QUERY.npy");
  dc::MatchOptions o;
  o.descriptor = DescriptorFrom(a);
  if (a.values.count("--pca")) o.pca_components = static_cast<int>(ToInt("--pca", a.values.at("--pca")));
  if (a.values.count("--seqmatch"))
    o.seqmatch.length = static_cast<int>(ToInt("--seqmatch", a.values.at("--seqmatch")));
  if (a.values.count("--min-pairs"))
    o.seqmatch.min_pairs = static_cast<int>(ToInt("--min-pairs", a.values.at("--min-pairs")));
  if (a.flags.count("--causal")) o.seqmatch.alignment = di::SeqAlignment::kCausal;
  if (a.flags.count("--velocity")) o.seqmatch.velocity_search = true;
  if (a.values.count("--velocities")) o.seqmatch.velocities = ToDoubles("--velocities", a.values.at("--velocities"));
  if (a.values.count("--index")) {
    auto t = di::ParseIndexType(a.values.at("--index"));
    FailIf(t.status());
    o.index.type = *t;
  }
  if (a.values.count("--checks")) o.index.checks = static_cast<int>(ToInt("--checks", a.values.at("--checks")));
  if (a.values.count("--candidates"))
    o.candidates = static_cast<int>(ToInt("--candidates", a.values.at("--candidates")));
  if (o.candidates < 1) Fail("--candidates must be >= 1");
  if (a.values.count("--seqmatch-mode")) {
    const std::string m = a.values.at("--seqmatch-mode");
    if (m == "auto")
      o.seq_mode = dc::MatchOptions::SeqMode::kAuto;
    else if (m == "full")
      o.seq_mode = dc::MatchOptions::SeqMode::kFull;
    else if (m == "candidates")
      o.seq_mode = dc::MatchOptions::SeqMode::kCandidates;
    else
      Fail("--seqmatch-mode must be auto, full or candidates");
  }
  if (a.values.count("--sequence")) {
    const std::string m = a.values.at("--sequence");
    if (m == "filter")
      o.sequence = dc::MatchOptions::Sequence::kFilter;
    else if (m != "seqmatch")
      Fail("--sequence must be seqmatch or filter");
  }
  if (a.values.count("--lag")) o.filter.lag = static_cast<int>(ToInt("--lag", a.values.at("--lag")));
  o.sparse = a.flags.count("--sparse") > 0;
  if (o.sparse && o.sequence != dc::MatchOptions::Sequence::kFilter) Fail("--sparse goes with --sequence filter");
  if (a.flags.count("--whiten")) {
    if (o.pca_components <= 0) Fail("--whiten needs --pca K");
    o.whiten = 3.0;
  }
  o.verbose = a.flags.count("--verbose") > 0;
  auto ref = dc::ReadNpyFile(a.positional[0]);
  FailIf(ref.status());
  auto qry = dc::ReadNpyFile(a.positional[1]);
  FailIf(qry.status());
  const size_t ref_rows = ref->rows(), ref_dim = ref->dim(), qry_rows = qry->rows(), qry_dim = qry->dim();
  auto rep = dc::MatchTraverses(std::move(ref).value(), std::move(qry).value(), o);
  FailIf(rep.status());
  const std::string csv = dc::MatchesToCsv(rep->rows);
  if (a.values.count("--out"))
    FailIf(dc::WriteFile(a.values.at("--out"), csv));
  else
    std::fwrite(csv.data(), 1, csv.size(), stdout);
  if (o.verbose) {
    std::fprintf(stderr,
                 "deltamap: %zu x %zu vs %zu x %zu, index %s; descriptors %.3fs, pca %.3fs (explained %.3f), "
                 "search %.3fs, seqmatch %.3fs\n",
                 ref_rows, ref_dim, qry_rows, qry_dim, rep->index_description.c_str(), rep->seconds_descriptors,
                 rep->seconds_pca, rep->explained_variance, rep->seconds_search, rep->seconds_seqmatch);
  }
  return 0;
}

int Eval(int argc, char** argv) {
  Args a = deltamap::cli::Parse(
      argc, argv, 2, "eval",
      {"--radius", "--recall-k", "--ref-positions", "--query-positions", "--pr-csv", "--pr-svg", "--stress"},
      {"--by-ratio", "--json"});
  if (a.positional.size() != 1) Fail("eval needs one matches.csv or answers file");
  dc::EvalOptions o;
  if (a.values.count("--radius")) o.radii = ToDoubles("--radius", a.values.at("--radius"));
  o.recall_k = RecallKs(a, o.recall_k);
  if (a.values.count("--ref-positions")) o.ref_positions = a.values.at("--ref-positions");
  if (a.values.count("--query-positions")) o.query_positions = a.values.at("--query-positions");
  if (a.values.count("--pr-csv")) o.pr_csv = a.values.at("--pr-csv");
  if (a.values.count("--pr-svg")) o.pr_svg = a.values.at("--pr-svg");
  o.threshold_by_ratio = a.flags.count("--by-ratio") > 0;
  o.json = a.flags.count("--json") > 0;
  if (a.values.count("--stress")) o.stress = a.values.at("--stress");
  if (o.json && !o.stress.empty()) Fail("--stress prints text; drop --json");
  auto text = dc::ReadFile(a.positional[0]);
  FailIf(text.status());
  if (dc::LooksLikeAnswers(*text)) {
    auto recs = dc::ParseAnswers(*text, o.threshold_by_ratio);
    if (!recs.ok()) Fail(a.positional[0] + ": " + recs.status().message());
    FailIf(dc::RunEvalRecords(*recs, o, std::cout));
  } else {
    FailIf(dc::RunEval(a.positional[0], o, std::cout));
  }
  return 0;
}

int Calibrate(int argc, char** argv) {
  Args a = deltamap::cli::Parse(argc, argv, 2, "calibrate",
                                {"--radius", "--ref-positions", "--query-positions", "--precision"}, {});
  if (a.positional.size() != 1) Fail("calibrate needs one answers file (stream --answers)");
  const double radius = a.values.count("--radius") ? ToDoubles("--radius", a.values.at("--radius")).at(0) : 1.0;
  const double precision =
      a.values.count("--precision") ? ToDoubles("--precision", a.values.at("--precision")).at(0) : 0.99;
  if (!(precision > 0 && precision <= 1)) Fail("--precision must be in (0, 1]");
  auto gt = dc::LoadGroundTruth(a.values.count("--ref-positions") ? a.values.at("--ref-positions") : "",
                                a.values.count("--query-positions") ? a.values.at("--query-positions") : "");
  FailIf(gt.status());
  auto text = dc::ReadFile(a.positional[0]);
  FailIf(text.status());
  auto recs = dc::ParseAnswersByConfidence(*text);
  if (!recs.ok()) Fail(a.positional[0] + ": " + recs.status().message());
  const di::Calibration c = di::Calibrate(*recs, *gt, radius, precision);
  if (!c.reached) {
    std::printf("{\"precision\": %.4f, \"reached\": false, \"answers\": %zu}\n", precision, c.total);
    std::fprintf(stderr, "deltamap: no confidence threshold reaches precision %.4f on this run\n", precision);
    return 1;
  }
  std::printf(
      "{\"precision\": %.4f, \"reached\": true, \"min_confidence\": %.6f, \"precision_at_threshold\": %.4f, "
      "\"recall\": %.4f, \"accepted\": %zu, \"answers\": %zu}\n",
      precision, 1.0 - c.threshold, c.precision, c.recall, c.accepted, c.total);
  std::fprintf(stderr,
               "deltamap: min_confidence %.6f accepts %zu of %zu answers at precision %.4f, keeping %.4f of the "
               "correct ones (radius %g)\n",
               1.0 - c.threshold, c.accepted, c.total, c.precision, c.recall, radius);
  return 0;
}

// ---- online commands ----

std::unique_ptr<dc::HttpClient> Connect(const Args& a) {
  const char* env_server = std::getenv("DELTAMAP_SERVER");
  const char* env_key = std::getenv("DELTAMAP_API_KEY");
  const std::string server = a.values.count("--server") ? a.values.at("--server")
                             : env_server               ? env_server
                                                        : "http://127.0.0.1:8080";
  const std::string key = a.values.count("--key") ? a.values.at("--key") : env_key ? env_key : "";
  auto c = dc::HttpClient::Create(server, key);
  FailIf(c.status());
  return std::move(c).value();
}

dc::Terminal Term() {
  dc::Terminal t;
  t.progress = isatty(STDERR_FILENO) != 0;
  return t;
}

// The map config the flags describe (--op, -L, --pca, --seqmatch, --index),
// for `maps create`, `upload --create` and `store create`.
deltamap::api::MapConfig MapConfigFromFlags(const Args& a, long dim) {
  deltamap::api::MapConfig cfg;
  if (dim < 0 || dim > 65536) Fail("--dim must be in [1, 65536]");
  cfg.dim = static_cast<uint32_t>(dim);
  if (a.values.count("--op")) {
    auto op = di::ParseDescriptorOp(a.values.at("--op"));
    FailIf(op.status());
    cfg.descriptor = *op;
  }
  if (a.values.count("-L")) cfg.delta_length = static_cast<int>(ToInt("-L", a.values.at("-L")));
  if (a.values.count("--pca")) cfg.pca_components = static_cast<int>(ToInt("--pca", a.values.at("--pca")));
  if (a.values.count("--seqmatch"))
    cfg.seqmatch_length = static_cast<int>(ToInt("--seqmatch", a.values.at("--seqmatch")));
  if (a.values.count("--index")) {
    auto c = deltamap::api::ParseIndexChoice(a.values.at("--index"));
    FailIf(c.status());
    cfg.index = *c;
  }
  if (a.values.count("--sequence")) {
    auto m = deltamap::api::ParseSequenceMethod(a.values.at("--sequence"));
    FailIf(m.status());
    cfg.sequence = *m;
  }
  cfg.whiten = a.flags.count("--whiten") > 0;
  return cfg;
}

size_t PositiveOr(const Args& a, const std::string& name, size_t fallback) {
  if (!a.values.count(name)) return fallback;
  const long n = ToInt(name, a.values.at(name));
  if (n < 1) Fail(name + " must be >= 1");
  return static_cast<size_t>(n);
}

const std::vector<std::string> kConn = {"--server", "--key"};
std::vector<std::string> With(std::vector<std::string> v) {
  v.insert(v.end(), kConn.begin(), kConn.end());
  return v;
}

int Maps(int argc, char** argv) {
  Args a = deltamap::cli::Parse(argc, argv, 2, "maps",
                                With({"--dim", "--op", "-L", "--pca", "--seqmatch", "--index", "--sequence"}),
                                {"--json", "--whiten"});
  auto c = Connect(a);
  const std::string sub = a.positional.empty() ? "list" : a.positional[0];
  if (sub == "list") {
    FailIf(dc::MapsList(*c, a.flags.count("--json") > 0, std::cout));
  } else if (sub == "status" && a.positional.size() == 2) {
    FailIf(dc::MapsStatus(*c, a.positional[1], std::cout));
  } else if (sub == "create" && a.positional.size() == 2) {
    if (!a.values.count("--dim")) Fail("maps create needs --dim D");
    FailIf(dc::MapsCreate(*c, a.positional[1], MapConfigFromFlags(a, ToInt("--dim", a.values.at("--dim"))), std::cout));
  } else if (sub == "delete" && a.positional.size() == 2) {
    FailIf(dc::MapsDelete(*c, a.positional[1], std::cout));
  } else {
    Fail("usage: deltamap maps [list|status MAP|create MAP --dim D ...|delete MAP]");
  }
  return 0;
}

int Upload(int argc, char** argv) {
  Args a = deltamap::cli::Parse(
      argc, argv, 2, "upload",
      With({"--chunk-frames", "--positions", "--op", "-L", "--pca", "--seqmatch", "--index", "--sequence",
            "--min-replicas", "--failover-seconds"}),
      {"--no-wait", "--create", "--whiten"});
  if (a.positional.size() != 3) Fail("usage: deltamap upload MAP TRAVERSE frames.npy [options]");
  auto c = Connect(a);
  dc::UploadOptions o;
  o.chunk_frames = PositiveOr(a, "--chunk-frames", o.chunk_frames);
  if (a.values.count("--positions")) o.positions = a.values.at("--positions");
  o.wait = !a.flags.count("--no-wait");
  if (a.values.count("--min-replicas")) o.min_replicas = static_cast<uint32_t>(ToInt("--min-replicas", a.values.at("--min-replicas")));
  if (a.values.count("--failover-seconds")) o.failover_s = ToInt("--failover-seconds", a.values.at("--failover-seconds"));
  if (a.flags.count("--create")) o.create = MapConfigFromFlags(a, 0);  // dim from the file
  auto r = dc::Upload(*c, a.positional[0], a.positional[1], a.positional[2], o, Term());
  FailIf(r.status());
  std::printf(
      "{\"map\": \"%s\", \"traverse\": \"%s\", \"frames\": %llu, \"resumed_from\": %llu, "
      "\"chunks_sent\": %llu, \"upload_seconds\": %.3f, \"build_seconds\": %.3f, \"state\": \"%s\", "
      "\"generation\": %llu, \"replicas\": %u, \"resumptions\": %u}\n",
      a.positional[0].c_str(), a.positional[1].c_str(), static_cast<unsigned long long>(r->frames),
      static_cast<unsigned long long>(r->resumed_from), static_cast<unsigned long long>(r->chunks_sent), r->upload_s,
      r->build_s, r->state.c_str(), static_cast<unsigned long long>(r->generation), r->replicas, r->resumptions);
  return 0;
}

int Stream(int argc, char** argv) {
  Args a = deltamap::cli::Parse(argc, argv, 2, "stream", With({"--batch", "--fps", "--session-json", "--answers"}),
                                {"--quiet", "--no-reopen"});
  if (a.positional.size() != 2) Fail("usage: deltamap stream MAP query.npy [options]");
  auto c = Connect(a);
  dc::StreamOptions o;
  o.batch = PositiveOr(a, "--batch", o.batch);
  if (a.values.count("--fps")) o.fps = ToDoubles("--fps", a.values.at("--fps"))[0];
  if (a.values.count("--session-json")) o.session_json = a.values.at("--session-json");
  if (a.values.count("--answers")) o.answers_path = a.values.at("--answers");
  o.print = !a.flags.count("--quiet");
  o.reopen = !a.flags.count("--no-reopen");
  auto r = dc::Stream(*c, a.positional[0], a.positional[1], o, std::cout, Term());
  FailIf(r.status());
  std::fprintf(
      stderr, "deltamap: session %s: %llu frames, %llu matched, %.2f s (%.0f frames/s), %llu retries, %llu reopens\n",
      r->session_id.c_str(), static_cast<unsigned long long>(r->frames), static_cast<unsigned long long>(r->matched),
      r->seconds, static_cast<double>(r->frames) / std::max(r->seconds, 1e-9),
      static_cast<unsigned long long>(r->retries), static_cast<unsigned long long>(r->reopens));
  return 0;
}

int Report(int argc, char** argv) {
  Args a = deltamap::cli::Parse(
      argc, argv, 2, "eval --report",
      With({"--report", "--reference", "--query", "-L", "--seqmatch", "--pca", "--radius", "--recall-k", "--pca-sweep",
            "--ref-positions", "--query-positions", "--batch", "--title", "--prefix"}),
      {"--keep-maps", "--no-stress"});
  dc::ReportOptions o;
  o.dir = a.values.at("--report");
  if (!a.values.count("--reference") || !a.values.count("--query")) Fail("eval --report needs --reference and --query");
  o.reference = a.values.at("--reference");
  o.query = a.values.at("--query");
  if (a.values.count("-L")) o.delta_length = static_cast<int>(ToInt("-L", a.values.at("-L")));
  if (a.values.count("--seqmatch"))
    o.seqmatch_length = static_cast<int>(ToInt("--seqmatch", a.values.at("--seqmatch")));
  if (a.values.count("--pca")) o.pca_components = static_cast<int>(ToInt("--pca", a.values.at("--pca")));
  if (a.values.count("--radius")) o.radius = ToDoubles("--radius", a.values.at("--radius"))[0];
  o.recall_k = RecallKs(a, o.recall_k);
  if (a.values.count("--pca-sweep")) {
    o.pca_sweep.clear();
    const std::string v = a.values.at("--pca-sweep");
    if (v != "none") {
      for (const std::string& t : SplitCommas(v)) {
        o.pca_sweep.push_back(t == "full" ? 0 : static_cast<int>(ToInt("--pca-sweep", t)));
      }
    }
  }
  if (a.values.count("--ref-positions")) o.ref_positions = a.values.at("--ref-positions");
  if (a.values.count("--query-positions")) o.query_positions = a.values.at("--query-positions");
  o.stream_batch = PositiveOr(a, "--batch", o.stream_batch);
  if (a.values.count("--title")) o.title = a.values.at("--title");
  if (a.values.count("--prefix")) o.prefix = a.values.at("--prefix");
  o.keep_maps = a.flags.count("--keep-maps") > 0;
  o.stress = a.flags.count("--no-stress") == 0;
  std::ostringstream cmd;
  cmd << "deltamap";
  for (int i = 1; i < argc; ++i) {
    const std::string s = argv[i];
    if (s == "--key") {  // never record a secret
      ++i;
      continue;
    }
    cmd << " " << (s.find(' ') != std::string::npos ? "'" + s + "'" : s);
  }
  o.command = cmd.str();
  auto c = Connect(a);
  auto r = dc::RunReport(*c, o, Term());
  FailIf(r.status());
  for (const auto& row : r->rows) std::printf("%-60s top-1 %.4f  R@100P %.4f\n", row.name.c_str(), row.top1, row.r100p);
  std::fprintf(stderr, "deltamap: report written to %s/report.md\n", o.dir.c_str());
  return 0;
}

int Resample(int argc, char** argv) {
  Args a = deltamap::cli::Parse(argc, argv, 3, "synth resample",
                                {"--kind", "--out-dir", "--seed", "--ratio", "--ratio-range", "--stops-per-1000"}, {});
  if (a.positional.size() != 1 || !a.values.count("--out-dir")) Fail("synth resample needs IN.npy and --out-dir DIR");
  di::StressOptions o;
  if (a.values.count("--kind")) {
    auto k = di::ParseStressKind(a.values.at("--kind"));
    FailIf(k.status());
    o.kind = *k;
  }
  if (a.values.count("--seed")) o.seed = static_cast<uint64_t>(ToInt("--seed", a.values.at("--seed")));
  if (a.values.count("--ratio")) o.ratio = ToDoubles("--ratio", a.values.at("--ratio")).at(0);
  if (a.values.count("--ratio-range")) {
    auto v = ToDoubles("--ratio-range", a.values.at("--ratio-range"));
    if (v.size() != 2) Fail("--ratio-range takes MIN,MAX");
    o.ratio_min = v[0];
    o.ratio_max = v[1];
  }
  if (a.values.count("--stops-per-1000"))
    o.stops_per_1000 = ToDoubles("--stops-per-1000", a.values.at("--stops-per-1000")).at(0);
  std::string summary;
  FailIf(dc::WriteStressStream(a.positional[0], o, a.values.at("--out-dir"), &summary));
  std::fprintf(stderr, "%s\n", summary.c_str());
  return 0;
}

int Synth(int argc, char** argv) {
  if (argc > 2 && std::string(argv[2]) == "resample") return Resample(argc, argv);
  Args a = deltamap::cli::Parse(
      argc, argv, 2, "synth",
      {"--out-dir", "--frames", "--dim", "--seed", "--speed", "--offset", "--noise", "--correlation"}, {});
  if (!a.values.count("--out-dir")) Fail("synth needs --out-dir DIR");
  di::SyntheticOptions o;
  if (a.values.count("--frames")) o.reference_frames = static_cast<size_t>(ToInt("--frames", a.values.at("--frames")));
  if (a.values.count("--dim")) o.dim = static_cast<size_t>(ToInt("--dim", a.values.at("--dim")));
  if (a.values.count("--seed")) o.seed = static_cast<uint64_t>(ToInt("--seed", a.values.at("--seed")));
  if (a.values.count("--speed")) {
    auto v = ToDoubles("--speed", a.values.at("--speed"));
    if (v.size() != 2 || v[0] <= 0 || v[1] < v[0]) Fail("--speed takes MIN,MAX with 0 < MIN <= MAX");
    o.speed_min = v[0];
    o.speed_max = v[1];
  }
  auto real = [&](const char* k, double* v) {
    if (a.values.count(k)) *v = ToDoubles(k, a.values.at(k)).at(0);
  };
  real("--offset", &o.offset);
  real("--noise", &o.query_noise);
  real("--correlation", &o.correlation);
  if (o.reference_frames < 32 || o.dim < 2) Fail("synth needs --frames >= 32 and --dim >= 2");
  const di::SyntheticPair p = di::MakeSyntheticPair(o);
  const std::string d = a.values.at("--out-dir");
  FailIf(dc::MakeDirs(d));
  FailIf(dc::WriteFile(d + "/ref.npy", di::EncodeNpy(p.reference.view())));
  FailIf(dc::WriteFile(d + "/query.npy", di::EncodeNpy(p.query.view())));
  FailIf(dc::WriteFile(d + "/ref_positions.npy", di::EncodeNpyDoubles(p.reference_xy, p.reference.rows(), 2)));
  FailIf(dc::WriteFile(d + "/query_positions.npy", di::EncodeNpyDoubles(p.query_xy, p.query.rows(), 2)));
  std::fprintf(stderr, "deltamap: wrote %zu reference and %zu query frames of dim %zu to %s\n", p.reference.rows(),
               p.query.rows(), o.dim, d.c_str());
  return 0;
}

int Convert(int argc, char** argv) {
  Args a = deltamap::cli::Parse(argc, argv, 2, "convert", {"--size", "--patch-norm", "--list"}, {});
  if (a.positional.size() != 2) Fail("convert needs IMAGE_DIR OUT.npy");
  dc::ConvertOptions o;
  if (a.values.count("--size")) {
    const std::string v = a.values.at("--size");
    const size_t x = v.find('x');
    if (x == std::string::npos) Fail("--size takes WxH, e.g. 64x32");
    o.width = static_cast<int>(ToInt("--size", v.substr(0, x)));
    o.height = static_cast<int>(ToInt("--size", v.substr(x + 1)));
  }
  if (a.values.count("--patch-norm")) o.patch = static_cast<int>(ToInt("--patch-norm", a.values.at("--patch-norm")));
  if (a.values.count("--list")) o.list_path = a.values.at("--list");
  uint64_t rows = 0;
  FailIf(dc::ConvertImages(a.positional[0], a.positional[1], o, &rows));
  std::fprintf(stderr, "deltamap: %llu images of %s -> %s (%llu x %d, %s)\n", static_cast<unsigned long long>(rows),
               a.positional[0].c_str(), a.positional[1].c_str(), static_cast<unsigned long long>(rows),
               o.width * o.height, o.patch > 0 ? "float32, patch-normalised" : "uint8");
  return 0;
}

int Slice(int argc, char** argv) {
  Args a = deltamap::cli::Parse(argc, argv, 2, "slice", {}, {});
  if (a.positional.size() != 4) Fail("slice needs IN.npy START COUNT OUT.npy");
  const long start = ToInt("START", a.positional[1]), count = ToInt("COUNT", a.positional[2]);
  if (start < 0 || count < 1) Fail("slice needs START >= 0 and COUNT >= 1");
  uint64_t written = 0;
  FailIf(dc::SliceNpy(a.positional[0], static_cast<uint64_t>(start), static_cast<uint64_t>(count), a.positional[3],
                      &written));
  std::fprintf(stderr, "deltamap: wrote rows %lld..%lld of %s to %s\n", static_cast<long long>(start),
               static_cast<long long>(start) + static_cast<long long>(written) - 1, a.positional[0].c_str(),
               a.positional[3].c_str());
  return 0;
}

int Store(int argc, char** argv) {
  if (argc < 3) Fail("store needs a command (create, ingest, positions, status, delete, backup, restore, match)");
  const std::string sub = argv[2];
  Args a = deltamap::cli::Parse(argc, argv, 3, "store " + sub,
                                {"--data-dir", "--dim", "--op", "-L", "--pca", "--seqmatch", "--index", "--chunk",
                                 "--candidates", "--out", "--id"},
                                {"--causal"});
  const std::string dir = a.values.count("--data-dir") ? a.values.at("--data-dir") : "";
  if (dir.empty()) Fail("store " + sub + " needs --data-dir DIR");
  auto need = [&](size_t n, const char* what) {
    if (a.positional.size() != n) Fail("store " + sub + " needs " + what);
  };
  if (sub == "create") {
    need(1, "MAP");
    if (!a.values.count("--dim")) Fail("store create needs --dim D");
    const deltamap::api::MapConfig cfg = MapConfigFromFlags(a, ToInt("--dim", a.values.at("--dim")));
    FailIf(dc::StoreCreate(dir, a.positional[0], cfg, std::cout));
  } else if (sub == "ingest") {
    need(3, "MAP TRAVERSE frames.npy");
    const size_t chunk =
        a.values.count("--chunk") ? static_cast<size_t>(ToInt("--chunk", a.values.at("--chunk"))) : 4096;
    FailIf(dc::StoreIngest(dir, a.positional[0], a.positional[1], a.positional[2], chunk, std::cout));
  } else if (sub == "positions") {
    need(3, "MAP TRAVERSE positions.npy");
    FailIf(dc::StorePositions(dir, a.positional[0], a.positional[1], a.positional[2], std::cout));
  } else if (sub == "frame-ids") {
    need(3, "MAP TRAVERSE ids.npy");
    FailIf(dc::StoreFrameIds(dir, a.positional[0], a.positional[1], a.positional[2], std::cout));
  } else if (sub == "status") {
    if (a.positional.size() > 1) Fail("store status takes at most one MAP");
    FailIf(dc::StoreStatus(dir, a.positional.empty() ? "" : a.positional[0], std::cout));
  } else if (sub == "delete") {
    if (a.positional.empty() || a.positional.size() > 2) Fail("store delete needs MAP [TRAVERSE]");
    FailIf(dc::StoreDelete(dir, a.positional[0], a.positional.size() > 1 ? a.positional[1] : "", std::cout));
  } else if (sub == "backup") {
    need(1, "OUT_DIR");
    FailIf(dc::StoreBackup(dir, a.positional[0], std::cout));
  } else if (sub == "restore") {
    need(1, "BACKUP_DIR");
    const uint64_t id = a.values.count("--id") ? static_cast<uint64_t>(ToInt("--id", a.values.at("--id"))) : 0;
    FailIf(dc::StoreRestore(a.positional[0], id, dir, std::cout));
  } else if (sub == "match") {
    need(2, "MAP query.npy");
    deltamap::api::MatchParams p;
    if (a.values.count("--seqmatch"))
      p.seqmatch_length = static_cast<int>(ToInt("--seqmatch", a.values.at("--seqmatch")));
    if (a.values.count("--candidates"))
      p.candidates = static_cast<int>(ToInt("--candidates", a.values.at("--candidates")));
    p.causal = a.flags.count("--causal") > 0;
    FailIf(dc::StoreMatch(dir, a.positional[0], a.positional[1], p, a.values.count("--out") ? a.values.at("--out") : "",
                          std::cout));
  } else {
    Fail("unknown store command '" + sub + "'");
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h" || std::string(argv[1]) == "help") {
    std::fputs(kUsage, argc < 2 ? stderr : stdout);
    return argc < 2 ? 2 : 0;
  }
  const std::string cmd = argv[1];
  if (cmd == "describe") return Describe(argc, argv);
  if (cmd == "match") return Match(argc, argv);
  if (cmd == "calibrate") return Calibrate(argc, argv);
  if (cmd == "eval") {
    for (int i = 2; i < argc; ++i) {
      if (std::string(argv[i]) == "--report" || std::string(argv[i]).rfind("--report=", 0) == 0)
        return Report(argc, argv);
    }
    return Eval(argc, argv);
  }
  if (cmd == "maps") return Maps(argc, argv);
  if (cmd == "upload") return Upload(argc, argv);
  if (cmd == "stream") return Stream(argc, argv);
  if (cmd == "synth") return Synth(argc, argv);
  if (cmd == "slice") return Slice(argc, argv);
  if (cmd == "convert") return Convert(argc, argv);
  if (cmd == "store") return Store(argc, argv);
  Fail("unknown command '" + cmd + "' (see deltamap --help)");
}
