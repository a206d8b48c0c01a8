#include "deltamap/api/map_store.h"

#include <nlohmann/json.hpp>

#include <malloc.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <map>
#include <mutex>
#include <shared_mutex>

#include "deltamap/base/bytes.h"
#include "deltamap/storage/kv_store.h"

namespace deltamap::api {

using nlohmann::json;
using storage::Cf;
using storage::KvStore;
namespace keys = storage::keys;

const char* MapStateName(MapState s) {
  switch (s) {
    case MapState::kEmpty: return "empty";
    case MapState::kIngesting: return "ingesting";
    case MapState::kBuilding: return "building";
    case MapState::kReady: return "ready";
    case MapState::kFailed: return "failed";
  }
  return "?";
}

const char* IndexChoiceName(IndexChoice c) {
  switch (c) {
    case IndexChoice::kAuto: return "auto";
    case IndexChoice::kExact: return "exact";
    case IndexChoice::kFlann: return "flann";
  }
  return "?";
}

Result<IndexChoice> ParseIndexChoice(const std::string& s) {
  if (s == "auto") return IndexChoice::kAuto;
  if (s == "exact") return IndexChoice::kExact;
  if (s == "flann") return IndexChoice::kFlann;
  return Status::InvalidArgument("index must be auto, exact or flann, got '" + s + "'");
}

bool MapConfig::operator==(const MapConfig& o) const {
  return dim == o.dim && descriptor == o.descriptor && delta_length == o.delta_length &&
         pca_components == o.pca_components && seqmatch_length == o.seqmatch_length && index == o.index &&
         flann.branching == o.flann.branching && flann.iterations == o.flann.iterations &&
         flann.trees == o.flann.trees && flann.checks == o.flann.checks;
}

Status ValidateMapConfig(const MapConfig& c) {
  if (c.dim < 1 || c.dim > 65536) return Status::InvalidArgument("dim must be in [1, 65536]");
  if (c.descriptor != index::DescriptorOp::kRaw) DELTAMAP_RETURN_IF_ERROR(index::ValidateLength(c.descriptor, c.delta_length));
  if (c.pca_components < 0 || c.pca_components > 4096) return Status::InvalidArgument("pca_components must be in [0, 4096]");
  if (c.seqmatch_length < 1 || c.seqmatch_length > 1000) return Status::InvalidArgument("seqmatch_length must be in [1, 1000]");
  if (c.flann.branching < 2 || c.flann.iterations < 1 || c.flann.trees < 1 || c.flann.checks < 0) {
    return Status::InvalidArgument("bad FLANN parameters");
  }
  return Status::Ok();
}

std::pair<size_t, int64_t> MapSnapshot::Locate(uint64_t row) const {
  size_t t = static_cast<size_t>(std::upper_bound(segment_starts.begin(), segment_starts.end(), static_cast<int64_t>(row)) -
                                 segment_starts.begin()) - 1;
  const TraverseInfo& ti = traverses[t];
  return {t, ti.first_centre + static_cast<int64_t>(row - ti.row_offset)};
}

namespace {

constexpr int kRecordFormat = 1;

bool ValidName(const std::string& s) {
  if (s.empty() || s.size() > 64) return false;
  for (char c : s) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.')) return false;
  }
  return true;
}
Status CheckName(const std::string& what, const std::string& s) {
  if (!ValidName(s)) return Status::InvalidArgument(what + " name must be 1-64 characters of [A-Za-z0-9_.-]");
  return Status::Ok();
}

json ConfigToJson(const MapConfig& c) {
  return {{"dim", c.dim},
          {"descriptor", index::DescriptorOpName(c.descriptor)},
          {"delta_length", c.delta_length},
          {"pca_components", c.pca_components},
          {"seqmatch_length", c.seqmatch_length},
          {"index", IndexChoiceName(c.index)},
          {"flann", {{"branching", c.flann.branching}, {"iterations", c.flann.iterations}, {"trees", c.flann.trees},
                     {"checks", c.flann.checks}}}};
}

Result<MapConfig> ConfigFromJson(const json& j) {
  MapConfig c;
  try {
    c.dim = j.at("dim").get<uint32_t>();
    DELTAMAP_ASSIGN_OR_RETURN(c.descriptor, index::ParseDescriptorOp(j.at("descriptor").get<std::string>()));
    c.delta_length = j.at("delta_length").get<int>();
    c.pca_components = j.at("pca_components").get<int>();
    c.seqmatch_length = j.at("seqmatch_length").get<int>();
    DELTAMAP_ASSIGN_OR_RETURN(c.index, ParseIndexChoice(j.at("index").get<std::string>()));
    const json& f = j.at("flann");
    c.flann.branching = f.at("branching").get<int>();
    c.flann.iterations = f.at("iterations").get<int>();
    c.flann.trees = f.at("trees").get<int>();
    c.flann.checks = f.at("checks").get<int>();
  } catch (const std::exception& e) {
    return Status::Corruption(std::string("map config: ") + e.what());
  }
  return c;
}

// The persistent map record (meta CF, 'M' + name).
struct Record {
  uint32_t id = 0;
  MapConfig config;
  uint64_t generation = 0;
  uint32_t stored_dim = 0;  // 0 until the first commit
  uint32_t next_traverse = 0;
  std::vector<TraverseInfo> traverses;  // row_offset is derived
  std::string index_type = "exact";
};

std::string EncodeRecord(const Record& r) {
  json t = json::array();
  for (const auto& ti : r.traverses) {
    t.push_back({{"id", ti.id}, {"name", ti.name}, {"frames", ti.frames}, {"first_centre", ti.first_centre},
                 {"rows", ti.rows}, {"has_positions", ti.has_positions}, {"has_frame_ids", ti.has_frame_ids}});
  }
  json j = {{"format", kRecordFormat}, {"id", r.id},           {"config", ConfigToJson(r.config)},
            {"generation", r.generation}, {"stored_dim", r.stored_dim}, {"next_traverse", r.next_traverse},
            {"traverses", t}, {"index_type", r.index_type}};
  return j.dump();
}

Result<Record> DecodeRecord(std::string_view bytes) {
  json j = json::parse(bytes.begin(), bytes.end(), nullptr, false);
  if (j.is_discarded() || !j.is_object()) return Status::Corruption("map record is not JSON");
  Record r;
  try {
    if (j.at("format").get<int>() != kRecordFormat) return Status::Corruption("map record format is not 1");
    r.id = j.at("id").get<uint32_t>();
    DELTAMAP_ASSIGN_OR_RETURN(r.config, ConfigFromJson(j.at("config")));
    r.generation = j.at("generation").get<uint64_t>();
    r.stored_dim = j.at("stored_dim").get<uint32_t>();
    r.next_traverse = j.at("next_traverse").get<uint32_t>();
    r.index_type = j.at("index_type").get<std::string>();
    uint64_t off = 0;
    for (const auto& t : j.at("traverses")) {
      TraverseInfo ti;
      ti.id = t.at("id").get<uint32_t>();
      ti.name = t.at("name").get<std::string>();
      ti.frames = t.at("frames").get<uint64_t>();
      ti.first_centre = t.at("first_centre").get<int64_t>();
      ti.rows = t.at("rows").get<uint64_t>();
      ti.has_positions = t.at("has_positions").get<bool>();
      ti.has_frame_ids = t.value("has_frame_ids", false);
      ti.row_offset = off;
      off += ti.rows;
      r.traverses.push_back(ti);
    }
  } catch (const std::exception& e) {
    return Status::Corruption(std::string("map record: ") + e.what());
  }
  return r;
}

// Staging chunk value: be32 rows, be32 dim, be64 Hash64(payload), float32 payload.
constexpr size_t kChunkHead = 16;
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
  if (d != dim || v.size() != kChunkHead + static_cast<size_t>(rows) * d * 4) return Status::Corruption("staged chunk has a bad shape");
  if (Hash64(v.data() + kChunkHead, v.size() - kChunkHead) != h) return Status::Corruption("staged chunk checksum mismatch");
  out->Resize(rows, d);
  std::memcpy(out->data(), v.data() + kChunkHead, v.size() - kChunkHead);
  return Status::Ok();
}

