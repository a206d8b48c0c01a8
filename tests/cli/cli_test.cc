// Runs the real `deltamap` binary as a user would.
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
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
  ProcResult s = Sh(Bin() + " synth --out-dir " + dir_.string() + " --frames 1000 --dim 32");
  ASSERT_EQ(s.code, 0) << s.out;
  ASSERT_TRUE(fs::exists(P("ref.npy")) && fs::exists(P("query_positions.npy")));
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
