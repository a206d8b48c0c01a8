// The report's figures: round ticks, and the distance image's frame (the
// colour bar's margin) read back from the PNG header.
#include "deltamap/clients/plots.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <string>

#include "../testing/temp_dir.h"

#if defined(DELTAMAP_ASAN)
// fontconfig (under cairo's text) keeps its caches for the process lifetime,
// as in the CLI (clients/cli/main.cc); LeakSanitizer should not report them.
extern "C" const char* __lsan_default_suppressions() { return "leak:libfontconfig\n"; }
#endif

namespace deltamap::clients {
namespace {

TEST(PlotsTest, NiceTicksAreRoundAndCoverTheRange) {
  EXPECT_EQ(NiceTicks(0, 3575), (std::vector<double>{0, 1000, 2000, 3000}));  // not 894, 1788, 2681
  EXPECT_EQ(NiceTicks(0, 1999), (std::vector<double>{0, 500, 1000, 1500}));
  const std::vector<double> d = NiceTicks(0.13, 0.61, 5);
  ASSERT_EQ(d.size(), 3u);
  EXPECT_NEAR(d[0], 0.2, 1e-12);
  EXPECT_NEAR(d[2], 0.6, 1e-12);
  for (double lo : {-7.0, 0.0, 3.3}) {
    for (double span : {0.01, 1.0, 42.0, 1e6}) {
      const std::vector<double> t = NiceTicks(lo, lo + span, 6);
      ASSERT_GE(t.size(), 2u) << lo << " " << span;
      EXPECT_LE(t.size(), 6u);
      EXPECT_GE(t.front(), lo - 1e-9 * span);
      EXPECT_LE(t.back(), lo + span * (1 + 1e-9));
      const double step = t[1] - t[0], mant = step / std::pow(10.0, std::floor(std::log10(step) + 1e-9));
      EXPECT_TRUE(std::fabs(mant - 1) < 1e-6 || std::fabs(mant - 2) < 1e-6 || std::fabs(mant - 5) < 1e-6) << step;
    }
  }
}

uint32_t Be32(const std::string& s, size_t at) {
  return (uint32_t(uint8_t(s[at])) << 24) | (uint32_t(uint8_t(s[at + 1])) << 16) | (uint32_t(uint8_t(s[at + 2])) << 8) |
         uint32_t(uint8_t(s[at + 3]));
}

TEST(PlotsTest, TheDistanceImageHasRoomForItsColourBar) {
  deltamap::testing::TempDir tmp("deltamap_plots");
  index::Matrix d(100, 200);
  for (size_t q = 0; q < 100; ++q) {
    for (size_t r = 0; r < 200; ++r) d.at(q, r) = std::fabs(static_cast<float>(q) - static_cast<float>(r) / 2) / 100;
  }
  d.at(0, 0) = std::nanf("");
  MatrixOverlay ov;
  ov.title = "test";
  ov.truth = {{0, 0}, {50, 100}};
  ov.matches = {{10, 20}};
  const std::string png = (tmp.root() / "d.png").string();
  ASSERT_TRUE(WriteDistanceImage(d, ov, png).ok());
  std::ifstream f(png, std::ios::binary);
  const std::string head((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  ASSERT_GT(head.size(), 24u);
  EXPECT_EQ(head.substr(1, 3), "PNG");
  EXPECT_EQ(Be32(head, 16), 200u + 70 + 110);  // image, left margin, colour bar margin
  EXPECT_EQ(Be32(head, 20), 100u + 44 + 64);
}

}  // namespace
}  // namespace deltamap::clients
