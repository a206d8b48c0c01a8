// `deltamap convert` on a small image folder made here with stb's writer:
// order by name, grey conversion, resizing, JPEG, patch normalisation, errors.
#include <gtest/gtest.h>
#include <stb_image_write.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "../testing/shell.h"
#include "../testing/temp_dir.h"
#include "deltamap/clients/convert.h"
#include "deltamap/clients/offline.h"
#include "deltamap/index/npy.h"

namespace deltamap::clients {
namespace {

namespace fs = std::filesystem;

// A w x h RGB image of one colour, with the top-left pixel set apart when mark.
void WritePng(const fs::path& p, int w, int h, unsigned char r, unsigned char g, unsigned char b) {
  std::vector<unsigned char> px(static_cast<size_t>(w * h * 3));
  for (size_t i = 0; i < px.size(); i += 3) {
    px[i] = r;
    px[i + 1] = g;
    px[i + 2] = b;
  }
  ASSERT_NE(stbi_write_png(p.string().c_str(), w, h, 3, px.data(), w * 3), 0);
}

TEST(ConvertTest, ImagesBecomeOneGreyRowEachInNameOrder) {
  deltamap::testing::TempDir tmp("deltamap_convert");
  const fs::path dir = tmp.root() / "frames";
  fs::create_directories(dir);
  WritePng(dir / "images-00020.png", 128, 64, 255, 255, 255);  // white, downscaled 2x
  WritePng(dir / "images-00010.png", 64, 32, 255, 0, 0);       // red, already 64 x 32
  std::vector<unsigned char> grey(64 * 32, 100);
  ASSERT_NE(stbi_write_jpg((dir / "images-00030.JPG").string().c_str(), 64, 32, 1, grey.data(), 100), 0);
  std::ofstream(dir / "notes.txt") << "not an image";
  const std::string out = (tmp.root() / "frames.npy").string();
  const std::string list = (tmp.root() / "files.txt").string();
  const auto r = deltamap::testing::RunShell(std::string(DELTAMAP_CLI) + " convert " + dir.string() + " " + out +
                                             " --size 64x32 --list " + list);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("3 images"), std::string::npos) << r.out;
  auto bytes = ReadFile(out);
  ASSERT_TRUE(bytes.ok());
  auto h = index::ParseNpyHeader(*bytes);
  ASSERT_TRUE(h.ok());
  EXPECT_EQ(h->descr, "|u1");
  ASSERT_EQ(h->shape, (std::vector<uint64_t>{3, 2048}));
  const unsigned char* px = reinterpret_cast<const unsigned char*>(bytes->data() + h->data_offset);
  // Row 0: images-00010 (red): stb's luma (77 R + 150 G + 29 B) >> 8 = 76.
  for (int i = 0; i < 2048; ++i) ASSERT_EQ(px[i], 76) << i;
  for (int i = 0; i < 2048; ++i) ASSERT_EQ(px[2048 + i], 255) << i;       // white, resized
  for (int i = 0; i < 2048; ++i) ASSERT_NEAR(px[4096 + i], 100, 2) << i;  // the JPEG
  auto names = ReadFile(list);
  ASSERT_TRUE(names.ok());
  EXPECT_EQ(*names, "images-00010.png\nimages-00020.png\nimages-00030.JPG\n");
}

TEST(ConvertTest, PatchNormalisationGivesZeroMeanUnitVariancePerBlock) {
  // A 4 x 2 image, blocks of 2: [0 10 | 5 5] over [10 0 | 5 5].
  std::vector<float> px = {0, 10, 5, 5, 10, 0, 5, 5};
  PatchNormalise(&px, 4, 2, 2);
  EXPECT_EQ(px, (std::vector<float>{-1, 1, 0, 0, 1, -1, 0, 0}));  // the flat block is all zeros
  deltamap::testing::TempDir tmp("deltamap_convert_pn");
  const fs::path dir = tmp.root() / "f";
  fs::create_directories(dir);
  std::vector<unsigned char> img(16 * 8);
  for (size_t i = 0; i < img.size(); ++i) img[i] = static_cast<unsigned char>((i * 37) % 251);
  ASSERT_NE(stbi_write_png((dir / "a.png").string().c_str(), 16, 8, 1, img.data(), 16), 0);
  ConvertOptions o;
  o.width = 16;
  o.height = 8;
  o.patch = 4;
  uint64_t rows = 0;
  const std::string out = (tmp.root() / "pn.npy").string();
  ASSERT_TRUE(ConvertImages(dir.string(), out, o, &rows).ok());
  EXPECT_EQ(rows, 1u);
  auto m = ReadNpyFile(out);
  ASSERT_TRUE(m.ok());
  ASSERT_EQ(m->dim(), 128u);
  for (int by = 0; by < 8; by += 4) {
    for (int bx = 0; bx < 16; bx += 4) {
      double s = 0, q = 0;
      for (int y = by; y < by + 4; ++y) {
        for (int x = bx; x < bx + 4; ++x) {
          s += m->at(0, static_cast<size_t>(y * 16 + x));
          q += m->at(0, static_cast<size_t>(y * 16 + x)) * m->at(0, static_cast<size_t>(y * 16 + x));
        }
      }
      EXPECT_NEAR(s / 16, 0, 1e-5);
      EXPECT_NEAR(q / 16, 1, 1e-4);
    }
  }
}

TEST(ConvertTest, ErrorsNameTheProblem) {
  deltamap::testing::TempDir tmp("deltamap_convert_err");
  const fs::path dir = tmp.root() / "f";
  fs::create_directories(dir);
  ConvertOptions o;
  uint64_t rows = 0;
  Status s = ConvertImages(dir.string(), (tmp.root() / "x.npy").string(), o, &rows);
  EXPECT_NE(s.message().find("holds no .png, .jpg or .jpeg files"), std::string::npos) << s.ToString();
  std::ofstream(dir / "broken.png") << "not really a png";
  s = ConvertImages(dir.string(), (tmp.root() / "x.npy").string(), o, &rows);
  EXPECT_NE(s.message().find("broken.png: cannot decode"), std::string::npos) << s.ToString();
  o.width = 0;
  EXPECT_FALSE(ConvertImages(dir.string(), (tmp.root() / "x.npy").string(), o, &rows).ok());
  EXPECT_FALSE(
      ConvertImages((tmp.root() / "missing").string(), (tmp.root() / "x.npy").string(), ConvertOptions{}, &rows).ok());
}

}  // namespace
}  // namespace deltamap::clients