// Staging manifest entry (meta CF): 'S' be32 map, u8 len, traverse, be64 offset -> be32 rows, be64 hash.
std::string ManifestPrefix(uint32_t map) {
  std::string k = "S";
  storage::AppendBe32(&k, map);
  return k;
}
std::string ManifestTraverse(uint32_t map, const std::string& t) {
  std::string k = ManifestPrefix(map);
  k.push_back(static_cast<char>(t.size()));
  k += t;
  return k;
}
std::string ManifestKey(uint32_t map, const std::string& t, uint64_t offset) {
  std::string k = ManifestTraverse(map, t);
  storage::AppendBe64(&k, offset);
  return k;
}

struct ChunkMeta {
  uint64_t rows;
  uint64_t hash;
};
using Manifest = std::map<uint64_t, ChunkMeta>;  // offset -> chunk

uint64_t Contiguous(const Manifest& m) {
  uint64_t next = 0;
  for (const auto& [off, c] : m) {
    if (off != next) break;
    next += c.rows;
  }
  return next;
}

std::string VectorValue(const float* v, size_t k) { return std::string(reinterpret_cast<const char*>(v), k * 4); }

}  // namespace

struct MapStore::Impl {
  MapStoreOptions opts;
  std::unique_ptr<KvStore> kv;

  struct Entry {
    Record record;
    std::shared_ptr<const MapSnapshot> snapshot;
    MapState state = MapState::kEmpty;
    std::string phase, message;
    double progress = 0.0;
    std::map<std::string, Manifest> staging;
    std::mutex write_mu;  // serialises writes to this map
    bool deleted = false;
  };
  mutable std::mutex mu;  // guards maps and every Entry's fields except write_mu
  std::map<std::string, std::shared_ptr<Entry>> maps;
  uint32_t next_map_id = 1;

  void Log(const std::string& ev, const std::string& map, const std::string& detail) const {
    if (opts.log) opts.log(ev, map, detail);
  }

  std::shared_ptr<Entry> Find(const std::string& name) const {
    std::lock_guard<std::mutex> l(mu);
    auto it = maps.find(name);
    return it == maps.end() ? nullptr : it->second;
  }

  Result<std::shared_ptr<Entry>> Require(const std::string& name) const {
    auto e = Find(name);
    if (!e) return Status::NotFound("map '" + name + "' does not exist");
    return e;
  }

  index::IndexOptions ResolveIndex(const MapConfig& c, uint64_t rows) const {
    index::IndexOptions o = c.flann;
    const bool flann = c.index == IndexChoice::kFlann || (c.index == IndexChoice::kAuto && rows > opts.exact_max_rows);
    o.type = flann ? index::IndexType::kFlannKMeans : index::IndexType::kExact;
    return o;
  }

  static MapState StateOf(const Entry& e) {
    if (e.state == MapState::kFailed || e.state == MapState::kBuilding) return e.state;
    if (e.snapshot && e.snapshot->index) return MapState::kReady;
    if (!e.staging.empty()) return MapState::kIngesting;
    return MapState::kEmpty;
  }

  MapStatus StatusOf(const std::string& name, const Entry& e) const {
    MapStatus s;
    s.name = name;
    s.state = StateOf(e);
    s.progress = e.progress;
    s.phase = e.phase;
    s.message = e.message;
    s.generation = e.record.generation;
    s.config = e.record.config;
    s.stored_dim = e.record.stored_dim;
    s.traverses = e.record.traverses;
    for (const auto& t : e.record.traverses) s.frames += t.rows;
    if (e.snapshot) {
      if (e.snapshot->pca) s.explained_variance = e.snapshot->pca->explained_variance_ratio();
      if (e.snapshot->index) s.index_description = e.snapshot->index->Describe();
    }
    for (const auto& [t, m] : e.staging) s.staging.emplace_back(t, Contiguous(m));
    return s;
  }

