#include "staging.h"

#include <algorithm>
#include <cstring>

#include "deltamap/base/bytes.h"
#include "deltamap/storage/keys.h"

namespace deltamap::api {

namespace {
constexpr size_t kChunkHead = 16;
}  // namespace

uint64_t Contiguous(const Manifest& m) {
  uint64_t next = 0;
  for (const auto& [off, c] : m) {
    if (off != next) break;
    next += c.rows;
  }
  return next;
}

uint64_t StagedRows(const Manifest& m) {
  uint64_t n = 0;
  for (const auto& [off, c] : m) n += c.rows;
  return n;
}

std::string EncodeChunk(index::MatrixView m, uint64_t* hash_out) {
  std::string v;
  storage::AppendBe32(&v, static_cast<uint32_t>(m.rows()));
  storage::AppendBe32(&v, static_cast<uint32_t>(m.dim()));
  storage::AppendBe64(&v, 0);
  v.resize(kChunkHead + m.rows() * m.dim() * sizeof(float));
  for (size_t r = 0; r < m.rows(); ++r) std::memcpy(&v[kChunkHead + r * m.dim() * 4], m.row(r), m.dim() * 4);
  const uint64_t h = Hash64(v.data() + kChunkHead, v.size() - kChunkHead);
  for (int i = 0; i < 8; ++i) v[8 + i] = static_cast<char>((h >> (8 * (7 - i))) & 0xFF);
  *hash_out = h;
  return v;
}

Status DecodeChunk(std::string_view v, uint32_t dim, index::Matrix* out) {
  if (v.size() < kChunkHead) return Status::Corruption("staged chunk too short");
  const uint32_t rows = storage::ReadBe32(v.data()), d = storage::ReadBe32(v.data() + 4);
  const uint64_t h = storage::ReadBe64(v.data() + 8);
  if (d != dim || v.size() != kChunkHead + static_cast<size_t>(rows) * d * 4) {
    return Status::Corruption("staged chunk has a bad shape");
  }
  if (Hash64(v.data() + kChunkHead, v.size() - kChunkHead) != h)
    return Status::Corruption("staged chunk checksum mismatch");
  out->Resize(rows, d);
  std::memcpy(out->data(), v.data() + kChunkHead, v.size() - kChunkHead);
  return Status::Ok();
}

std::string EncodeManifestValue(const ChunkMeta& c) {
  std::string v;
  storage::AppendBe32(&v, static_cast<uint32_t>(c.rows));
  storage::AppendBe64(&v, c.hash);
  return v;
}

std::optional<ChunkMeta> DecodeManifestValue(std::string_view v) {
  if (v.size() != 12) return std::nullopt;
  return ChunkMeta{storage::ReadBe32(v.data()), storage::ReadBe64(v.data() + 4)};
}

Status CheckChunkFits(const Manifest& m, uint64_t offset, uint64_t rows, uint64_t hash, bool* duplicate) {
  *duplicate = false;
  const auto same = m.find(offset);
  if (same != m.end()) {
    if (same->second.rows == rows && same->second.hash == hash) {
      *duplicate = true;
      return Status::Ok();
    }
    return Status::FailedPrecondition("a different chunk is already staged at offset " + std::to_string(offset));
  }
  const uint64_t end = offset + rows;
  const auto next = m.lower_bound(offset);
  if (next != m.end() && next->first < end) {
    return Status::FailedPrecondition("chunk [" + std::to_string(offset) + ", " + std::to_string(end) +
                                      ") overlaps the staged chunk at offset " + std::to_string(next->first));
  }
  if (next != m.begin()) {
    const auto prev = std::prev(next);
    if (prev->first + prev->second.rows > offset) {
      return Status::FailedPrecondition("chunk at offset " + std::to_string(offset) +
                                        " overlaps the staged chunk at offset " + std::to_string(prev->first));
    }
  }
  return Status::Ok();
}

Status ChunkReader::ForEach(const Visit& fn, const std::vector<uint64_t>* only) const {
  index::Matrix chunk;
  std::string value;
  for (const auto& [off, c] : manifest_) {
    if (only && !std::binary_search(only->begin(), only->end(), off)) continue;
    DELTAMAP_ASSIGN_OR_RETURN(
        bool found, kv_.GetInto(storage::Cf::kStaging, storage::keys::Staging(map_id_, traverse_, off), &value));
    if (!found) return Status::Corruption("staged chunk at offset " + std::to_string(off) + " is missing");
    DELTAMAP_RETURN_IF_ERROR(DecodeChunk(value, dim_, &chunk));
    DELTAMAP_RETURN_IF_ERROR(fn(off, chunk));
  }
  return Status::Ok();
}

}  // namespace deltamap::api
