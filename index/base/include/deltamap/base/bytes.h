// Little helpers for self-describing binary blobs: CRC-32 (IEEE, as zlib)
// and a bounds-checked little-endian reader/writer. Used by every
// serialised model (PCA, index headers) so corrupt bytes give a Status,
// never a crash.
#pragma once

#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>

#include "deltamap/base/status.h"

namespace deltamap {

uint32_t Crc32(const void* data, size_t n, uint32_t seed = 0);

// A fast 64-bit non-cryptographic hash (4 multiply-rotate lanes, ~10 GB/s),
// for checksumming and deduplicating large raw chunks where CRC-32's
// ~0.5 GB/s would dominate ingest. Not stable across endianness.
uint64_t Hash64(const void* data, size_t n, uint64_t seed = 0);

class ByteWriter {
 public:
  void Raw(const void* p, size_t n) { out_.append(static_cast<const char*>(p), n); }
  template <typename T>
  void Put(T v) {
    Raw(&v, sizeof(T));
  }  // host order; all targets are little-endian
  std::string& str() { return out_; }
  std::string Take() { return std::move(out_); }

 private:
  std::string out_;
};

class ByteReader {
 public:
  explicit ByteReader(std::string_view in) : in_(in) {}
  bool Raw(void* p, size_t n) {
    if (n > in_.size() - pos_) return false;
    std::memcpy(p, in_.data() + pos_, n);
    pos_ += n;
    return true;
  }
  template <typename T>
  bool Get(T* v) {
    return Raw(v, sizeof(T));
  }
  size_t remaining() const { return in_.size() - pos_; }
  size_t pos() const { return pos_; }

 private:
  std::string_view in_;
  size_t pos_ = 0;
};

}  // namespace deltamap
