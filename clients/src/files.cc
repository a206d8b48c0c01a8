#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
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

Status MakeDirs(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return Status::Internal("cannot create directory '" + dir + "': " + ec.message());
  return Status::Ok();
}

Result<index::Matrix> ReadNpyFile(const std::string& path) {
  DELTAMAP_ASSIGN_OR_RETURN(std::string bytes, ReadFile(path));
  auto m = index::ParseNpyMatrix(bytes);
  if (!m.ok()) return Status(m.status().code(), path + ": " + m.status().message());
  return m;
}

Result<std::unique_ptr<NpyRowReader>> NpyRowReader::Open(const std::string& path) {
  std::unique_ptr<NpyRowReader> r(new NpyRowReader());
  r->f_ = std::fopen(path.c_str(), "rb");
  if (!r->f_) return Status::NotFound("cannot open '" + path + "': " + std::strerror(errno));
  std::string head(65536 + 16, '\0');
  head.resize(std::fread(head.data(), 1, head.size(), r->f_));
  auto h = index::ParseNpyHeader(head);
  if (!h.ok()) return Status(h.status().code(), path + ": " + h.status().message());
  r->h_ = std::move(h).value();
  if (r->h_.shape.size() != 2)
    return Status::InvalidArgument(path + ": wrong rank: expected a 2-D array (frames, dim)");
  std::fseek(r->f_, 0, SEEK_END);
  const long size = std::ftell(r->f_);
  const uint64_t need = r->h_.shape[0] * r->h_.shape[1] * r->h_.item_size;
  if (static_cast<uint64_t>(size) - r->h_.data_offset != need) {
    return Status::InvalidArgument(path +
                                   ": invalid .npy: data size does not match the shape (truncated or trailing data)");
  }
  std::fseek(r->f_, static_cast<long>(r->h_.data_offset), SEEK_SET);
  return r;
}

NpyRowReader::~NpyRowReader() {
  if (f_) std::fclose(f_);
}

Status NpyRowReader::NextRaw(size_t n, std::string* out) {
  out->resize(n * dim() * h_.item_size);
  if (std::fread(out->data(), 1, out->size(), f_) != out->size()) return Status::Internal("short read");
  return Status::Ok();
}

Status NpyRowReader::Next(size_t n, index::Matrix* out) {
  DELTAMAP_RETURN_IF_ERROR(NextRaw(n, &buf_));
  index::ConvertNpyRows(h_, buf_.data(), n, out);
  return Status::Ok();
}

Status SliceNpy(const std::string& in, uint64_t start, uint64_t count, const std::string& out, uint64_t* written) {
  DELTAMAP_ASSIGN_OR_RETURN(auto reader, NpyRowReader::Open(in));
  if (count == 0) return Status::InvalidArgument("slice: COUNT must be at least 1");
  if (start >= reader->rows()) {
    return Status::InvalidArgument("slice: START " + std::to_string(start) + " is past the last row of " + in + " (" +
                                   std::to_string(reader->rows()) + " rows)");
  }
  const uint64_t n = std::min(count, reader->rows() - start);
  DELTAMAP_RETURN_IF_ERROR(reader->Seek(start));
  std::string body;
  DELTAMAP_RETURN_IF_ERROR(reader->NextRaw(static_cast<size_t>(n), &body));
  *written = n;
  return WriteFile(out, index::EncodeNpyHeader(reader->header().descr, n, reader->dim()) + body);
}

Status NpyRowReader::Seek(uint64_t r) {
  if (r > rows()) return Status::InvalidArgument("seek past the end");
  const uint64_t off = h_.data_offset + r * dim() * h_.item_size;
  if (std::fseek(f_, static_cast<long>(off), SEEK_SET) != 0) return Status::Internal("seek failed");
  return Status::Ok();
}

}  // namespace deltamap::clients
