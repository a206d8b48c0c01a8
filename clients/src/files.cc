#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>

#include "deltamap/clients/offline.h"
#include "deltamap/index/npy.h"

namespace deltamap::clients {

Result<std::string> ReadFile(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return Status::NotFound("cannot open '" + path + "': " + std::strerror(errno));
  std::string out;
  char buf[1 << 16];
  if (std::fseek(f, 0, SEEK_END) == 0) {
    const long size = std::ftell(f);
    if (size > 0) out.reserve(static_cast<size_t>(size));
    std::fseek(f, 0, SEEK_SET);
  }
  size_t got;
  while ((got = std::fread(buf, 1, sizeof(buf), f)) > 0) out.append(buf, got);
  const bool err = std::ferror(f) != 0;
  std::fclose(f);
  if (err) return Status::Internal("error reading '" + path + "'");
  return out;
}

Status WriteFile(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) return Status::InvalidArgument("cannot write '" + path + "': " + std::strerror(errno));
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  out.close();
  if (!out) return Status::Internal("error writing '" + path + "'");
  return Status::Ok();
}

Result<index::Matrix> ReadNpyFile(const std::string& path) {
  DELTAMAP_ASSIGN_OR_RETURN(std::string bytes, ReadFile(path));
  auto m = index::ParseNpyMatrix(bytes);
  if (!m.ok()) return Status(m.status().code(), path + ": " + m.status().message());
  return m;
}

}  // namespace deltamap::clients