  // Reads every committed vector of a record into one matrix (row order =
  // traverse order, then frame order). Any bad record is kCorruption.
  Status LoadVectors(const Record& r, index::Matrix* out) const {
    uint64_t total = 0;
    for (const auto& t : r.traverses) total += t.rows;
    const size_t k = r.stored_dim;
    out->Resize(total, k);
    for (const auto& t : r.traverses) {
      uint64_t expect = 0;
      Status bad = Status::Ok();
      const std::string p = keys::VectorsOfTraverse(r.id, t.id);
      DELTAMAP_RETURN_IF_ERROR(kv->Scan(Cf::kVectors, p, keys::PrefixEnd(p), [&](std::string_view key, std::string_view v) {
        const uint64_t row = storage::ReadBe64(key.data() + 8);
        if (key.size() != 16 || row != expect || row >= t.rows) {
          bad = Status::Corruption("traverse '" + t.name + "': unexpected vector key at row " + std::to_string(row));
          return false;
        }
        if (v.size() != k * 4) {
          bad = Status::Corruption("traverse '" + t.name + "': vector record " + std::to_string(row) + " has " +
                                   std::to_string(v.size()) + " bytes, expected " + std::to_string(k * 4));
          return false;
        }
        float* dst = out->row(t.row_offset + row);
        std::memcpy(dst, v.data(), v.size());
        for (size_t c = 0; c < k; ++c) {
          if (!std::isfinite(dst[c])) {
            bad = Status::Corruption("traverse '" + t.name + "': vector record " + std::to_string(row) + " is not finite");
            return false;
          }
        }
        ++expect;
        return true;
      }));
      DELTAMAP_RETURN_IF_ERROR(bad);
      if (expect != t.rows) {
        return Status::Corruption("traverse '" + t.name + "': " + std::to_string(expect) + " of " + std::to_string(t.rows) +
                                  " vector records present");
      }
    }
    return Status::Ok();
  }

  // Builds a snapshot for a record from stored data; loads or rebuilds the index.
  Result<std::shared_ptr<MapSnapshot>> LoadSnapshot(const std::string& name, const Record& r) {
    auto snap = std::make_shared<MapSnapshot>();
    snap->name = name;
    snap->id = r.id;
    snap->config = r.config;
    snap->generation = r.generation;
    snap->stored_dim = r.stored_dim;
    snap->traverses = r.traverses;
    for (const auto& t : r.traverses) snap->segment_starts.push_back(static_cast<int64_t>(t.row_offset));
    if (r.traverses.empty()) return snap;
    DELTAMAP_ASSIGN_OR_RETURN(auto pca_blob, kv->Get(Cf::kBlobs, keys::Blob(r.id, 'P', 0)));
    if (pca_blob) {
      DELTAMAP_ASSIGN_OR_RETURN(index::Pca pca, index::Pca::Deserialize(*pca_blob));
      snap->pca = std::make_shared<index::Pca>(std::move(pca));
    } else if (r.config.pca_components > 0 && r.stored_dim != r.config.dim) {
      return Status::Corruption("PCA model missing");
    }
    for (const auto& t : r.traverses) {
      std::vector<double> xy;
      if (t.has_positions) {
        DELTAMAP_ASSIGN_OR_RETURN(auto pb, kv->Get(Cf::kBlobs, keys::Blob(r.id, 'X', t.id)));
        if (!pb || pb->size() != t.frames * 16) return Status::Corruption("positions of '" + t.name + "' are damaged");
        xy.resize(t.frames * 2);
        std::memcpy(xy.data(), pb->data(), pb->size());
      }
      snap->positions.push_back(std::move(xy));
      std::vector<double> ids;
      if (t.has_frame_ids) {
        DELTAMAP_ASSIGN_OR_RETURN(auto fb, kv->Get(Cf::kBlobs, keys::Blob(r.id, 'F', t.id)));
        if (!fb || fb->size() != t.frames * 8) return Status::Corruption("frame ids of '" + t.name + "' are damaged");
        ids.resize(t.frames);
        std::memcpy(ids.data(), fb->data(), fb->size());
      }
      snap->frame_ids.push_back(std::move(ids));
    }
    index::Matrix vectors;
    DELTAMAP_RETURN_IF_ERROR(LoadVectors(r, &vectors));
    snap->index_options = ResolveIndex(r.config, vectors.rows());
    DELTAMAP_ASSIGN_OR_RETURN(auto blob, kv->Get(Cf::kBlobs, keys::Blob(r.id, 'I', 0)));
    std::unique_ptr<index::NnIndex> idx;
    std::string why = "no index blob";
    if (blob) {
      auto loaded = index::LoadIndex(std::move(vectors), snap->index_options, *blob);
      if (loaded.ok()) idx = std::move(loaded).value();
      else why = loaded.status().message();
    }
    if (!idx) {
      if (vectors.rows() == 0) DELTAMAP_RETURN_IF_ERROR(LoadVectors(r, &vectors));  // consumed by the failed load
      // A bad blob is a cache miss: rebuild from the stored vectors, never hand it to FLANN.
      Log("index_rebuilt", name, why);
      DELTAMAP_ASSIGN_OR_RETURN(idx, index::BuildIndex(std::move(vectors), snap->index_options));
      DELTAMAP_ASSIGN_OR_RETURN(std::string fresh, idx->SerializeStructure());
      KvStore::Batch b;
      b.Put(Cf::kBlobs, keys::Blob(r.id, 'I', 0), fresh);
      DELTAMAP_RETURN_IF_ERROR(kv->Write(b, opts.sync));
    }
    snap->index = std::move(idx);
    return snap;
  }

};

MapStore::MapStore() : impl_(std::make_unique<Impl>()) {}
MapStore::~MapStore() { (void)Close(); }

