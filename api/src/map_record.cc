#include "map_record.h"

#include <algorithm>

#include "wire_json.h"

namespace deltamap::api {

using wire::Json;
using wire::OJson;

std::string EncodeMapRecord(const MapRecord& r) {
  OJson t = OJson::array();
  for (const auto& ti : r.traverses) {
    t.push_back({{"id", ti.id},
                 {"name", ti.name},
                 {"frames", ti.frames},
                 {"first_centre", ti.first_centre},
                 {"rows", ti.rows},
                 {"has_positions", ti.has_positions},
                 {"has_frame_ids", ti.has_frame_ids},
                 {"delta_norm", ti.delta_norm}});
    if (ti.frames_crc32) t.back()["frames_crc32"] = *ti.frames_crc32;
  }
  const OJson j = {{"format", kMapRecordFormat},
                   {"id", r.id},
                   {"config", wire::MapConfigJson(r.config)},
                   {"generation", r.generation},
                   {"stored_dim", r.stored_dim},
                   {"next_traverse", r.next_traverse},
                   {"traverses", t},
                   {"index_type", r.index_type}};
  return j.dump();
}

namespace {

TraverseInfo DecodeTraverse(const Json& t) {  // throws on a missing or mistyped field
  TraverseInfo ti;
  ti.id = t.at("id").get<uint32_t>();
  ti.name = t.at("name").get<std::string>();
  ti.frames = t.at("frames").get<uint64_t>();
  ti.first_centre = t.at("first_centre").get<int64_t>();
  ti.rows = t.at("rows").get<uint64_t>();
  ti.has_positions = t.at("has_positions").get<bool>();
  ti.has_frame_ids = t.value("has_frame_ids", false);
  ti.delta_norm = t.value("delta_norm", 0.0);
  if (t.contains("frames_crc32")) ti.frames_crc32 = t.at("frames_crc32").get<uint32_t>();
  return ti;
}

}  // namespace

Result<MapRecord> DecodeMapRecord(std::string_view bytes) {
  const Json j = Json::parse(bytes.begin(), bytes.end(), nullptr, false);
  if (j.is_discarded() || !j.is_object()) return Status::Corruption("map record is not JSON");
  MapRecord r;
  try {
    if (j.at("format").get<int>() != kMapRecordFormat) return Status::Corruption("map record format is not 1");
    r.id = j.at("id").get<uint32_t>();
    // Records written before maps had a sequence method keep SeqMatch, the
    // one their sessions used.
    r.config.sequence = SequenceMethod::kSeqMatch;
    if (Status s = wire::MapConfigFromJson(j.at("config"), &r.config); !s.ok()) {
      return Status::Corruption("map config: " + s.message());
    }
    r.generation = j.at("generation").get<uint64_t>();
    r.stored_dim = j.at("stored_dim").get<uint32_t>();
    r.next_traverse = j.at("next_traverse").get<uint32_t>();
    r.index_type = j.at("index_type").get<std::string>();
    for (const auto& t : j.at("traverses")) r.traverses.push_back(DecodeTraverse(t));
  } catch (const std::exception& e) {
    return Status::Corruption(std::string("map record: ") + e.what());
  }
  AssignRowOffsets(&r.traverses);
  return r;
}

int64_t FindTraverse(const MapRecord& r, const std::string& name) {
  const auto it =
      std::find_if(r.traverses.begin(), r.traverses.end(), [&](const TraverseInfo& t) { return t.name == name; });
  return it == r.traverses.end() ? -1 : static_cast<int64_t>(it - r.traverses.begin());
}

}  // namespace deltamap::api
