#include "deltamap/api/wire.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>

#include "wire_json.h"

namespace deltamap::api::wire {

// ---- Field readers.

Status ReadInt(const Json& j, const char* key, int64_t lo, int64_t hi, int64_t* out) {
  const auto it = j.find(key);
  if (it == j.end()) return Status::Ok();
  bool ok = false;
  int64_t v = 0;
  if (it->is_number_unsigned()) {
    const uint64_t u = it->get<uint64_t>();
    ok = u <= static_cast<uint64_t>(hi) && (lo <= 0 || u >= static_cast<uint64_t>(lo));
    v = static_cast<int64_t>(u);
  } else if (it->is_number_integer()) {
    v = it->get<int64_t>();
    ok = v >= lo && v <= hi;
  }
  if (!ok) {
    return Status::InvalidArgument(std::string("'") + key + "' must be an integer in [" + std::to_string(lo) + ", " +
                                   std::to_string(hi) + "]");
  }
  *out = v;
  return Status::Ok();
}

Status ReadUint(const Json& j, const char* key, uint64_t* out) {
  const auto it = j.find(key);
  if (it == j.end()) return Status::Ok();
  if (!it->is_number_unsigned())
    return Status::InvalidArgument(std::string("'") + key + "' must be a non-negative integer");
  *out = it->get<uint64_t>();
  return Status::Ok();
}

Status ReadString(const Json& j, const char* key, std::string* out) {
  const auto it = j.find(key);
  if (it == j.end()) return Status::Ok();
  if (!it->is_string()) return Status::InvalidArgument(std::string("'") + key + "' must be a string");
  *out = it->get<std::string>();
  return Status::Ok();
}

Status ReadBool(const Json& j, const char* key, bool* out) {
  const auto it = j.find(key);
  if (it == j.end()) return Status::Ok();
  if (!it->is_boolean()) return Status::InvalidArgument(std::string("'") + key + "' must be true or false");
  *out = it->get<bool>();
  return Status::Ok();
}

Status ReadDouble(const Json& j, const char* key, double* out) {
  const auto it = j.find(key);
  if (it == j.end()) return Status::Ok();
  if (!it->is_number() || !std::isfinite(it->get<double>())) {
    return Status::InvalidArgument(std::string("'") + key + "' must be a finite number");
  }
  *out = it->get<double>();
  return Status::Ok();
}

Status ReadFloat(const Json& j, const char* key, float* out) {
  double v = *out;
  DELTAMAP_RETURN_IF_ERROR(ReadDouble(j, key, &v));
  *out = static_cast<float>(v);
  return Status::Ok();
}

namespace {

// The deepest nesting of arrays and objects in a JSON text and an upper
// bound on its number of values (strings skipped), found without building
// anything: the parser's tree costs ~80 bytes per level and ~16 bytes per
// value, and nlohmann's tree cannot even be freed once memory has run out.
struct JsonShape {
  size_t depth = 0;
  size_t values = 1;
};
JsonShape ScanJson(std::string_view t) {
  JsonShape out;
  size_t depth = 0;
  bool in_string = false;
  for (size_t i = 0; i < t.size(); ++i) {
    const char c = t[i];
    if (in_string) {
      if (c == '\\')
        ++i;
      else if (c == '"')
        in_string = false;
    } else if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      out.depth = std::max(out.depth, ++depth);
      ++out.values;
    } else if ((c == ']' || c == '}') && depth > 0) {
      --depth;
    } else if (c == ',') {
      ++out.values;
    }
  }
  return out;
}

}  // namespace

Result<Json> ParseObject(std::string_view body) {
  const JsonShape shape = ScanJson(body);
  if (shape.depth > kMaxJsonDepth) {
    return Status::InvalidArgument("JSON body nests deeper than " + std::to_string(kMaxJsonDepth) + " levels");
  }
  if (shape.values > kMaxJsonValues) {
    return Status::InvalidArgument("JSON body has more than " + std::to_string(kMaxJsonValues) +
                                   " values; send descriptors as .npy or raw with X-Shape");
  }
  Json j = Json::parse(body.begin(), body.end(), nullptr, false);
  if (j.is_discarded() || !j.is_object()) return Status::InvalidArgument("malformed JSON body: expected an object");
  return j;
}