Result<std::unique_ptr<MapStore>> MapStore::Open(const MapStoreOptions& opts) {
  auto ms = std::unique_ptr<MapStore>(new MapStore());
  Impl& I = *ms->impl_;
  I.opts = opts;
  storage::StoreOptions so;
  so.path = opts.path;
  so.sync_commits = opts.sync;
  DELTAMAP_ASSIGN_OR_RETURN(I.kv, KvStore::Open(so));
  // Counter of map ids.
  DELTAMAP_ASSIGN_OR_RETURN(auto nid, I.kv->Get(Cf::kMeta, keys::Counter("next_map_id")));
  if (nid && nid->size() == 4) I.next_map_id = storage::ReadBe32(nid->data());
  // Map records.
  std::vector<std::pair<std::string, std::string>> records;
  DELTAMAP_RETURN_IF_ERROR(I.kv->Scan(Cf::kMeta, keys::MapRecord(""), keys::MapRecordEnd(),
                                      [&](std::string_view k, std::string_view v) {
                                        records.emplace_back(std::string(k.substr(1)), std::string(v));
                                        return true;
                                      }));
  std::map<uint32_t, std::shared_ptr<Impl::Entry>> by_id;
  for (auto& [name, bytes] : records) {
    auto e = std::make_shared<Impl::Entry>();
    auto rec = DecodeRecord(bytes);
    if (!rec.ok()) {
      e->state = MapState::kFailed;
      e->message = rec.status().message();
      I.Log("map_failed", name, e->message);
    } else {
      e->record = std::move(rec).value();
      by_id[e->record.id] = e;
      I.next_map_id = std::max(I.next_map_id, e->record.id + 1);
    }
    I.maps[name] = e;
  }
  // Staging manifests.
  DELTAMAP_RETURN_IF_ERROR(I.kv->Scan(Cf::kMeta, "S", "T", [&](std::string_view k, std::string_view v) {
    if (k.size() < 6 || v.size() != 12) return true;
    const uint32_t map = storage::ReadBe32(k.data() + 1);
    const size_t len = static_cast<unsigned char>(k[5]);
    if (k.size() != 6 + len + 8) return true;
    auto it = by_id.find(map);
    if (it == by_id.end()) return true;
    const std::string t(k.substr(6, len));
    it->second->staging[t][storage::ReadBe64(k.data() + 6 + len)] = {storage::ReadBe32(v.data()), storage::ReadBe64(v.data() + 4)};
    return true;
  }));
  // Orphans: vectors of traverse ids that no committed record references
  // (a commit that died before its publishing batch), and data of deleted maps.
  {
    KvStore::Batch cleanup;
    size_t orphans = 0;
    std::map<uint32_t, std::vector<uint32_t>> seen;
    DELTAMAP_RETURN_IF_ERROR(I.kv->Scan(Cf::kVectors, "", "", [&](std::string_view k, std::string_view) {
      if (k.size() != 16) return true;
      const uint32_t map = storage::ReadBe32(k.data()), trav = storage::ReadBe32(k.data() + 4);
      auto& v = seen[map];
      if (v.empty() || v.back() != trav) v.push_back(trav);
      return true;
    }));
    for (const auto& [map, travs] : seen) {
      auto it = by_id.find(map);
      for (uint32_t t : travs) {
        bool live = false;
        if (it != by_id.end()) {
          for (const auto& ti : it->second->record.traverses) live |= ti.id == t;
        }
        if (!live) {
          const std::string p = keys::VectorsOfTraverse(map, t);
          cleanup.DeleteRange(Cf::kVectors, p, keys::PrefixEnd(p));
          ++orphans;
        }
      }
    }
    if (orphans) {
      DELTAMAP_RETURN_IF_ERROR(I.kv->Write(cleanup, opts.sync));
      I.Log("orphans_removed", "", std::to_string(orphans) + " uncommitted traverse(s) removed");
    }
  }
  // Load every map; a damaged map fails alone.
  for (auto& [name, e] : I.maps) {
    if (e->state == MapState::kFailed) continue;
    auto snap = I.LoadSnapshot(name, e->record);
    if (!snap.ok()) {
      e->state = MapState::kFailed;
      e->message = snap.status().message();
      I.Log("map_failed", name, e->message);
      continue;
    }
    e->snapshot = std::move(snap).value();
    e->state = MapState::kReady;  // StateOf refines it (empty / ingesting / ready)
  }
  malloc_trim(0);  // loading freed blobs and scan buffers: give the pages back
  return ms;
}

Status MapStore::CreateMap(const std::string& name, const MapConfig& config, bool* created) {
  Impl& I = *impl_;
  DELTAMAP_RETURN_IF_ERROR(CheckName("map", name));
  DELTAMAP_RETURN_IF_ERROR(ValidateMapConfig(config));
  std::lock_guard<std::mutex> l(I.mu);
  auto it = I.maps.find(name);
  if (it != I.maps.end()) {
    if (it->second->state != MapState::kFailed && it->second->record.config == config) {
      if (created) *created = false;
      return Status::Ok();
    }
    return Status::AlreadyExists("map '" + name + "' exists with a different configuration");
  }
  auto e = std::make_shared<Impl::Entry>();
  e->record.id = I.next_map_id;
  e->record.config = config;
  KvStore::Batch b;
  std::string next;
  storage::AppendBe32(&next, I.next_map_id + 1);
  b.Put(Cf::kMeta, keys::Counter("next_map_id"), next);
  b.Put(Cf::kMeta, keys::MapRecord(name), EncodeRecord(e->record));
  DELTAMAP_RETURN_IF_ERROR(I.kv->Write(b, I.opts.sync));
  ++I.next_map_id;
  auto snap = std::make_shared<MapSnapshot>();
  snap->name = name;
  snap->id = e->record.id;
  snap->config = config;
  e->snapshot = snap;
  I.maps[name] = e;
  if (created) *created = true;
  return Status::Ok();
}

Status MapStore::DeleteMap(const std::string& name) {
  Impl& I = *impl_;
  DELTAMAP_ASSIGN_OR_RETURN(auto e, I.Require(name));
  std::lock_guard<std::mutex> w(e->write_mu);
  const uint32_t id = e->record.id;
  KvStore::Batch b;
  b.Delete(Cf::kMeta, keys::MapRecord(name));
  const std::string vp = keys::VectorsOfMap(id);
  if (e->state != MapState::kFailed || id != 0) {
    b.DeleteRange(Cf::kVectors, vp, keys::PrefixEnd(vp));
    b.DeleteRange(Cf::kBlobs, keys::BlobsOfMap(id), keys::PrefixEnd(keys::BlobsOfMap(id)));
    b.DeleteRange(Cf::kStaging, keys::StagingOfMap(id), keys::PrefixEnd(keys::StagingOfMap(id)));
    b.DeleteRange(Cf::kMeta, ManifestPrefix(id), keys::PrefixEnd(ManifestPrefix(id)));
  }
  DELTAMAP_RETURN_IF_ERROR(I.kv->Write(b, I.opts.sync));
  std::lock_guard<std::mutex> l(I.mu);
  e->deleted = true;
  I.maps.erase(name);
  return Status::Ok();
}

