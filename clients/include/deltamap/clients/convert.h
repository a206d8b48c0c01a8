// `deltamap convert`: a folder of images (PNG or JPEG, sorted by file name)
// into the .npy the field uses: one row per image, its grey pixels resized
// to W x H, row-major, as uint8; or, with patch normalisation, as float32.
// Images are decoded and resized by stb (Debian's libstb). The only
// translation unit that includes it is convert.cc.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "deltamap/base/status.h"

namespace deltamap::clients {

struct ConvertOptions {
  int width = 64, height = 32;  // the Nordland release's 64 x 32
  int patch = 0;                // > 0: normalise each patch x patch block (zero mean, unit variance), float32 out
  std::string list_path;        // optional: write the file names, one per line, in row order
};

// The image files of `dir` (.png, .jpg, .jpeg, any case), sorted by name.
Result<std::vector<std::string>> ListImages(const std::string& dir);

// Patch normalisation of one W x H grey image in place (SeqSLAM's): each
// non-overlapping patch x patch block (the last ones may be smaller) gets
// zero mean and unit standard deviation; a flat block becomes all zeros.
void PatchNormalise(std::vector<float>* pixels, int width, int height, int patch);

// Converts every image of `dir` into out_npy; *rows gets the number of images.
// Errors: no images, an image that cannot be decoded (named), a bad size.
Status ConvertImages(const std::string& dir, const std::string& out_npy, const ConvertOptions& o, uint64_t* rows);

}  // namespace deltamap::clients