namespace {

constexpr int64_t kIntMax = std::numeric_limits<int32_t>::max();
constexpr int64_t kIntMin = std::numeric_limits<int32_t>::min();

OJson TraverseJson(const TraverseInfo& t) {
  OJson j = {{"name", t.name},
             {"frames", t.frames},
             {"vectors", t.rows},
             {"first_centre", t.first_centre},
             {"has_positions", t.has_positions}};
  if (t.frames_crc32) j["frames_crc32"] = *t.frames_crc32;
  return j;
}

OJson MapStatusJson(const MapStatus& s) {
  OJson t = OJson::array();
  for (const auto& x : s.traverses) t.push_back(TraverseJson(x));
  OJson staging = OJson::array();
  for (const auto& [name, n] : s.staging) staging.push_back({{"traverse", name}, {"contiguous_frames", n}});
  OJson j = {{"name", s.name},
          {"state", MapStateName(s.state)},
          {"progress", s.progress},
          {"phase", s.phase},
          {"message", s.message},
          {"generation", s.generation},
          {"frames", s.frames},
          {"traverses", t},
          {"staging", staging},
          {"config", MapConfigJson(s.config)},
          {"stored_dim", s.stored_dim},
          {"explained_variance", static_cast<float>(s.explained_variance)},
          {"index", s.index_description},
          {"builds_queued", s.builds_queued},
          {"storage_error", s.storage_error}};
  if (s.replicas) j["replicas"] = *s.replicas;
  return j;
}

Result<MapState> ParseMapState(const std::string& s) {
  for (MapState m :
       {MapState::kEmpty, MapState::kIngesting, MapState::kBuilding, MapState::kReady, MapState::kFailed}) {
    if (s == MapStateName(m)) return m;
  }
  return Status::InvalidArgument("unknown map state '" + s + "'");
}

Status TraverseFromJson(const Json& j, TraverseInfo* t) {
  if (!j.is_object()) return Status::InvalidArgument("a traverse must be an object");
  DELTAMAP_RETURN_IF_ERROR(ReadString(j, "name", &t->name));
  DELTAMAP_RETURN_IF_ERROR(ReadUint(j, "frames", &t->frames));
  DELTAMAP_RETURN_IF_ERROR(ReadUint(j, "vectors", &t->rows));
  DELTAMAP_RETURN_IF_ERROR(ReadInt(j, "first_centre", 0, std::numeric_limits<int64_t>::max(), &t->first_centre));
  if (j.contains("frames_crc32")) {
    uint64_t crc = 0;
    DELTAMAP_RETURN_IF_ERROR(ReadUint(j, "frames_crc32", &crc));
    if (crc > UINT32_MAX) return Status::InvalidArgument("'frames_crc32' must fit 32 bits");
    t->frames_crc32 = static_cast<uint32_t>(crc);
  }
  return ReadBool(j, "has_positions", &t->has_positions);
}

Status StagingFromJson(const Json& j, MapStatus* s) {
  const auto it = j.find("staging");
  if (it == j.end()) return Status::Ok();
  if (!it->is_array()) return Status::InvalidArgument("'staging' must be an array");
  for (const Json& x : *it) {
    if (!x.is_object()) return Status::InvalidArgument("a staging entry must be an object");
    std::string name;
    uint64_t n = 0;
    DELTAMAP_RETURN_IF_ERROR(ReadString(x, "traverse", &name));
    DELTAMAP_RETURN_IF_ERROR(ReadUint(x, "contiguous_frames", &n));
    s->staging.emplace_back(name, n);
  }
  return Status::Ok();
}

Result<MapStatus> MapStatusFromJson(const Json& j) {
  if (!j.is_object()) return Status::InvalidArgument("a map status must be an object");
  MapStatus s;
  std::string state = "empty";
  DELTAMAP_RETURN_IF_ERROR(ReadString(j, "name", &s.name));
  DELTAMAP_RETURN_IF_ERROR(ReadString(j, "state", &state));
  DELTAMAP_ASSIGN_OR_RETURN(s.state, ParseMapState(state));
  DELTAMAP_RETURN_IF_ERROR(ReadDouble(j, "progress", &s.progress));
  DELTAMAP_RETURN_IF_ERROR(ReadString(j, "phase", &s.phase));
  DELTAMAP_RETURN_IF_ERROR(ReadString(j, "message", &s.message));
  DELTAMAP_RETURN_IF_ERROR(ReadUint(j, "generation", &s.generation));
  DELTAMAP_RETURN_IF_ERROR(ReadUint(j, "frames", &s.frames));
  DELTAMAP_RETURN_IF_ERROR(ReadIntAs(j, "stored_dim", 0, kIntMax, &s.stored_dim));
  DELTAMAP_RETURN_IF_ERROR(ReadDouble(j, "explained_variance", &s.explained_variance));
  DELTAMAP_RETURN_IF_ERROR(ReadString(j, "index", &s.index_description));
  DELTAMAP_RETURN_IF_ERROR(ReadUint(j, "builds_queued", &s.builds_queued));
  DELTAMAP_RETURN_IF_ERROR(ReadString(j, "storage_error", &s.storage_error));
  if (j.contains("replicas")) {
    uint32_t r = 0;
    DELTAMAP_RETURN_IF_ERROR(ReadIntAs(j, "replicas", 0, UINT32_MAX, &r));
    s.replicas = r;
  }
  if (j.contains("config")) DELTAMAP_RETURN_IF_ERROR(MapConfigFromJson(j["config"], &s.config));
  if (j.contains("traverses")) {
    if (!j["traverses"].is_array()) return Status::InvalidArgument("'traverses' must be an array");
    for (const Json& t : j["traverses"]) {
      s.traverses.emplace_back();
      DELTAMAP_RETURN_IF_ERROR(TraverseFromJson(t, &s.traverses.back()));
    }
  }
  DELTAMAP_RETURN_IF_ERROR(StagingFromJson(j, &s));
  return s;
}

}  // namespace

