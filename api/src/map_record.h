// The persisted map record (meta column family, key keys::MapRecord(name)):
// a map's id, configuration, generation and committed traverses, as JSON
// (docs/storage_format.md, "Map record"). The config inside is written by the
// wire codec's MapConfigJson, the one encoder of a map config.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "deltamap/api/map_types.h"
#include "deltamap/base/status.h"

namespace deltamap::api {

inline constexpr int kMapRecordFormat = 1;

struct MapRecord {
  uint32_t id = 0;
  MapConfig config;
  uint64_t generation = 0;
  uint32_t stored_dim = 0;  // 0 until the first commit
  uint32_t next_traverse = 0;
  std::vector<TraverseInfo> traverses;  // row_offset is derived on decode
  std::string index_type = "exact";
};

std::string EncodeMapRecord(const MapRecord& r);
// kCorruption for anything that is not a format-1 record.
Result<MapRecord> DecodeMapRecord(std::string_view bytes);

// Position of a committed traverse in r.traverses, or -1.
int64_t FindTraverse(const MapRecord& r, const std::string& name);

}  // namespace deltamap::api
