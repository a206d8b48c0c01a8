#include "deltamap/clients/convert.h"

#include <stb_image.h>
#include <stb_image_resize.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <memory>

#include "deltamap/clients/offline.h"
#include "deltamap/index/npy.h"

namespace deltamap::clients {

namespace fs = std::filesystem;

namespace {

bool IsImage(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext == ".png" || ext == ".jpg" || ext == ".jpeg";
}

// One image as width x height grey bytes.
Status LoadGrey(const std::string& path, const ConvertOptions& o, std::vector<unsigned char>* out) {
  int w = 0, h = 0, comp = 0;
  std::unique_ptr<unsigned char, void (*)(void*)> img(stbi_load(path.c_str(), &w, &h, &comp, 1), stbi_image_free);
  if (!img) return Status::InvalidArgument(path + ": cannot decode the image: " + stbi_failure_reason());
  out->resize(static_cast<size_t>(o.width) * static_cast<size_t>(o.height));
  if (w == o.width && h == o.height) {
    std::copy(img.get(), img.get() + out->size(), out->begin());
    return Status::Ok();
  }
  if (!stbir_resize_uint8(img.get(), w, h, 0, out->data(), o.width, o.height, 0, 1)) {
    return Status::Internal(path + ": resizing failed");
  }
  return Status::Ok();
}

}  // namespace

Result<std::vector<std::string>> ListImages(const std::string& dir) {
  std::error_code ec;
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    if (e.is_regular_file() && IsImage(e.path())) names.push_back(e.path().filename().string());
  }
  if (ec) return Status::NotFound("cannot list '" + dir + "': " + ec.message());
  if (names.empty()) return Status::InvalidArgument("'" + dir + "' holds no .png, .jpg or .jpeg files");
  std::sort(names.begin(), names.end());
  return names;
}

void PatchNormalise(std::vector<float>* px, int width, int height, int patch) {
  for (int y0 = 0; y0 < height; y0 += patch) {
    for (int x0 = 0; x0 < width; x0 += patch) {
      const int y1 = std::min(height, y0 + patch), x1 = std::min(width, x0 + patch);
      double sum = 0, sq = 0;
      const double n = static_cast<double>((y1 - y0) * (x1 - x0));
      for (int y = y0; y < y1; ++y) {
        for (int x = x0; x < x1; ++x) sum += (*px)[static_cast<size_t>(y * width + x)];
      }
      const double mean = sum / n;
      for (int y = y0; y < y1; ++y) {
        for (int x = x0; x < x1; ++x) {
          const double d = (*px)[static_cast<size_t>(y * width + x)] - mean;
          sq += d * d;
        }
      }
      const double sd = std::sqrt(sq / n);
      for (int y = y0; y < y1; ++y) {
        for (int x = x0; x < x1; ++x) {
          float& v = (*px)[static_cast<size_t>(y * width + x)];
          v = sd > 1e-9 ? static_cast<float>((v - mean) / sd) : 0.0f;
        }
      }
    }
  }
}

Status ConvertImages(const std::string& dir, const std::string& out_npy, const ConvertOptions& o, uint64_t* rows) {
  if (o.width < 1 || o.height < 1 || o.width * o.height > (1 << 20)) {
    return Status::InvalidArgument("--size must be W x H with 1 <= W*H <= 1048576");
  }
  if (o.patch < 0) return Status::InvalidArgument("--patch-norm must be a positive block size");
  DELTAMAP_ASSIGN_OR_RETURN(std::vector<std::string> names, ListImages(dir));
  const size_t d = static_cast<size_t>(o.width) * static_cast<size_t>(o.height);
  const bool f32 = o.patch > 0;
  std::string body;
  body.reserve(names.size() * d * (f32 ? 4 : 1));
  std::vector<unsigned char> grey;
  std::vector<float> px(d);
  for (const std::string& name : names) {
    DELTAMAP_RETURN_IF_ERROR(LoadGrey((fs::path(dir) / name).string(), o, &grey));
    if (!f32) {
      body.append(reinterpret_cast<const char*>(grey.data()), d);
      continue;
    }
    std::copy(grey.begin(), grey.end(), px.begin());
    PatchNormalise(&px, o.width, o.height, o.patch);
    body.append(reinterpret_cast<const char*>(px.data()), d * sizeof(float));
  }
  *rows = names.size();
  DELTAMAP_RETURN_IF_ERROR(WriteFile(out_npy, index::EncodeNpyHeader(f32 ? "<f4" : "|u1", names.size(), d) + body));
  if (o.list_path.empty()) return Status::Ok();
  std::string list;
  for (const std::string& n : names) list += n + "\n";
  return WriteFile(o.list_path, list);
}

}  // namespace deltamap::clients