std::string Dump(const OJson& j) { return j.dump(-1, ' ', false, OJson::error_handler_t::replace); }

// ---- Map config.

OJson MapConfigJson(const MapConfig& c) {
  return {{"dim", c.dim},
          {"descriptor", index::DescriptorOpName(c.descriptor)},
          {"delta_length", c.delta_length},
          {"pca_components", c.pca_components},
          {"seqmatch_length", c.seqmatch_length},
          {"index", IndexChoiceName(c.index)},
          {"sequence", SequenceMethodName(c.sequence)},
          {"whiten", c.whiten},
          {"flann",
           {{"branching", c.flann.branching},
            {"iterations", c.flann.iterations},
            {"trees", c.flann.trees},
            {"checks", c.flann.checks}}}};
}

Status MapConfigFromJson(const Json& j, MapConfig* c) {
  if (!j.is_object()) return Status::InvalidArgument("the map config must be a JSON object");
  if (!j.contains("dim")) return Status::InvalidArgument("'dim' (a positive integer) is required");
  DELTAMAP_RETURN_IF_ERROR(ReadIntAs(j, "dim", 1, std::numeric_limits<uint32_t>::max(), &c->dim));
  std::string op = index::DescriptorOpName(c->descriptor), idx = IndexChoiceName(c->index);
  DELTAMAP_RETURN_IF_ERROR(ReadString(j, "descriptor", &op));
  DELTAMAP_ASSIGN_OR_RETURN(c->descriptor, index::ParseDescriptorOp(op));
  DELTAMAP_RETURN_IF_ERROR(ReadIntAs(j, "delta_length", kIntMin, kIntMax, &c->delta_length));
  DELTAMAP_RETURN_IF_ERROR(ReadIntAs(j, "pca_components", kIntMin, kIntMax, &c->pca_components));
  DELTAMAP_RETURN_IF_ERROR(ReadIntAs(j, "seqmatch_length", kIntMin, kIntMax, &c->seqmatch_length));
  DELTAMAP_RETURN_IF_ERROR(ReadString(j, "index", &idx));
  DELTAMAP_ASSIGN_OR_RETURN(c->index, ParseIndexChoice(idx));
  std::string seq = SequenceMethodName(c->sequence);
  DELTAMAP_RETURN_IF_ERROR(ReadString(j, "sequence", &seq));
  DELTAMAP_ASSIGN_OR_RETURN(c->sequence, ParseSequenceMethod(seq));
  DELTAMAP_RETURN_IF_ERROR(ReadBool(j, "whiten", &c->whiten));
  const auto f = j.find("flann");
  if (f == j.end()) return Status::Ok();
  if (!f->is_object()) return Status::InvalidArgument("'flann' must be an object");
  DELTAMAP_RETURN_IF_ERROR(ReadIntAs(*f, "branching", kIntMin, kIntMax, &c->flann.branching));
  DELTAMAP_RETURN_IF_ERROR(ReadIntAs(*f, "iterations", kIntMin, kIntMax, &c->flann.iterations));
  DELTAMAP_RETURN_IF_ERROR(ReadIntAs(*f, "trees", kIntMin, kIntMax, &c->flann.trees));
  return ReadIntAs(*f, "checks", kIntMin, kIntMax, &c->flann.checks);
}