Result<ChunkResult> MapStore::PutChunk(const std::string& map, const std::string& traverse, uint64_t offset,
                                       index::MatrixView frames) {
  Impl& I = *impl_;
  DELTAMAP_RETURN_IF_ERROR(CheckName("traverse", traverse));
  DELTAMAP_ASSIGN_OR_RETURN(auto e, I.Require(map));
  if (frames.rows() == 0) return Status::InvalidArgument("chunk has no frames");
  if (frames.rows() > I.opts.max_chunk_rows) return Status::ResourceExhausted("chunk has more than " + std::to_string(I.opts.max_chunk_rows) + " frames");
  std::lock_guard<std::mutex> w(e->write_mu);
  if (e->deleted) return Status::NotFound("map '" + map + "' does not exist");
  if (e->state == MapState::kFailed) return Status::FailedPrecondition("map '" + map + "' failed to load: " + e->message);
  if (frames.dim() != e->record.config.dim) {
    return Status::InvalidArgument("dimension mismatch: map '" + map + "' takes " + std::to_string(e->record.config.dim) +
                                   "-D descriptors, chunk has " + std::to_string(frames.dim()));
  }
  const int64_t bad = index::FirstNonFiniteRow(frames);
  if (bad >= 0) return Status::InvalidArgument("frame " + std::to_string(offset + static_cast<uint64_t>(bad)) + " contains NaN or Inf");
  for (const auto& t : e->record.traverses) {
    if (t.name == traverse) return Status::AlreadyExists("traverse '" + traverse + "' is already committed; delete it first");
  }
  uint64_t hash = 0;
  std::string value = EncodeChunk(frames, &hash);
  Manifest current;
  {
    std::lock_guard<std::mutex> l(I.mu);
    auto it = e->staging.find(traverse);
    if (it != e->staging.end()) current = it->second;
  }
  ChunkResult res;
  res.offset = offset;
  res.rows = frames.rows();
  auto same = current.find(offset);
  if (same != current.end()) {
    if (same->second.rows == frames.rows() && same->second.hash == hash) {
      res.duplicate = true;
      res.contiguous = Contiguous(current);
      return res;
    }
    return Status::FailedPrecondition("a different chunk is already staged at offset " + std::to_string(offset));
  }
  const uint64_t end = offset + frames.rows();
  auto next = current.lower_bound(offset);
  if (next != current.end() && next->first < end) {
    return Status::FailedPrecondition("chunk [" + std::to_string(offset) + ", " + std::to_string(end) +
                                      ") overlaps the staged chunk at offset " + std::to_string(next->first));
  }
  if (next != current.begin()) {
    auto prev = std::prev(next);
    if (prev->first + prev->second.rows > offset) {
      return Status::FailedPrecondition("chunk at offset " + std::to_string(offset) + " overlaps the staged chunk at offset " +
                                        std::to_string(prev->first));
    }
  }
  KvStore::Batch b;
  b.Put(Cf::kStaging, keys::Staging(e->record.id, traverse, offset), std::move(value));
  std::string mv;
  storage::AppendBe32(&mv, static_cast<uint32_t>(frames.rows()));
  storage::AppendBe64(&mv, hash);
  b.Put(Cf::kMeta, ManifestKey(e->record.id, traverse, offset), mv);
  // No WAL: staged chunks are a resumable cache of the upload. A chunk lost in
  // a crash is lost with its manifest entry (atomic flush), so the status
  // says what to re-send; commits are WAL-logged and fsynced.
  DELTAMAP_RETURN_IF_ERROR(I.kv->WriteNoWal(b));
  std::lock_guard<std::mutex> l(I.mu);
  e->staging[traverse][offset] = {frames.rows(), hash};
  res.contiguous = Contiguous(e->staging[traverse]);
  return res;
}

