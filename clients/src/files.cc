#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include "deltamap/clients/offline.h"
#include "deltamap/index/npy.h"

namespace deltamap::clients {

Result<std::string> ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::NotFound("cannot open '" + path + "': " + std::strerror(errno));
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) return Status::Internal("error reading '" + path + "'");
  return ss.str();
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