namespace deltamap::clients {
namespace {

// The Nordland script, from folders and through --fetch (a file:// tarball),
// on two small seasons made here.
TEST(ConvertTest, TheNordlandScriptConvertsBothSeasonsFromFoldersAndFromAnArchive) {
  deltamap::testing::TempDir tmp("deltamap_nordland_script");
  const fs::path rel = tmp.root() / "release";
  for (const char* season : {"summer", "winter"}) {
    fs::create_directories(rel / (std::string("nordland_") + season));
    for (int i = 1; i <= 12; ++i) {
      char name[32];
      std::snprintf(name, sizeof(name), "images-%05d.png", i * 10);
      const unsigned char v = static_cast<unsigned char>(std::string(season) == "summer" ? 10 * i : 200 - 10 * i);
      WritePng(rel / (std::string("nordland_") + season) / name, 128, 64, v, v, v);
    }
  }
  const std::string script = std::string(DELTAMAP_SOURCE_DIR) + "/clients/examples/nordland_images.sh";
  const std::string env = "DELTAMAP_BIN=" + std::string(DELTAMAP_CLI) + " ";
  const fs::path out1 = tmp.root() / "out1", out2 = tmp.root() / "out2";
  auto r = deltamap::testing::RunShell(env + "bash " + script + " " + (rel / "nordland_summer").string() + " " +
                                       (rel / "nordland_winter").string() + " " + out1.string());
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("12 frames each"), std::string::npos) << r.out;
  const fs::path tar = tmp.root() / "nordland.tar.gz";
  ASSERT_EQ(deltamap::testing::RunShell("tar -czf " + tar.string() + " -C " + rel.string() + " .").code, 0);
  r = deltamap::testing::RunShell(env + "bash " + script + " --fetch file://" + tar.string() + " " + out2.string());
  ASSERT_EQ(r.code, 0) << r.out;
  for (const char* f : {"summer_pixels_u8.npy", "winter_pixels_u8.npy", "summer_files.txt"}) {
    auto a = ReadFile((out1 / f).string()), b = ReadFile((out2 / f).string());
    ASSERT_TRUE(a.ok() && b.ok()) << f;
    EXPECT_EQ(*a, *b) << f;  // the same files either way
  }
  auto m = ReadNpyFile((out1 / "winter_pixels_u8.npy").string());
  ASSERT_TRUE(m.ok());
  ASSERT_EQ(m->rows(), 12u);
  EXPECT_EQ(m->dim(), 2048u);
  EXPECT_EQ(m->at(0, 0), 190.0f);  // images-00010 of winter: 200 - 10
  EXPECT_EQ(m->at(11, 2047), 80.0f);
}

}  // namespace
}  // namespace deltamap::clients