Result<MapStatus> MapStore::Commit(const std::string& map, const std::string& traverse, const ProgressFn& progress) {
  Impl& I = *impl_;
  DELTAMAP_RETURN_IF_ERROR(CheckName("traverse", traverse));
  DELTAMAP_ASSIGN_OR_RETURN(auto e, I.Require(map));
  std::lock_guard<std::mutex> w(e->write_mu);
  if (e->deleted) return Status::NotFound("map '" + map + "' does not exist");
  if (e->state == MapState::kFailed) return Status::FailedPrecondition("map '" + map + "' failed to load: " + e->message);
  for (const auto& t : e->record.traverses) {
    if (t.name == traverse) return Status::AlreadyExists("traverse '" + traverse + "' is already committed");
  }
  Manifest manifest;
  std::shared_ptr<const MapSnapshot> old;
  {
    std::lock_guard<std::mutex> l(I.mu);
    auto it = e->staging.find(traverse);
    if (it == e->staging.end()) return Status::NotFound("no frames staged for traverse '" + traverse + "'");
    manifest = it->second;
    old = e->snapshot;
  }
  const uint64_t n = Contiguous(manifest);
  uint64_t staged = 0;
  for (const auto& [o, c] : manifest) staged += c.rows;
  if (n != staged) {
    return Status::FailedPrecondition("staged frames of '" + traverse + "' have a gap at frame " + std::to_string(n));
  }
  const MapConfig cfg = e->record.config;
  index::DescriptorOptions dopt;
  dopt.op = cfg.descriptor;
  dopt.length = cfg.delta_length;
  const uint64_t out_rows = static_cast<uint64_t>(index::OutputCount(static_cast<int64_t>(n), dopt));
  if (out_rows == 0) {
    return Status::InvalidArgument("traverse '" + traverse + "' has " + std::to_string(n) + " frames, fewer than L=" +
                                   std::to_string(cfg.delta_length));
  }
  auto set_phase = [&](const std::string& phase, double f) {
    {
      std::lock_guard<std::mutex> l(I.mu);
      e->state = MapState::kBuilding;
      e->phase = phase;
      e->progress = f;
    }
    if (progress) progress(phase, f);
  };
  auto finish_state = [&](const std::string& msg) {
    std::lock_guard<std::mutex> l(I.mu);
    e->state = MapState::kReady;  // refined by StateOf
    e->phase.clear();
    e->progress = msg.empty() ? 1.0 : 0.0;
    e->message = msg;
  };
  const uint32_t id = e->record.id;
  const size_t D = cfg.dim;
  // Visits staged chunks in offset order.
  auto for_chunks = [&](const std::function<Status(uint64_t offset, const index::Matrix&)>& fn,
                        const std::vector<uint64_t>* only) -> Status {
    index::Matrix chunk;
    std::string value;
    for (const auto& [off, c] : manifest) {
      if (only && !std::binary_search(only->begin(), only->end(), off)) continue;
      DELTAMAP_ASSIGN_OR_RETURN(bool found, I.kv->GetInto(Cf::kStaging, keys::Staging(id, traverse, off), &value));
      if (!found) return Status::Corruption("staged chunk at offset " + std::to_string(off) + " is missing");
      DELTAMAP_RETURN_IF_ERROR(DecodeChunk(value, static_cast<uint32_t>(D), &chunk));
      DELTAMAP_RETURN_IF_ERROR(fn(off, chunk));
    }
    return Status::Ok();
  };

  Status st = [&]() -> Status {
    // 1. PCA, fitted once, on the map's first traverse.
    std::shared_ptr<const index::Pca> pca = old ? old->pca : nullptr;
    std::string pca_blob;
    uint32_t k = e->record.stored_dim;
    if (e->record.traverses.empty()) {
      if (cfg.pca_components > 0 && static_cast<uint32_t>(cfg.pca_components) < D) {
        set_phase("pca", 0.0);
        // Sample: whole chunks evenly spread over the traverse, up to
        // pca_sample_rows descriptors (windows never cross a chunk here).
        std::vector<uint64_t> offs;
        for (const auto& [o, c] : manifest) offs.push_back(o);
        const double per_chunk = static_cast<double>(out_rows) / static_cast<double>(offs.size());
        const size_t want = std::max<size_t>(1, static_cast<size_t>(std::ceil(static_cast<double>(I.opts.pca_sample_rows) /
                                                                           std::max(1.0, per_chunk))));
        std::vector<uint64_t> pick;
        for (size_t i = 0; i < want && i < offs.size(); ++i) pick.push_back(offs[i * offs.size() / std::min(want, offs.size())]);
        std::sort(pick.begin(), pick.end());
        pick.erase(std::unique(pick.begin(), pick.end()), pick.end());
        // Each run of contiguous picked chunks streams through its own
        // descriptor window straight into a preallocated sample.
        uint64_t capacity = 0;
        for (uint64_t o : pick) capacity += manifest.at(o).rows;
        index::Matrix sample(capacity, D);
        size_t filled = 0;
        uint64_t run_end = UINT64_MAX;
        std::unique_ptr<index::DescriptorStream> run;
        DELTAMAP_RETURN_IF_ERROR(for_chunks(
            [&](uint64_t off, const index::Matrix& c) -> Status {
              if (off != run_end) run = std::make_unique<index::DescriptorStream>(cfg.descriptor, D, cfg.delta_length);
              for (size_t r = 0; r < c.rows(); ++r) {
                if (run->Push(c.row(r), sample.row(filled))) ++filled;
              }
              run_end = off + c.rows();
              return Status::Ok();
            },
            &pick));
        if (filled < 2) return Status::InvalidArgument("not enough frames to fit the PCA");
        if (filled > I.opts.pca_sample_rows) {  // thin evenly, in place (rows only move down)
          const size_t keep = I.opts.pca_sample_rows;
          for (size_t i = 0; i < keep; ++i) {
            const size_t src = i * filled / keep;
            if (src != i) std::memcpy(sample.row(i), sample.row(src), D * sizeof(float));
          }
          filled = keep;
        }
        const index::MatrixView sample_view = sample.view().Slice(0, filled);
        set_phase("pca", 0.5);  // sample gathered; fitting
        index::PcaOptions po;
        po.components = static_cast<int>(std::min<size_t>(static_cast<size_t>(cfg.pca_components), filled));
        DELTAMAP_ASSIGN_OR_RETURN(index::Pca fitted, index::Pca::Fit(sample_view, po));
        sample.Clear();
        pca_blob = fitted.Serialize();
        pca = std::make_shared<index::Pca>(std::move(fitted));
        k = static_cast<uint32_t>(pca->components());
      } else {
        k = static_cast<uint32_t>(D);
      }
    }
    // 2. Descriptors in the reduced space, window carried across chunks.
    set_phase("project", 0.0);
    const uint32_t trav_id = e->record.next_traverse;
    // The new generation's vectors: the old rows, then this traverse's, built
    // in place (one allocation: page faults cost ~1 s per GB on these VMs).
    const uint64_t old_rows = old && old->index ? old->index->size() : 0;
    index::Matrix all(old_rows + out_rows, k);
    if (old_rows) std::memcpy(all.data(), old->index->vectors().data(), old_rows * k * sizeof(float));
    index::DescriptorStream stream(cfg.descriptor, k, cfg.delta_length);
    uint64_t produced = 0, seen = 0;
    KvStore::Batch batch;
    index::Matrix projected;
    std::vector<float> out(k);
    DELTAMAP_RETURN_IF_ERROR(for_chunks(
        [&](uint64_t, const index::Matrix& c) -> Status {
          const index::Matrix* src = &c;
          if (pca) {
            DELTAMAP_RETURN_IF_ERROR(pca->ProjectNoCentre(c.view(), &projected));
            src = &projected;
          }
          for (size_t r = 0; r < src->rows(); ++r) {
            if (!stream.Push(src->row(r), out.data())) continue;
            float* dst = all.row(old_rows + produced);
            for (size_t i = 0; i < k; ++i) dst[i] = out[i] - (pca ? pca->projected_mean()[i] : 0.0f);
            index::NormalizeRow(dst, k);
            ++produced;
          }
          seen += c.rows();
          set_phase("project", static_cast<double>(seen) / static_cast<double>(n));
          return Status::Ok();
        },
        nullptr));
    if (produced != out_rows) return Status::Internal("descriptor stream produced an unexpected number of rows");
    // 3. Index over every traverse of the new generation.
    set_phase("index", 0.0);
    const index::IndexOptions iopt = I.ResolveIndex(cfg, all.rows());
    DELTAMAP_ASSIGN_OR_RETURN(auto idx, index::BuildIndex(std::move(all), iopt));
    DELTAMAP_ASSIGN_OR_RETURN(std::string blob, idx->SerializeStructure());
    // 4. The new traverse's vectors, exactly as the index holds them, under a
    // traverse id no committed record references yet (invisible until 5).
    set_phase("commit", 0.0);
    // They skip the WAL and are flushed to SST files before the publishing
    // batch, so the record can never be durable without its vectors.
    for (uint64_t r = 0; r < out_rows; ++r) {
      batch.Put(Cf::kVectors, keys::Vector(id, trav_id, r), std::string(VectorValue(idx->vectors().row(old_rows + r), k)));
      if (batch.Count() >= I.opts.write_batch_rows) {
        DELTAMAP_RETURN_IF_ERROR(I.kv->WriteNoWal(batch));
        batch.Clear();
        set_phase("commit", static_cast<double>(r) / static_cast<double>(out_rows));
      }
    }
    if (batch.Count()) DELTAMAP_RETURN_IF_ERROR(I.kv->WriteNoWal(batch));
    batch.Clear();
    DELTAMAP_RETURN_IF_ERROR(I.kv->Flush());
    // 5. Publish: one atomic batch.
    set_phase("commit", 0.0);
    Record rec = e->record;
    TraverseInfo ti;
    ti.id = trav_id;
    ti.name = traverse;
    ti.frames = n;
    ti.first_centre = index::FirstCentre(dopt);
    ti.rows = out_rows;
    ti.row_offset = old_rows;
    rec.traverses.push_back(ti);
    rec.generation += 1;
    rec.next_traverse = trav_id + 1;
    rec.stored_dim = k;
    rec.index_type = index::IndexTypeName(iopt.type);
    KvStore::Batch pub;
    pub.Put(Cf::kMeta, keys::MapRecord(map), EncodeRecord(rec));
    if (!pca_blob.empty()) pub.Put(Cf::kBlobs, keys::Blob(id, 'P', 0), pca_blob);
    pub.Put(Cf::kBlobs, keys::Blob(id, 'I', 0), blob);
    const std::string sp = keys::StagingOfTraverse(id, traverse);
    pub.DeleteRange(Cf::kStaging, sp, keys::PrefixEnd(sp));
    const std::string mp = ManifestTraverse(id, traverse);
    pub.DeleteRange(Cf::kMeta, mp, keys::PrefixEnd(mp));
    DELTAMAP_RETURN_IF_ERROR(I.kv->Write(pub, I.opts.sync));
    (void)I.kv->Flush();  // retire the WAL, so a restart replays nothing
    // 6. Swap the serving snapshot.
    auto snap = std::make_shared<MapSnapshot>();
    snap->name = map;
    snap->id = id;
    snap->config = cfg;
    snap->generation = rec.generation;
    snap->stored_dim = k;
    snap->traverses = rec.traverses;
    for (const auto& t : rec.traverses) snap->segment_starts.push_back(static_cast<int64_t>(t.row_offset));
    snap->pca = pca;
    snap->index = std::move(idx);
    snap->index_options = iopt;
    snap->positions = old ? old->positions : std::vector<std::vector<double>>();
    snap->positions.resize(rec.traverses.size());
    snap->frame_ids = old ? old->frame_ids : std::vector<std::vector<double>>();
    snap->frame_ids.resize(rec.traverses.size());
    std::lock_guard<std::mutex> l(I.mu);
    e->record = std::move(rec);
    e->snapshot = std::move(snap);
    e->staging.erase(traverse);
    return Status::Ok();
  }();
  if (!st.ok()) {
    finish_state(st.message());
    return st;
  }
  finish_state("");
  if (progress) progress("done", 1.0);
  std::lock_guard<std::mutex> l(I.mu);
  return I.StatusOf(map, *e);
}

