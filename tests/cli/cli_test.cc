// Runs the real `deltamap` binary as a user would.
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include "../testing/shell.h"
#include "../testing/temp_dir.h"

namespace {

namespace fs = std::filesystem;

using ProcResult = deltamap::testing::ShellResult;
ProcResult Sh(const std::string& cmd) { return deltamap::testing::RunShell(cmd); }

class CliTest : public ::testing::Test {
 protected:
  std::string Bin() const { return DELTAMAP_CLI; }
  std::string P(const std::string& f) const { return (dir_ / f).string(); }
  deltamap::testing::TempDir tmp_{"deltamap_cli"};
  const fs::path& dir_ = tmp_.root();
};

TEST_F(CliTest, SynthMatchEvalEndToEnd) {
  ProcResult s = Sh(Bin() + " synth --out-dir " + P("new/dir") + " --frames 1000 --dim 32");  // created
  ASSERT_EQ(s.code, 0) << s.out;
  ASSERT_TRUE(fs::exists(P("new/dir/ref.npy")) && fs::exists(P("new/dir/query_positions.npy")));
  s = Sh(Bin() + " synth --out-dir " + dir_.string() + " --frames 1000 --dim 32");
  ASSERT_EQ(s.code, 0) << s.out;
  ProcResult m = Sh(Bin() + " match " + P("ref.npy") + " " + P("query.npy") + " --op delta -L 8 --seqmatch 10 --out " +
                    P("m.csv"));
  ASSERT_EQ(m.code, 0) << m.out;
  std::ifstream csv(P("m.csv"));
  std::string header;
  std::getline(csv, header);
  EXPECT_EQ(header, "query,match,distance,single_frame_distance,ratio,ranked");
  ProcResult e =
      Sh(Bin() + " eval " + P("m.csv") + " --radius 10,25 --ref-positions " + P("ref_positions.npy") +
         " --query-positions " + P("query_positions.npy") + " --pr-svg " + P("pr.svg") + " --pr-csv " + P("pr.csv"));
  ASSERT_EQ(e.code, 0) << e.out;
  EXPECT_NE(e.out.find("radius in m"), std::string::npos) << e.out;
  // The 10 m row: top-1 must be high for delta + SeqMatch on this data.
  const size_t row = e.out.find("\n10 ");
  ASSERT_NE(row, std::string::npos) << e.out;
  const double top1 = std::stod(e.out.substr(row + 4));
  EXPECT_GT(top1, 0.85) << e.out;
  EXPECT_TRUE(fs::exists(P("pr.svg")));
}

TEST_F(CliTest, DescribeWritesOneRowPerCentre) {
  ASSERT_EQ(Sh(Bin() + " synth --out-dir " + dir_.string() + " --frames 200 --dim 8").code, 0);
  ProcResult d = Sh(Bin() + " describe --op delta -L 16 " + P("ref.npy") + " " + P("d.npy"));
  ASSERT_EQ(d.code, 0) << d.out;
  EXPECT_NE(d.out.find("200 frames -> 185 delta descriptors, first centre frame 8"), std::string::npos) << d.out;
  ProcResult c = Sh(Bin() + " describe --op delta -L 16 --reference-compat " + P("ref.npy") + " " + P("c.npy"));
  ASSERT_EQ(c.code, 0) << c.out;
  EXPECT_NE(c.out.find("200 frames -> 200 delta descriptors, first centre frame 0"), std::string::npos) << c.out;
}

std::string ReadAll(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

TEST_F(CliTest, SliceCutsRowsKeepingTheDtypeAndClipsAtTheEnd) {
  // A 5 x 3 uint8 array written by hand: row r holds r*10, r*10+1, r*10+2.
  std::string head = "{'descr': '|u1', 'fortran_order': False, 'shape': (5, 3), }";
  head += std::string(64 - (10 + head.size() + 1) % 64, ' ') + "\n";
  std::string npy = std::string("\x93NUMPY\x01\x00", 8) + char(head.size() & 0xff) + char(head.size() >> 8) + head;
  for (int r = 0; r < 5; ++r) {
    for (int c = 0; c < 3; ++c) npy += static_cast<char>(r * 10 + c);
  }
  std::ofstream(P("in.npy"), std::ios::binary) << npy;
  ProcResult s = Sh(Bin() + " slice " + P("in.npy") + " 1 2 " + P("out.npy"));
  ASSERT_EQ(s.code, 0) << s.out;
  EXPECT_NE(s.out.find("wrote rows 1..2"), std::string::npos) << s.out;
  const std::string out = ReadAll(P("out.npy"));
  EXPECT_NE(out.find("'descr': '|u1'"), std::string::npos) << out.substr(0, 80);
  EXPECT_NE(out.find("'shape': (2, 3)"), std::string::npos) << out.substr(0, 80);
  EXPECT_EQ(out.size() % 64, 6u);  // 64-byte aligned header, then 6 bytes
  EXPECT_EQ(out.substr(out.size() - 6), std::string("\x0a\x0b\x0c\x14\x15\x16", 6));
  // Past the end: clipped; starting past it: an error.
  ProcResult tail = Sh(Bin() + " slice " + P("in.npy") + " 3 10 " + P("tail.npy"));
  ASSERT_EQ(tail.code, 0) << tail.out;
  EXPECT_NE(ReadAll(P("tail.npy")).find("'shape': (2, 3)"), std::string::npos);
  ProcResult past = Sh(Bin() + " slice " + P("in.npy") + " 5 1 " + P("x.npy"));
  EXPECT_NE(past.code, 0);
  EXPECT_NE(past.out.find("START 5 is past the last row"), std::string::npos) << past.out;
  EXPECT_NE(Sh(Bin() + " slice " + P("in.npy") + " 0 0 " + P("x.npy")).code, 0);
  EXPECT_NE(Sh(Bin() + " slice " + P("in.npy") + " 0 1").code, 0);
}

TEST_F(CliTest, EverySubcommandHasAHelpListingItsOptionsAndDefaults) {
  const std::vector<std::pair<std::string, std::vector<std::string>>> cases = {
      {"upload", {"MAP TRAVERSE frames.npy", "--chunk-frames VALUE=1000", "--create", "--key"}},
      {"stream", {"--batch VALUE=10", "--session-json VALUE={}", "--quiet"}},
      {"match", {"REF.npy QUERY.npy", "-L VALUE=16", "--seqmatch VALUE=1 (single frame)", "--sparse"}},
      {"eval --report", {"--pca-sweep VALUE=8,16,32,64,128,256,512,full", "--no-stress"}},
      {"synth resample", {"--kind", "--seed VALUE=1"}},
      {"convert", {"IMAGE_DIR OUT.npy", "--size VALUE=64x32"}},
      {"store ingest", {"--data-dir", "--chunk VALUE=4096"}},
  };
  for (const auto& [cmd, want] : cases) {
    ProcResult h = Sh(Bin() + " " + cmd + " --help");
    EXPECT_EQ(h.code, 0) << cmd << ": " << h.out;
    for (const std::string& w : want)
      EXPECT_NE(h.out.find(w), std::string::npos) << cmd << " --help lacks " << w << "\n" << h.out;
  }
}

TEST_F(CliTest, ErrorsAreOneClearLineWithNonZeroExit) {
  ASSERT_EQ(Sh(Bin() + " synth --out-dir " + dir_.string() + " --frames 100 --dim 8").code, 0);
  struct Case {
    std::string args, message;
  };
  {
    std::ofstream bad(P("bad.npy"), std::ios::binary);
    bad << "not a numpy file";
  }
  const Case cases[] = {
      {"match " + P("ref.npy") + " " + P("missing.npy"), "cannot open"},
      {"match " + P("ref.npy") + " " + P("query.npy") + " -L 5", "must be even"},
      {"match " + P("ref.npy") + " " + P("bad.npy"), "bad magic"},
      {"match " + P("ref.npy") + " " + P("query.npy") + " --index annoy", "unknown index type"},
      {"match " + P("ref.npy") + " " + P("query.npy") + " --pca 9", "PCA components"},
      {"eval " + P("ref.npy"), "matches file"},
      {"frobnicate", "unknown command"},
      {"match " + P("ref.npy") + " " + P("query.npy") + " --bogus", "unknown option"},
  };
  for (const auto& c : cases) {
    ProcResult r = Sh(Bin() + " " + c.args);
    EXPECT_NE(r.code, 0) << c.args;
    EXPECT_NE(r.out.find(c.message), std::string::npos) << c.args << " -> " << r.out;
    EXPECT_EQ(r.out.find('\n'), r.out.size() - 1) << "not one line: " << r.out;
    EXPECT_EQ(r.out.rfind("deltamap: ", 0), 0u) << r.out;
  }
}

}  // namespace
