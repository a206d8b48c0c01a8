// The online `deltamap` commands (maps, upload, stream, eval answers,
// eval --report) against a real deltamapd process on 127.0.0.1:0.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <csignal>

#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>

#include <nlohmann/json.hpp>

#include "../testing/server_process.h"
#include "../testing/shell.h"
#include "../testing/temp_dir.h"
#include "deltamap/clients/http_client.h"
#include "deltamap/clients/offline.h"
#include "deltamap/clients/online.h"
#include "deltamap/index/eval.h"

namespace {

namespace fs = std::filesystem;
namespace dc = deltamap::clients;
namespace di = deltamap::index;

std::pair<int, std::string> Sh(const std::string& cmd) {
  auto r = deltamap::testing::RunShell(cmd);
  return {r.code, r.out};
}

std::string Slurp(const fs::path& p) {
  auto r = dc::ReadFile(p.string());
  return r.ok() ? *r : "";
}

class OnlineCliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server_ = std::make_unique<deltamap::testing::ServerProcess>(DELTAMAP_SERVER_BIN, dir_.string());
    ASSERT_GT(server_->port(), 0) << Slurp(server_->log_path());
    auto s = Sh(B() + " synth --out-dir " + dir_.string() + " --frames 1200 --dim 32");
    ASSERT_EQ(s.first, 0) << s.second;
  }
  void TearDown() override { server_.reset(); }
  std::string B() const { return std::string(DELTAMAP_CLI); }
  std::string C(const std::string& args) const { return B() + " " + args + " --server " + server_->url(); }
  std::string P(const std::string& f) const { return (dir_ / f).string(); }
  // Successful chunk requests the server has counted (its own metric).
  double ChunkRequests() {
    auto c = dc::HttpClient::Create(server_->url());
    auto r = (*c)->Request("GET", "/metrics");
    const std::string key =
        "deltamap_http_requests_total{code=\"200\",method=\"POST\",route=\"/v1/maps/{map}/traverses/{traverse}/"
        "chunks\"} ";
    const size_t p = r->body.find(key);
    return p == std::string::npos ? 0 : std::atof(r->body.c_str() + p + key.size());
  }
  deltamap::testing::TempDir tmp_{"deltamap_online_cli"};
  const fs::path& dir_ = tmp_.root();
  std::unique_ptr<deltamap::testing::ServerProcess> server_;
};