std::string EncodeMapConfig(const MapConfig& c) { return Dump(MapConfigJson(c)); }

Result<MapConfig> DecodeMapConfig(std::string_view body) {
  DELTAMAP_ASSIGN_OR_RETURN(Json j, ParseObject(body.empty() ? std::string_view("{}") : body));
  MapConfig c;
  DELTAMAP_RETURN_IF_ERROR(MapConfigFromJson(j, &c));
  return c;
}

// ---- Errors.

std::string EncodeError(const ErrorBody& e) {
  OJson err = {{"code", e.code}, {"message", e.message}, {"request_id", e.request_id}};
  if (e.expected_seq) err["expected_seq"] = *e.expected_seq;
  if (e.writer) err["writer"] = *e.writer;
  if (e.writer_address) err["writer_address"] = *e.writer_address;
  return Dump(OJson{{"error", err}});
}

Result<ErrorBody> DecodeError(std::string_view body) {
  DELTAMAP_ASSIGN_OR_RETURN(Json j, ParseObject(body));
  if (!j.contains("error") || !j["error"].is_object()) return Status::InvalidArgument("no 'error' object");
  const Json& e = j["error"];
  ErrorBody out;
  DELTAMAP_RETURN_IF_ERROR(ReadString(e, "code", &out.code));
  DELTAMAP_RETURN_IF_ERROR(ReadString(e, "message", &out.message));
  DELTAMAP_RETURN_IF_ERROR(ReadString(e, "request_id", &out.request_id));
  if (e.contains("expected_seq")) {
    uint64_t v = 0;
    DELTAMAP_RETURN_IF_ERROR(ReadUint(e, "expected_seq", &v));
    out.expected_seq = v;
  }
  return out;
}

// ---- Maps.

std::string EncodeMapStatus(const MapStatus& s) { return Dump(MapStatusJson(s)); }

Result<MapStatus> DecodeMapStatus(std::string_view body) {
  DELTAMAP_ASSIGN_OR_RETURN(Json j, ParseObject(body));
  return MapStatusFromJson(j);
}

std::string EncodeMapList(const std::vector<MapStatus>& maps) {
  OJson list = OJson::array();
  for (const auto& s : maps) list.push_back(MapStatusJson(s));
  return Dump(OJson{{"maps", list}});
}

