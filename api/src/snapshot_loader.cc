#include "snapshot_loader.h"

#include <cmath>
#include <cstring>

#include "deltamap/storage/keys.h"

namespace deltamap::api {

using storage::BlobKind;
using storage::Cf;
using storage::KvStore;
namespace keys = storage::keys;

Result<StoredMap> ReadStoredMap(const KvStore& kv, const std::string& name) {
  StoredMap out;
  DELTAMAP_ASSIGN_OR_RETURN(auto rec, kv.Get(Cf::kMeta, keys::MapRecord(name)));
  out.record = rec ? DecodeMapRecord(*rec) : Result<MapRecord>(Status::Corruption("its map record is missing"));
  if (!out.record.ok()) return out;
  const std::string mp = keys::ManifestOfMap(out.record->id);
  DELTAMAP_RETURN_IF_ERROR(kv.Scan(Cf::kMeta, mp, keys::PrefixEnd(mp), [&](std::string_view k, std::string_view v) {
    const auto key = keys::ParseManifest(k);
    const auto meta = DecodeManifestValue(v);
    if (key && meta) out.staging[key->traverse][key->offset] = *meta;
    return true;
  }));
  return out;
}

Result<size_t> RemoveOrphanVectors(KvStore& kv, const MapRecord& record, bool sync) {
  std::vector<uint32_t> seen;  // traverse ids with vectors
  const std::string vp = keys::VectorsOfMap(record.id);
  DELTAMAP_RETURN_IF_ERROR(kv.Scan(Cf::kVectors, vp, keys::PrefixEnd(vp), [&](std::string_view k, std::string_view) {
    if (const auto key = keys::ParseVector(k)) {
      if (seen.empty() || seen.back() != key->traverse) seen.push_back(key->traverse);
    }
    return true;
  }));
  KvStore::Batch cleanup;
  size_t orphans = 0;
  for (uint32_t t : seen) {
    bool referenced = false;
    for (const auto& ti : record.traverses) referenced |= ti.id == t;
    if (referenced) continue;
    const std::string p = keys::VectorsOfTraverse(record.id, t);
    cleanup.DeleteRange(Cf::kVectors, p, keys::PrefixEnd(p));
    ++orphans;
  }
  if (orphans) DELTAMAP_RETURN_IF_ERROR(kv.Write(cleanup, sync));
  return orphans;
}

namespace {

// One traverse's vector records into rows [t.row_offset, + t.rows) of *out.
// A record holds one or more whole rows from its key's row on; records must
// tile the traverse exactly, in order, with finite values.
Status LoadTraverseVectors(const KvStore& kv, uint32_t map_id, const TraverseInfo& t, size_t k, index::Matrix* out) {
  uint64_t expect = 0;
  Status bad = Status::Ok();
  const std::string p = keys::VectorsOfTraverse(map_id, t.id);
  const std::string who = "traverse '" + t.name + "': ";
  DELTAMAP_RETURN_IF_ERROR(kv.Scan(Cf::kVectors, p, keys::PrefixEnd(p), [&](std::string_view key, std::string_view v) {
    const auto vk = keys::ParseVector(key);
    if (!vk || vk->row != expect || vk->row >= t.rows) {
      bad = Status::Corruption(who + (vk ? "vector record " + std::to_string(vk->row) : std::string("a vector key")) +
                               " is out of place (the next row is " + std::to_string(expect) + ")");
      return false;
    }
    const uint64_t n = k ? v.size() / (k * 4) : 0;
    if (n == 0 || v.size() != n * k * 4 || n > t.rows - expect) {
      bad = Status::Corruption(who + "vector record " + std::to_string(vk->row) + " has " + std::to_string(v.size()) +
                               " bytes, not a whole number of rows of " + std::to_string(k * 4) + " bytes within the " +
                               std::to_string(t.rows) + " rows");
      return false;
    }
    float* dst = out->row(t.row_offset + expect);
    std::memcpy(dst, v.data(), v.size());
    for (size_t c = 0; c < n * k; ++c) {
      if (!std::isfinite(dst[c])) {
        bad = Status::Corruption(who + "vector record " + std::to_string(vk->row) + " is not finite at row " +
                                 std::to_string(expect + c / k));
        return false;
      }
    }
    expect += n;
    return true;
  }));
  DELTAMAP_RETURN_IF_ERROR(bad);
  if (expect != t.rows) {
    return Status::Corruption(who + std::to_string(expect) + " of " + std::to_string(t.rows) + " vector rows present");
  }
  return Status::Ok();
}

// A float64 attribute blob of `width` values per frame, or empty when absent.
Result<std::vector<double>> LoadFrameAttribute(const KvStore& kv, uint32_t map_id, const TraverseInfo& t, BlobKind kind,
                                               size_t width, const char* what) {
  std::vector<double> out;
  DELTAMAP_ASSIGN_OR_RETURN(auto blob, kv.Get(Cf::kBlobs, keys::Blob(map_id, kind, t.id)));
  if (!blob || blob->size() != t.frames * width * sizeof(double)) {
    return Status::Corruption(std::string(what) + " of '" + t.name + "' are damaged");
  }
  out.resize(t.frames * width);
  std::memcpy(out.data(), blob->data(), blob->size());
  return out;
}

// The index over `vectors`: from its blob, or rebuilt (and the blob rewritten).
Result<std::unique_ptr<index::NnIndex>> LoadOrRebuildIndex(KvStore& kv, const MapStoreOptions& opts,
                                                           const std::string& name, const MapRecord& r,
                                                           const index::IndexOptions& iopt, index::Matrix vectors) {
  DELTAMAP_ASSIGN_OR_RETURN(auto blob, kv.Get(Cf::kBlobs, keys::Blob(r.id, BlobKind::kIndex)));
  std::string why = "no index blob";
  if (blob) {
    auto loaded = index::LoadIndex(std::move(vectors), iopt, *blob);
    if (loaded.ok()) return std::move(loaded).value();
    why = loaded.status().message();
  }
  if (vectors.rows() == 0) DELTAMAP_RETURN_IF_ERROR(LoadVectors(kv, r, &vectors));  // consumed by the failed load
  // A bad blob is a cache miss: rebuild from the stored vectors, never hand it to FLANN.
  if (opts.log) opts.log("index_rebuilt", name, why);
  DELTAMAP_ASSIGN_OR_RETURN(auto idx, index::BuildIndex(std::move(vectors), iopt));
  DELTAMAP_ASSIGN_OR_RETURN(std::string fresh, idx->SerializeStructure());
  KvStore::Batch b;
  b.Put(Cf::kBlobs, keys::Blob(r.id, BlobKind::kIndex), fresh);
  DELTAMAP_RETURN_IF_ERROR(kv.Write(b, opts.sync));
  return idx;
}

}  // namespace

Status LoadVectors(const KvStore& kv, const MapRecord& r, index::Matrix* out) {
  uint64_t total = 0;
  for (const auto& t : r.traverses) total += t.rows;
  out->Resize(total, r.stored_dim);
  for (const auto& t : r.traverses) DELTAMAP_RETURN_IF_ERROR(LoadTraverseVectors(kv, r.id, t, r.stored_dim, out));
  return Status::Ok();
}

Result<std::shared_ptr<const MapSnapshot>> LoadSnapshot(KvStore& kv, const MapStoreOptions& opts,
                                                        const std::string& name, const MapRecord& r) {
  MapSnapshot s;
  s.name = name;
  s.id = r.id;
  s.config = r.config;
  s.generation = r.generation;
  s.stored_dim = r.stored_dim;
  s.traverses = r.traverses;
  if (r.traverses.empty()) return MakeSnapshot(std::move(s));
  DELTAMAP_ASSIGN_OR_RETURN(auto pca_blob, kv.Get(Cf::kBlobs, keys::Blob(r.id, BlobKind::kPca)));
  if (pca_blob) {
    DELTAMAP_ASSIGN_OR_RETURN(index::Pca pca, index::Pca::Deserialize(*pca_blob));
    s.pca = std::make_shared<index::Pca>(std::move(pca));
  } else if (r.config.pca_components > 0 && r.stored_dim != r.config.dim) {
    return Status::Corruption("PCA model missing");
  }
  for (const auto& t : r.traverses) {
    s.positions.emplace_back();
    s.frame_ids.emplace_back();
    if (t.has_positions) {
      DELTAMAP_ASSIGN_OR_RETURN(s.positions.back(),
                                LoadFrameAttribute(kv, r.id, t, BlobKind::kPositions, 2, "positions"));
    }
    if (t.has_frame_ids) {
      DELTAMAP_ASSIGN_OR_RETURN(s.frame_ids.back(),
                                LoadFrameAttribute(kv, r.id, t, BlobKind::kFrameIds, 1, "frame ids"));
    }
  }
  index::Matrix vectors;
  DELTAMAP_RETURN_IF_ERROR(LoadVectors(kv, r, &vectors));
  s.index_options = ResolveIndex(r.config, vectors.rows(), opts.exact_max_rows);
  DELTAMAP_ASSIGN_OR_RETURN(s.index, LoadOrRebuildIndex(kv, opts, name, r, s.index_options, std::move(vectors)));
  return MakeSnapshot(std::move(s));
}

}  // namespace deltamap::api