TEST_F(OnlineCliTest, KilledUploadResumesWithoutResendingThenStreamsAndEvaluates) {
  // A real kill (SIGKILL) of an uploading process after 3 of 12 chunks:
  // a child runs the CLI's upload with a hook that kills it there.
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    auto c = dc::HttpClient::Create(server_->url());
    if (!c.ok()) _exit(3);
    dc::UploadOptions o;
    o.chunk_frames = 100;
    deltamap::api::MapConfig cfg;
    cfg.delta_length = 8;
    cfg.pca_components = 0;
    o.create = cfg;
    o.after_chunk = [](uint64_t sent) {
      if (sent == 3) std::raise(SIGKILL);
    };
    (void)dc::Upload(**c, "m", "ref", P("ref.npy"), o, dc::Terminal{});
    _exit(0);  // not reached: the hook kills the upload first
  }
  int wstatus = 0;
  ASSERT_EQ(waitpid(child, &wstatus, 0), child);
  ASSERT_TRUE(WIFSIGNALED(wstatus) && WTERMSIG(wstatus) == SIGKILL) << "the upload was not killed: " << wstatus;
  auto st = Sh(C("maps status m"));
  ASSERT_EQ(st.first, 0) << st.second;
  EXPECT_NE(st.second.find("\"contiguous_frames\": 300"), std::string::npos) << st.second;
  EXPECT_EQ(ChunkRequests(), 3);
  auto up = Sh(C("upload m ref " + P("ref.npy") + " --chunk-frames 100 --positions " + P("ref_positions.npy")));
  ASSERT_EQ(up.first, 0) << up.second;
  EXPECT_NE(up.second.find("resuming upload of m/ref at frame 300 of 1200"), std::string::npos) << up.second;
  EXPECT_NE(up.second.find("\"resumed_from\": 300, \"chunks_sent\": 9"), std::string::npos) << up.second;
  EXPECT_NE(up.second.find("\"state\": \"ready\""), std::string::npos) << up.second;
  EXPECT_EQ(ChunkRequests(), 12) << "committed chunks were sent again";
  // Piped: no progress bar in the output.
  EXPECT_EQ(up.second.find('\r'), std::string::npos);
  // Uploading the same traverse again is refused with a hint.
  auto again = Sh(C("upload m ref " + P("ref.npy")));
  EXPECT_NE(again.first, 0);
  EXPECT_NE(again.second.find("already committed"), std::string::npos) << again.second;

  auto maps = Sh(C("maps"));
  ASSERT_EQ(maps.first, 0) << maps.second;
  EXPECT_EQ(maps.second.rfind("m\tready\t", 0), 0u) << maps.second;

  // Stream the query in batches of 7 (the map's default method, the filter);
  // one line per frame, plus one per revision (marked), answers saved.
  auto stream = Sh(C("stream m " + P("query.npy") + " --batch 7 --answers " + P("answers.jsonl")));
  ASSERT_EQ(stream.first, 0) << stream.second;
  size_t lines = 0, matched = 0, revised = 0;
  std::istringstream in(stream.second);
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("deltamap:", 0) == 0) continue;
    const bool rev = line.size() > 8 && line.compare(line.size() - 8, 8, "\trevised") == 0;
    revised += rev;
    if (rev) continue;
    ++lines;
    matched += line.find("\tmatched\t") != std::string::npos;
  }
  const auto q = dc::ReadNpyFile(P("query.npy"));
  ASSERT_TRUE(q.ok());
  EXPECT_EQ(lines, q->rows());
  EXPECT_GT(revised, q->rows() / 2);  // lag 3: every centre past the first few is revised once
  EXPECT_GT(matched, q->rows() * 9 / 10);
  // eval computes the metrics from the saved answers.
  auto ev = Sh(B() + " eval " + P("answers.jsonl") + " --radius 10 --ref-positions " + P("ref_positions.npy") +
               " --query-positions " + P("query_positions.npy") + " --json");
  ASSERT_EQ(ev.first, 0) << ev.second;
  const size_t t = ev.second.find("\"top1\": ");
  ASSERT_NE(t, std::string::npos) << ev.second;
  EXPECT_GT(std::atof(ev.second.c_str() + t + 8), 0.9) << ev.second;

  // --fps paces the replay like a camera: ~1,200 frames at 2,000 frames/s take >= 0.55 s.
  const auto t0 = std::chrono::steady_clock::now();
  auto paced = Sh(C("stream m " + P("query.npy") + " --batch 10 --fps 2000 --quiet"));
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_EQ(paced.first, 0) << paced.second;
  EXPECT_GE(secs, static_cast<double>(q->rows() - 10) / 2000.0) << paced.second;

  auto del = Sh(C("maps delete m"));
  ASSERT_EQ(del.first, 0) << del.second;
  auto gone = Sh(C("maps status m"));
  EXPECT_NE(gone.first, 0);
  EXPECT_NE(gone.second.find("does not exist"), std::string::npos) << gone.second;
  auto down = Sh(B() + " maps --server http://127.0.0.1:1");
  EXPECT_NE(down.first, 0);
  EXPECT_NE(down.second.find("cannot connect"), std::string::npos) << down.second;
}