Result<std::vector<MapStatus>> DecodeMapList(std::string_view body) {
  DELTAMAP_ASSIGN_OR_RETURN(Json j, ParseObject(body));
  if (!j.contains("maps") || !j["maps"].is_array()) return Status::InvalidArgument("no 'maps' array");
  std::vector<MapStatus> out;
  for (const Json& m : j["maps"]) {
    DELTAMAP_ASSIGN_OR_RETURN(MapStatus s, MapStatusFromJson(m));
    out.push_back(std::move(s));
  }
  return out;
}

std::string EncodeTraverseList(const std::vector<TraverseInfo>& traverses) {
  OJson t = OJson::array();
  for (const auto& x : traverses) t.push_back(TraverseJson(x));
  return Dump(OJson{{"traverses", t}});
}

// ---- Uploads.

std::string EncodeChunkAck(const ChunkResult& r) {
  return Dump(OJson{{"offset", r.offset}, {"rows", r.rows}, {"duplicate", r.duplicate}, {"contiguous", r.contiguous}});
}

std::string EncodeBuildAccepted(const BuildAccepted& b) {
  OJson j = {{"map", b.map}, {"traverse", b.traverse}, {"state", b.state}, {"queued", b.queued}};
  if (b.frames) j["frames"] = *b.frames;
  return Dump(j);
}

// ---- Frames.

Result<index::Matrix> DecodeDescriptorsJson(std::string_view body, const char* key, uint32_t dim,
                                            std::optional<uint64_t>* seq) {
  DELTAMAP_ASSIGN_OR_RETURN(Json j, ParseObject(body));
  if (seq && j.contains("seq")) {
    uint64_t v = 0;
    DELTAMAP_RETURN_IF_ERROR(ReadUint(j, "seq", &v));
    *seq = v;
  }
  const auto rows = j.find(key);
  if (rows == j.end() || !rows->is_array() || rows->empty()) {
    return Status::InvalidArgument(std::string("JSON body needs a non-empty '") + key + "' array of arrays");
  }
  const size_t d = (*rows)[0].is_array() ? (*rows)[0].size() : 0;
  if (d == 0) return Status::InvalidArgument(std::string("'") + key + "' rows must be non-empty arrays of numbers");
  if (dim && d != dim) {
    return Status::Unprocessable("dimension mismatch: expected " + std::to_string(dim) + " values per row, got " +
                                 std::to_string(d));
  }
  index::Matrix m(rows->size(), d);
  for (size_t r = 0; r < rows->size(); ++r) {
    const Json& row = (*rows)[r];
    if (!row.is_array() || row.size() != d) {
      return Status::InvalidArgument("row " + std::to_string(r) + " has a different length from row 0");
    }
    for (size_t c = 0; c < d; ++c) {
      if (!row[c].is_number()) return Status::InvalidArgument("row " + std::to_string(r) + " has a non-number");
      m.at(r, c) = row[c].get<float>();
    }
  }
  return m;
}

// ---- Small answers.

std::string PrettyJson(std::string_view body) {
  const Json j = Json::parse(body.begin(), body.end(), nullptr, false);
  return j.is_discarded() ? std::string(body) : j.dump(2);
}

std::string EncodeNamed(std::string_view key, std::string_view value) {
  return Dump(OJson{{std::string(key), std::string(value)}});
}

std::string EncodeMapTraverse(std::string_view map, std::string_view traverse) {
  return Dump(OJson{{"map", std::string(map)}, {"traverse", std::string(traverse)}});
}

std::string EncodeLiveness() { return Dump(OJson{{"status", "ok"}}); }

std::string EncodeVersion(std::string_view version) {
  return Dump(OJson{{"version", std::string(version)}, {"api", "v1"}});
}

std::string EncodeReadiness(std::string_view status, const std::vector<std::pair<std::string, std::string>>& maps,
                            std::string_view reason) {
  OJson m = OJson::object();
  for (const auto& [name, state] : maps) m[name] = state;
  OJson j = {{"status", std::string(status)}, {"maps", m}};
  if (!reason.empty()) j["reason"] = std::string(reason);
  return Dump(j);
}

}  // namespace deltamap::api::wire