Status MapStore::DeleteTraverse(const std::string& map, const std::string& traverse) {
  Impl& I = *impl_;
  DELTAMAP_ASSIGN_OR_RETURN(auto e, I.Require(map));
  std::lock_guard<std::mutex> w(e->write_mu);
  if (e->deleted) return Status::NotFound("map '" + map + "' does not exist");
  const uint32_t id = e->record.id;
  // A traverse only staged: drop its chunks.
  bool staged_only = false;
  {
    std::lock_guard<std::mutex> l(I.mu);
    staged_only = e->staging.count(traverse) > 0;
  }
  auto pos = std::find_if(e->record.traverses.begin(), e->record.traverses.end(),
                          [&](const TraverseInfo& t) { return t.name == traverse; });
  if (pos == e->record.traverses.end()) {
    if (!staged_only) return Status::NotFound("traverse '" + traverse + "' does not exist in map '" + map + "'");
    KvStore::Batch b;
    const std::string sp = keys::StagingOfTraverse(id, traverse), mp = ManifestTraverse(id, traverse);
    b.DeleteRange(Cf::kStaging, sp, keys::PrefixEnd(sp));
    b.DeleteRange(Cf::kMeta, mp, keys::PrefixEnd(mp));
    DELTAMAP_RETURN_IF_ERROR(I.kv->Write(b, I.opts.sync));
    std::lock_guard<std::mutex> l(I.mu);
    e->staging.erase(traverse);
    return Status::Ok();
  }
  std::shared_ptr<const MapSnapshot> old;
  {
    std::lock_guard<std::mutex> l(I.mu);
    old = e->snapshot;
    e->state = MapState::kBuilding;
    e->phase = "index";
  }
  Status st = [&]() -> Status {
    const size_t gone = static_cast<size_t>(pos - e->record.traverses.begin());
    Record rec = e->record;
    rec.traverses.erase(rec.traverses.begin() + static_cast<long>(gone));
    uint64_t off = 0;
    for (auto& t : rec.traverses) {
      t.row_offset = off;
      off += t.rows;
    }
    rec.generation += 1;
    const size_t k = rec.stored_dim;
    std::unique_ptr<index::NnIndex> idx;
    std::string blob;
    index::IndexOptions iopt = I.ResolveIndex(rec.config, off);
    if (off > 0) {
      index::Matrix all(off, k);
      size_t dst = 0;
      for (const auto& t : e->record.traverses) {
        if (t.name == traverse) continue;
        std::memcpy(all.row(dst), old->index->vectors().row(t.row_offset), t.rows * k * sizeof(float));
        dst += t.rows;
      }
      DELTAMAP_ASSIGN_OR_RETURN(idx, index::BuildIndex(std::move(all), iopt));
      DELTAMAP_ASSIGN_OR_RETURN(blob, idx->SerializeStructure());
    }
    rec.index_type = index::IndexTypeName(iopt.type);
    KvStore::Batch b;
    b.Put(Cf::kMeta, keys::MapRecord(map), EncodeRecord(rec));
    if (idx) b.Put(Cf::kBlobs, keys::Blob(id, 'I', 0), blob);
    else b.Delete(Cf::kBlobs, keys::Blob(id, 'I', 0));
    const std::string vp = keys::VectorsOfTraverse(id, pos->id);
    b.DeleteRange(Cf::kVectors, vp, keys::PrefixEnd(vp));
    b.Delete(Cf::kBlobs, keys::Blob(id, 'X', pos->id));
    b.Delete(Cf::kBlobs, keys::Blob(id, 'F', pos->id));
    DELTAMAP_RETURN_IF_ERROR(I.kv->Write(b, I.opts.sync));
    auto snap = std::make_shared<MapSnapshot>(*old);
    snap->generation = rec.generation;
    snap->traverses = rec.traverses;
    snap->segment_starts.clear();
    for (const auto& t : rec.traverses) snap->segment_starts.push_back(static_cast<int64_t>(t.row_offset));
    snap->positions.erase(snap->positions.begin() + static_cast<long>(gone));
    if (gone < snap->frame_ids.size()) snap->frame_ids.erase(snap->frame_ids.begin() + static_cast<long>(gone));
    snap->index = std::move(idx);
    snap->index_options = iopt;
    std::lock_guard<std::mutex> l(I.mu);
    e->record = std::move(rec);
    e->snapshot = std::move(snap);
    return Status::Ok();
  }();
  std::lock_guard<std::mutex> l(I.mu);
  e->state = MapState::kReady;
  e->phase.clear();
  e->message = st.ok() ? "" : st.message();
  return st;
}