TEST_F(OnlineCliTest, AStreamWhoseSessionIsLostReopensItAndKeepsItsNumbering) {
  ASSERT_EQ(Sh(C("upload m ref " + P("ref.npy") + " --create -L 8 --pca 16")).first, 0);
  auto c = std::move(dc::HttpClient::Create(server_->url())).value();
  // A second client ends the vehicle's session while it streams, as a node
  // restart would: the next batch answers 404.
  std::atomic<bool> deleted{false};
  std::thread killer([&] {
    auto k = std::move(dc::HttpClient::Create(server_->url())).value();
    for (int i = 0; i < 400 && !deleted; ++i) {
      auto r = k->Request("GET", "/v1/sessions");
      const auto j = nlohmann::json::parse(r.ok() ? r->body : "{}", nullptr, false);
      if (j.contains("sessions") && !j["sessions"].empty() && j["sessions"][0].value("next_seq", 0) >= 100) {
        deleted =
            k->Request("DELETE", "/v1/sessions/" + j["sessions"][0]["session_id"].get<std::string>())->status == 200;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  });
  dc::StreamOptions o;
  o.fps = 300;
  o.print = false;
  std::string answers;
  o.answers = &answers;
  std::ostringstream log;
  o.log = &log;
  auto r = dc::Stream(*c, "m", P("query.npy"), o, std::cout, dc::Terminal{});
  killer.join();
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  ASSERT_TRUE(deleted);
  EXPECT_EQ(r->reopens, 1u);
  EXPECT_NE(log.str().find("answered 404; reopened as m~"), std::string::npos) << log.str();
  // Every frame answered once, in the stream's numbering, across both sessions.
  std::vector<uint64_t> seqs;
  std::istringstream lines(answers);
  for (std::string line; std::getline(lines, line);) {
    const nlohmann::json answer = nlohmann::json::parse(line);
    for (const auto& f : answer["frames"]) {
      if (!f.value("revised", false)) seqs.push_back(f["seq"].get<uint64_t>());
    }
  }
  ASSERT_EQ(seqs.size(), r->frames);
  for (size_t i = 0; i < seqs.size(); ++i) ASSERT_EQ(seqs[i], i);
  EXPECT_GT(r->matched, r->frames * 8 / 10);
  // The stream closed the session it ended on.
  auto open = c->Request("GET", "/v1/sessions");
  EXPECT_TRUE(open.ok() && nlohmann::json::parse(open->body)["sessions"].empty());
}

TEST_F(OnlineCliTest, ProgressIsDrawnOnATerminalOnly) {
  // `script` gives the command a pseudo-terminal.
  if (Sh("command -v script").first != 0) GTEST_SKIP() << "script(1) not installed";
  auto tty =
      Sh("script -qec \"" + C("upload m ref " + P("ref.npy") + " --create --pca 8 --chunk-frames 50") + "\" /dev/null");
  ASSERT_EQ(tty.first, 0) << tty.second;
  EXPECT_NE(tty.second.find("frames/s"), std::string::npos) << tty.second;
  EXPECT_NE(tty.second.find("ETA"), std::string::npos) << tty.second;
  EXPECT_NE(tty.second.find("1200/1200 frames"), std::string::npos) << tty.second;
  EXPECT_NE(tty.second.find('\r'), std::string::npos);
}

// Parses "| name | n | v1 | v2 | ... |" rows of report.md by name.
std::vector<double> TableRow(const std::string& md, const std::string& name) {
  std::vector<double> out;
  const std::string key = "| " + name + " | ";
  const size_t p = md.find(key);
  if (p == std::string::npos) return out;
  std::istringstream row(md.substr(p + key.size(), md.find('\n', p) - p - key.size()));
  for (std::string cell; std::getline(row, cell, '|');) {
    if (cell.find_first_not_of(' ') != std::string::npos) out.push_back(std::atof(cell.c_str()));
  }
  return out;
}

// With frame-identity ground truth the report adds the query's stress
// streams: each kind's files beside it, its rows in report.md and
// results.json, sized and scored against those files' ground truth.
TEST_F(OnlineCliTest, ReportAddsTheStressStreamsOfAFrameAlignedQuery) {
  fs::create_directories(dir_ / "aligned");
  auto s = Sh(B() + " synth --out-dir " + P("aligned") + " --frames 1000 --dim 32 --speed 1,1");
  ASSERT_EQ(s.first, 0) << s.second;
  auto rep = Sh(C("eval --report " + P("srep") + " --reference " + P("aligned/ref.npy") + " --query " +
                  P("aligned/query.npy") + " -L 8 --seqmatch 10 --pca-sweep none --batch 25"));
  ASSERT_EQ(rep.first, 0) << rep.second;
  const std::string md = Slurp(dir_ / "srep" / "report.md");
  EXPECT_NE(md.find("**Stress streams**"), std::string::npos) << md;
  const auto res = nlohmann::json::parse(Slurp(dir_ / "srep" / "results.json"), nullptr, false);
  ASSERT_TRUE(res.is_object());
  ASSERT_EQ(res["stress"].size(), 3u) << res.dump();
  for (const auto& row : res["stress"]) {
    const std::string kind = row["kind"];
    const fs::path d = dir_ / "srep" / ("stress-" + kind);
    for (const char* f : {"query_positions.npy", "ref_positions.npy", "stress.json"})
      EXPECT_TRUE(fs::exists(d / f)) << d / f;
    EXPECT_FALSE(fs::exists(d / "query.npy")) << "the stream's frames are the query's data: not kept";
    const auto sj = nlohmann::json::parse(Slurp(d / "stress.json"), nullptr, false);
    ASSERT_TRUE(sj.is_object()) << Slurp(d / "stress.json");
    EXPECT_EQ(row["frames"].get<size_t>() + 7, sj["frames"].get<size_t>())
        << kind;  // answers from the first delta (L = 8)
    EXPECT_GT(row["filter_top1"].get<double>(), 0.5) << kind;
    EXPECT_NE(md.find("| " + kind + " | " + std::to_string(row["frames"].get<size_t>()) + " |"), std::string::npos);
    if (kind == "kidnap") EXPECT_EQ(row["filter_recovery_frames"].size(), sj["jumps"].size());
    if (kind == "stops") EXPECT_GE(row["filter_stopped_safe"].get<double>(), 0.9);
  }
}

TEST_F(OnlineCliTest, ReportTableEqualsMetricsComputedIndependently) {
  auto rep = Sh(C("eval --report " + P("rep") + " --reference " + P("ref.npy") + " --query " + P("query.npy") +
                  " --ref-positions " + P("ref_positions.npy") + " --query-positions " + P("query_positions.npy") +
                  " -L 8 --seqmatch 10 --radius 10 --recall-k 1,5 --pca-sweep 8,full"));
  ASSERT_EQ(rep.first, 0) << rep.second;
  const std::string md = Slurp(dir_ / "rep" / "report.md");
  // The same comparison offline (clients::MatchTraverses on the same files,
  // no server), scored with index/ metrics here.
  auto ref = dc::ReadNpyFile(P("ref.npy"));
  auto qry = dc::ReadNpyFile(P("query.npy"));
  auto rx = di::ParseNpyDoubles(Slurp(dir_ / "ref_positions.npy"), 2, nullptr);
  auto qx = di::ParseNpyDoubles(Slurp(dir_ / "query_positions.npy"), 2, nullptr);
  ASSERT_TRUE(ref.ok() && qry.ok() && rx.ok() && qx.ok());
  auto gt = di::GroundTruth::Positions(*rx, *qx);
  ASSERT_TRUE(gt.ok());
  struct Case {
    std::string row;
    di::DescriptorOp op;
    int ls;
  };
  const std::vector<Case> cases = {{"Raw", di::DescriptorOp::kRaw, 1},
                                   {"Raw + SeqMatch 10", di::DescriptorOp::kRaw, 10},
                                   {"Smoothed L=8", di::DescriptorOp::kSmooth, 1},
                                   {"Smoothed L=8 + SeqMatch 10", di::DescriptorOp::kSmooth, 10},
                                   {"Delta L=8", di::DescriptorOp::kDelta, 1},
                                   {"Delta L=8 + SeqMatch 10", di::DescriptorOp::kDelta, 10}};
  double delta_single = 0, delta_seq = 0;
  for (const auto& c : cases) {
    dc::MatchOptions mo;
    mo.descriptor.op = c.op;
    mo.descriptor.length = 8;
    mo.seqmatch.length = c.ls;
    mo.candidates = 10;
    // The server scores SeqMatch on the top-K candidates' diagonals.
    mo.seq_mode = dc::MatchOptions::SeqMode::kCandidates;
    auto m = dc::MatchTraverses(di::Matrix::FromView(ref->view()), di::Matrix::FromView(qry->view()), mo);
    ASSERT_TRUE(m.ok()) << m.status().ToString();
    std::vector<di::MatchRecord> recs;
    for (const auto& r : m->rows) {
      if (r.match < 0) continue;  // frames without a descriptor
      recs.push_back({r.query, r.match, r.distance, r.ranked});
    }
    const std::vector<double> want = {static_cast<double>(recs.size()),        di::TopOneAccuracy(recs, *gt, 10),
                                      di::RecallAt100Precision(recs, *gt, 10), di::RecallAtK(recs, *gt, 10, 1),
                                      di::RecallAtK(recs, *gt, 10, 5),         di::PrArea(di::PrCurve(recs, *gt, 10))};
    const std::vector<double> got = TableRow(md, c.row);
    ASSERT_EQ(got.size(), want.size()) << c.row << "\n" << md;
    for (size_t i = 0; i < want.size(); ++i) EXPECT_NEAR(got[i], want[i], 5e-5) << c.row << " column " << i;
    if (c.row == "Delta L=8") delta_single = want[1];
    if (c.row == "Delta L=8 + SeqMatch 10") delta_seq = want[1];
  }
  // The streamed row exists and localises like the batch path.
  const auto stream = TableRow(md, "Delta L=8 + SeqMatch 10 (stream, batches of 10)");
  ASSERT_EQ(stream.size(), 6u) << md;
  EXPECT_NEAR(stream[1], delta_seq, 0.03);
  EXPECT_GT(delta_seq, delta_single + 0.2);  // the paper's ordering on this data
  // The rows beyond the paper exist; on this speed-varying route the filter
  // localises at least as well as the straight SeqMatch stream.
  const auto filter = TableRow(md, "Delta L=8 + filter (stream, batches of 10)");
  ASSERT_EQ(filter.size(), 6u) << md;
  EXPECT_GE(filter[1], stream[1] - 0.01);
  EXPECT_EQ(TableRow(md, "Delta L=8 + SeqMatch 20, velocities V5 (stream, batches of 10)").size(), 6u) << md;
  EXPECT_TRUE(fs::exists(dir_ / "rep" / "match_trace.png"));
  EXPECT_TRUE(fs::exists(dir_ / "rep" / "match_trace.svg"));
  // The PCA sweep's "full" row is the table's single-frame result.
  // Columns: raw top-1, kept, explained variance, delta top-1, kept, explained variance.
  const auto full = TableRow(md, "full (32)");
  ASSERT_EQ(full.size(), 6u) << md;
  EXPECT_NEAR(full[3], delta_single, 5e-5);
  EXPECT_EQ(full[4], 1.0);
  const auto k8 = TableRow(md, "8");
  ASSERT_EQ(k8.size(), 6u) << md;
  EXPECT_LT(k8[3], full[3]);
  EXPECT_NEAR(k8[4], k8[3] / full[3], 1e-4);
  // The figures exist and are what they claim to be.
  for (const char* png : {"pr_curves.png", "distance_matrix.png", "pca_sweep.png"}) {
    const std::string b = Slurp(dir_ / "rep" / png);
    ASSERT_GT(b.size(), 1000u) << png;
    EXPECT_EQ(b.substr(1, 3), "PNG") << png;
  }
  for (const char* svg : {"pr_curves.svg", "pca_sweep.svg"}) {
    EXPECT_NE(Slurp(dir_ / "rep" / svg).find("<svg"), std::string::npos) << svg;
  }
  EXPECT_NE(Slurp(dir_ / "rep" / "results.json").find("\"r_at_100p\""), std::string::npos);
  // The report's maps are gone.
  auto maps = Sh(C("maps"));
  EXPECT_EQ(maps.second.find("report-"), std::string::npos) << maps.second;
}

}  // namespace
