#include "deltamap/storage/keys.h"

namespace deltamap::storage {

void AppendBe32(std::string* out, uint32_t v) {
  for (int i = 3; i >= 0; --i) out->push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
}

void AppendBe64(std::string* out, uint64_t v) {
  for (int i = 7; i >= 0; --i) out->push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
}

uint32_t ReadBe32(const char* p) {
  uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v = (v << 8) | static_cast<unsigned char>(p[i]);
  return v;
}

uint64_t ReadBe64(const char* p) {
  uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v = (v << 8) | static_cast<unsigned char>(p[i]);
  return v;
}

namespace keys {
namespace {

constexpr char kMapRecordTag = 'M';
constexpr char kCounterTag = 'C';
constexpr char kManifestTag = 'S';
constexpr char kTombstoneTag = 'D';

std::string Be32(uint32_t v) {
  std::string k;
  AppendBe32(&k, v);
  return k;
}

// u8(len) name: names are at most 255 bytes (the map store allows far fewer).
void AppendShortString(std::string* k, std::string_view s) {
  k->push_back(static_cast<char>(static_cast<unsigned char>(s.size())));
  k->append(s);
}

}  // namespace

std::string MapRecord(std::string_view name) {
  std::string k(1, kMapRecordTag);
  k.append(name);
  return k;
}
std::string MapRecordBegin() { return std::string(1, kMapRecordTag); }
std::string MapRecordEnd() { return std::string(1, kMapRecordTag + 1); }
std::optional<std::string_view> ParseMapRecord(std::string_view key) {
  if (key.size() < 2 || key[0] != kMapRecordTag) return std::nullopt;
  return key.substr(1);
}

std::string Tombstone(uint32_t map_id) {
  std::string k(1, kTombstoneTag);
  AppendBe32(&k, map_id);
  return k;
}
std::string TombstoneBegin() { return std::string(1, kTombstoneTag); }
std::string TombstoneEnd() { return std::string(1, kTombstoneTag + 1); }
std::optional<uint32_t> ParseTombstone(std::string_view key) {
  if (key.size() != 5 || key[0] != kTombstoneTag) return std::nullopt;
  return ReadBe32(key.data() + 1);
}

std::string Counter(std::string_view name) {
  std::string k(1, kCounterTag);
  k.append(name);
  return k;
}

std::string ManifestOfMap(uint32_t map) {
  std::string k(1, kManifestTag);
  AppendBe32(&k, map);
  return k;
}
std::string ManifestOfTraverse(uint32_t map, std::string_view traverse) {
  std::string k = ManifestOfMap(map);
  AppendShortString(&k, traverse);
  return k;
}
std::string Manifest(uint32_t map, std::string_view traverse, uint64_t offset) {
  std::string k = ManifestOfTraverse(map, traverse);
  AppendBe64(&k, offset);
  return k;
}
std::string ManifestBegin() { return std::string(1, kManifestTag); }
std::string ManifestEnd() { return std::string(1, kManifestTag + 1); }
std::optional<ManifestKey> ParseManifest(std::string_view key) {
  // 'S' be32 u8 name be64
  if (key.size() < 6 || key[0] != kManifestTag) return std::nullopt;
  const size_t len = static_cast<unsigned char>(key[5]);
  if (key.size() != 6 + len + 8) return std::nullopt;
  ManifestKey m;
  m.map = ReadBe32(key.data() + 1);
  m.traverse = std::string(key.substr(6, len));
  m.offset = ReadBe64(key.data() + 6 + len);
  return m;
}

std::string VectorsOfMap(uint32_t map) { return Be32(map); }
std::string VectorsOfTraverse(uint32_t map, uint32_t traverse) {
  std::string k = Be32(map);
  AppendBe32(&k, traverse);
  return k;
}
std::string Vector(uint32_t map, uint32_t traverse, uint64_t row) {
  std::string k = VectorsOfTraverse(map, traverse);
  AppendBe64(&k, row);
  return k;
}
std::optional<VectorKey> ParseVector(std::string_view key) {
  if (key.size() != 16) return std::nullopt;
  return VectorKey{ReadBe32(key.data()), ReadBe32(key.data() + 4), ReadBe64(key.data() + 8)};
}

std::string BlobsOfMap(uint32_t map) { return Be32(map); }
std::string Blob(uint32_t map, BlobKind kind, uint32_t traverse) {
  std::string k = BlobsOfMap(map);
  k.push_back(static_cast<char>(kind));
  AppendBe32(&k, traverse);
  return k;
}

std::string PrefixEnd(std::string p) {
  while (!p.empty()) {
    const unsigned char c = static_cast<unsigned char>(p.back());
    if (c != 0xFF) {
      p.back() = static_cast<char>(c + 1);
      return p;
    }
    p.pop_back();
  }
  return p;
}

}  // namespace keys
}  // namespace deltamap::storage