namespace {
enum class Attr { kPositions, kFrameIds };
}  // namespace

static Status PutFrameAttribute(MapStore::Impl& I, const std::string& map, const std::string& traverse,
                                std::vector<double> values, Attr attr) {
  DELTAMAP_ASSIGN_OR_RETURN(auto e, I.Require(map));
  std::lock_guard<std::mutex> w(e->write_mu);
  if (e->deleted) return Status::NotFound("map '" + map + "' does not exist");
  auto pos = std::find_if(e->record.traverses.begin(), e->record.traverses.end(),
                          [&](const TraverseInfo& t) { return t.name == traverse; });
  if (pos == e->record.traverses.end()) {
    return Status::NotFound("traverse '" + traverse + "' is not committed in map '" + map + "'");
  }
  const size_t width = attr == Attr::kPositions ? 2 : 1;
  const char* what = attr == Attr::kPositions ? "positions" : "frame ids";
  if (values.size() != pos->frames * width) {
    return Status::InvalidArgument(std::string(what) + " must be " + std::to_string(pos->frames) + " x " +
                                   std::to_string(width) + " (one per frame), got " + std::to_string(values.size() / width) +
                                   " rows");
  }
  for (double v : values) {
    if (!std::isfinite(v)) return Status::InvalidArgument(std::string(what) + " contain NaN or Inf");
  }
  Record rec = e->record;
  const size_t t = static_cast<size_t>(pos - e->record.traverses.begin());
  (attr == Attr::kPositions ? rec.traverses[t].has_positions : rec.traverses[t].has_frame_ids) = true;
  rec.generation += 1;
  KvStore::Batch b;
  b.Put(Cf::kMeta, keys::MapRecord(map), EncodeRecord(rec));
  b.Put(Cf::kBlobs, keys::Blob(rec.id, attr == Attr::kPositions ? 'X' : 'F', pos->id),
        std::string_view(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(double)));
  DELTAMAP_RETURN_IF_ERROR(I.kv->Write(b, I.opts.sync));
  std::lock_guard<std::mutex> l(I.mu);
  auto snap = std::make_shared<MapSnapshot>(*e->snapshot);
  snap->generation = rec.generation;
  snap->traverses = rec.traverses;
  auto& slot = attr == Attr::kPositions ? snap->positions : snap->frame_ids;
  slot.resize(rec.traverses.size());
  slot[t] = std::move(values);
  e->record = std::move(rec);
  e->snapshot = std::move(snap);
  return Status::Ok();
}

Status MapStore::PutPositions(const std::string& map, const std::string& traverse, std::vector<double> xy) {
  return PutFrameAttribute(*impl_, map, traverse, std::move(xy), Attr::kPositions);
}

Status MapStore::PutFrameIds(const std::string& map, const std::string& traverse, std::vector<double> ids) {
  return PutFrameAttribute(*impl_, map, traverse, std::move(ids), Attr::kFrameIds);
}

std::shared_ptr<const MapSnapshot> MapStore::Snapshot(const std::string& map) const {
  auto e = impl_->Find(map);
  if (!e) return nullptr;
  std::lock_guard<std::mutex> l(impl_->mu);
  if (e->state == MapState::kFailed || !e->snapshot || !e->snapshot->index) return nullptr;
  return e->snapshot;
}

Result<MapStatus> MapStore::GetStatus(const std::string& map) const {
  DELTAMAP_ASSIGN_OR_RETURN(auto e, impl_->Require(map));
  std::lock_guard<std::mutex> l(impl_->mu);
  return impl_->StatusOf(map, *e);
}

std::vector<MapStatus> MapStore::List() const {
  std::lock_guard<std::mutex> l(impl_->mu);
  std::vector<MapStatus> out;
  for (const auto& [name, e] : impl_->maps) out.push_back(impl_->StatusOf(name, *e));
  return out;
}

Status MapStore::Backup(const std::string& dir) {
  if (!impl_->kv) return Status::Unavailable("store is closed");
  return impl_->kv->Checkpoint(dir);
}

Status MapStore::Close() {
  if (!impl_ || !impl_->kv) return Status::Ok();
  {
    std::lock_guard<std::mutex> l(impl_->mu);
    impl_->maps.clear();
  }
  Status s = impl_->kv->Close();
  impl_->kv.reset();
  return s;
}

}  // namespace deltamap::api
