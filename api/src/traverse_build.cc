#include "traverse_build.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include <zlib.h>

#include "deltamap/index/map_space.h"
#include "deltamap/storage/keys.h"

namespace deltamap::api {

using storage::BlobKind;
using storage::Cf;
using storage::KvStore;
namespace keys = storage::keys;

std::vector<uint64_t> ChoosePcaSampleChunks(const Manifest& manifest, uint64_t out_rows, size_t sample_rows) {
  std::vector<uint64_t> offs;
  for (const auto& [o, c] : manifest) offs.push_back(o);
  if (offs.empty()) return offs;
  const double per_chunk = static_cast<double>(out_rows) / static_cast<double>(offs.size());
  const size_t want =
      std::max<size_t>(1, static_cast<size_t>(std::ceil(static_cast<double>(sample_rows) / std::max(1.0, per_chunk))));
  std::vector<uint64_t> pick;
  for (size_t i = 0; i < want && i < offs.size(); ++i)
    pick.push_back(offs[i * offs.size() / std::min(want, offs.size())]);
  std::sort(pick.begin(), pick.end());
  pick.erase(std::unique(pick.begin(), pick.end()), pick.end());
  return pick;
}

size_t ThinSample(index::Matrix* sample, size_t filled, size_t keep) {
  if (filled <= keep) return filled;
  for (size_t i = 0; i < keep; ++i) {  // rows only move down
    const size_t src = i * filled / keep;
    if (src != i) std::memcpy(sample->row(i), sample->row(src), sample->dim() * sizeof(float));
  }
  return keep;
}

namespace {

// Descriptors of the sampled chunks: each run of contiguous picked chunks
// streams through its own descriptor window into a preallocated sample.
Result<index::Matrix> GatherPcaSample(const ChunkReader& reader, const Manifest& manifest, const MapConfig& cfg,
                                      const std::vector<uint64_t>& pick, size_t* filled) {
  uint64_t capacity = 0;
  for (uint64_t o : pick) capacity += manifest.at(o).rows;
  index::Matrix sample(capacity, cfg.dim);
  *filled = 0;
  uint64_t run_end = UINT64_MAX;
  std::unique_ptr<index::DescriptorStream> run;
  DELTAMAP_RETURN_IF_ERROR(reader.ForEach(
      [&](uint64_t off, const index::Matrix& c) -> Status {
        if (off != run_end) run = std::make_unique<index::DescriptorStream>(cfg.descriptor, cfg.dim, cfg.delta_length);
        for (size_t r = 0; r < c.rows(); ++r) {
          if (run->Push(c.row(r), sample.row(*filled))) ++*filled;
        }
        run_end = off + c.rows();
        return Status::Ok();
      },
      &pick));
  return sample;
}

// Ok, or kUnavailable once the build was asked to stop.
Status Proceed(const std::atomic<bool>* cancel) {
  if (cancel && cancel->load())
    return Status::Unavailable("build cancelled: the server is shutting down; commit again");
  return Status::Ok();
}

// Step 1 (first traverse only): the map's PCA, or null when it has none.
Result<std::shared_ptr<const index::Pca>> FitMapPca(const ChunkReader& reader, const MapStoreOptions& opts,
                                                    const BuildInput& in, uint64_t out_rows,
                                                    const ProgressFn& progress) {
  const MapConfig& cfg = in.record.config;
  if (cfg.pca_components <= 0 || static_cast<uint32_t>(cfg.pca_components) >= cfg.dim) {
    return std::shared_ptr<const index::Pca>();
  }
  progress("pca", 0.0);
  const auto pick = ChoosePcaSampleChunks(in.manifest, out_rows, opts.pca_sample_rows);
  size_t filled = 0;
  DELTAMAP_ASSIGN_OR_RETURN(index::Matrix sample, GatherPcaSample(reader, in.manifest, cfg, pick, &filled));
  if (filled < 2) return Status::Unprocessable("not enough frames to fit the PCA");
  filled = ThinSample(&sample, filled, opts.pca_sample_rows);
  progress("pca", 0.5);  // sample gathered; fitting
  index::PcaOptions po;
  po.components = static_cast<int>(std::min<size_t>(static_cast<size_t>(cfg.pca_components), filled));
  po.centre = index::CentresPca(cfg.descriptor);
  po.whiten = cfg.whiten ? 3.0 : 0.0;
  DELTAMAP_ASSIGN_OR_RETURN(index::Pca fitted, index::Pca::Fit(sample.view().Slice(0, filled), po));
  return std::make_shared<const index::Pca>(std::move(fitted));
}

// Step 2: every staged frame through the map's streaming encoder (window
// carried across chunks), into rows [old_rows, ...) of *all; *median_norm
// gets the median norm of the new vectors before normalisation, *crc the
// CRC-32 of the frames (TraverseInfo::frames_crc32).
Status ProjectStaged(const ChunkReader& reader, const index::MapSpace& space, uint64_t n, uint64_t old_rows,
                     uint64_t out_rows, index::Matrix* all, double* median_norm, uint32_t* crc,
                     const std::atomic<bool>* cancel, const ProgressFn& progress) {
  progress("project", 0.0);
  index::MapSpace::Stream stream(space);
  index::Matrix scratch;
  std::vector<float> norms(out_rows);
  uint64_t produced = 0, seen = 0;
  uLong running = crc32_z(0L, Z_NULL, 0);
  DELTAMAP_RETURN_IF_ERROR(reader.ForEach([&](uint64_t, const index::Matrix& c) -> Status {
    DELTAMAP_RETURN_IF_ERROR(Proceed(cancel));
    running = crc32_z(running, reinterpret_cast<const Bytef*>(c.data()), c.rows() * c.dim() * sizeof(float));
    DELTAMAP_ASSIGN_OR_RETURN(const index::MatrixView projected,
                              stream.Project(c.view(), index::MapSpace::Stream::Projection::kBatched, &scratch));
    for (size_t r = 0; r < projected.rows(); ++r) {
      if (produced < out_rows && stream.Next(projected.row(r), all->row(old_rows + produced), &norms[produced])) {
        ++produced;
      }
    }
    seen += c.rows();
    progress("project", static_cast<double>(seen) / static_cast<double>(n));
    return Status::Ok();
  }));
  if (produced != out_rows) return Status::Internal("descriptor stream produced an unexpected number of rows");
  *crc = static_cast<uint32_t>(running);
  std::nth_element(norms.begin(), norms.begin() + static_cast<long>(out_rows / 2), norms.end());
  *median_norm = out_rows ? norms[out_rows / 2] : 0.0;
  return Status::Ok();
}

// Step 4: the new traverse's vectors, exactly as the index holds them, under
// a traverse id no committed record references yet (invisible until the
// publish), in records of VectorRecordRows(k) consecutive rows. They skip the
// WAL and are flushed to SST files before it, so the record can never be
// durable without its vectors.
Status WriteNewVectors(KvStore& kv, const MapStoreOptions& opts, uint32_t map_id, uint32_t trav_id,
                       index::MatrixView vectors, uint64_t old_rows, const std::atomic<bool>* cancel,
                       const ProgressFn& progress) {
  progress("commit", 0.0);
  const uint64_t out_rows = vectors.rows() - old_rows;
  const size_t k = vectors.dim();
  const uint64_t block = VectorRecordRows(k);
  KvStore::Batch batch;
  uint64_t batched = 0;
  for (uint64_t r = 0; r < out_rows; r += block) {
    const uint64_t n = std::min(block, out_rows - r);
    const char* v = reinterpret_cast<const char*>(vectors.row(old_rows + r));
    batch.PutMoved(Cf::kVectors, keys::Vector(map_id, trav_id, r), std::string(v, n * k * 4));
    batched += n;
    if (batched >= opts.write_batch_rows) {
      DELTAMAP_RETURN_IF_ERROR(Proceed(cancel));
      DELTAMAP_RETURN_IF_ERROR(kv.WriteNoWal(batch));
      batch.Clear();
      batched = 0;
      progress("commit", static_cast<double>(r + n) / static_cast<double>(out_rows));
    }
  }
  if (batch.Count()) DELTAMAP_RETURN_IF_ERROR(kv.WriteNoWal(batch));
  return kv.Flush();
}

// Step 5: one atomic, fsynced batch: record, PCA (first commit), index blob,
// and the end of the traverse's staging manifest (the caller then deletes
// its staging file).
Status Publish(KvStore& kv, const MapStoreOptions& opts, const std::string& map, const std::string& traverse,
               const MapRecord& rec, const std::string& pca_blob, const std::string& index_blob) {
  KvStore::Batch pub;
  pub.Put(Cf::kMeta, keys::MapRecord(map), EncodeMapRecord(rec));
  if (!pca_blob.empty()) pub.Put(Cf::kBlobs, keys::Blob(rec.id, BlobKind::kPca), pca_blob);
  pub.Put(Cf::kBlobs, keys::Blob(rec.id, BlobKind::kIndex), index_blob);
  const std::string mp = keys::ManifestOfTraverse(rec.id, traverse);
  pub.DeleteRange(Cf::kMeta, mp, keys::PrefixEnd(mp));
  DELTAMAP_RETURN_IF_ERROR(kv.Write(pub, opts.sync));
  (void)kv.Flush();  // retire the WAL, so a restart replays nothing
  return Status::Ok();
}

// The record of the new generation: the old one plus traverse `ti`.
MapRecord NextRecord(const MapRecord& old, TraverseInfo ti, uint32_t k, index::IndexType type) {
  MapRecord rec = old;
  rec.traverses.push_back(std::move(ti));
  AssignRowOffsets(&rec.traverses);
  rec.generation += 1;
  rec.next_traverse = rec.traverses.back().id + 1;
  rec.stored_dim = k;
  rec.index_type = index::IndexTypeName(type);
  return rec;
}

}  // namespace

Result<BuildOutput> BuildTraverse(KvStore& kv, const MapStoreOptions& opts, const BuildInput& in,
                                  const ProgressFn& progress) {
  DELTAMAP_RETURN_IF_ERROR(Proceed(in.cancel));
  const MapConfig& cfg = in.record.config;
  const uint64_t n = Contiguous(in.manifest);
  index::DescriptorOptions dopt;
  dopt.op = cfg.descriptor;
  dopt.length = cfg.delta_length;
  const uint64_t out_rows = static_cast<uint64_t>(index::OutputCount(static_cast<int64_t>(n), dopt));
  const ChunkReader reader(in.staging_path, cfg.dim, in.manifest);
  // 1. The PCA: fitted once, on the map's first traverse.
  std::shared_ptr<const index::Pca> pca = in.old ? in.old->pca : nullptr;
  std::string pca_blob;
  if (in.record.traverses.empty()) {
    DELTAMAP_ASSIGN_OR_RETURN(pca, FitMapPca(reader, opts, in, out_rows, progress));
    if (pca) pca_blob = pca->Serialize();
    DELTAMAP_RETURN_IF_ERROR(Proceed(in.cancel));
  }
  const index::MapSpace space(cfg.descriptor, cfg.delta_length, cfg.dim, pca);
  const uint32_t k = static_cast<uint32_t>(space.dim());
  // 2. The new generation's vectors: the old rows, then this traverse's, in
  // place (one allocation: page faults cost ~1 s per GB on these VMs).
  const uint64_t old_rows = in.old && in.old->index ? in.old->index->size() : 0;
  index::Matrix all(old_rows + out_rows, k);
  if (old_rows) std::memcpy(all.data(), in.old->index->vectors().data(), old_rows * k * sizeof(float));
  double delta_norm = 0.0;
  uint32_t crc = 0;
  DELTAMAP_RETURN_IF_ERROR(
      ProjectStaged(reader, space, n, old_rows, out_rows, &all, &delta_norm, &crc, in.cancel, progress));
  // 3. The index over every traverse of the new generation.
  progress("index", 0.0);
  const index::IndexOptions iopt = ResolveIndex(cfg, all.rows(), opts.exact_max_rows);
  DELTAMAP_ASSIGN_OR_RETURN(std::shared_ptr<const index::NnIndex> idx, index::BuildIndex(std::move(all), iopt));
  DELTAMAP_ASSIGN_OR_RETURN(std::string index_blob, idx->SerializeStructure());
  DELTAMAP_RETURN_IF_ERROR(Proceed(in.cancel));
  // 4-5. Vectors, then the publishing batch.
  TraverseInfo ti;
  ti.id = in.record.next_traverse;
  ti.name = in.traverse;
  ti.frames = n;
  ti.first_centre = index::FirstCentre(dopt);
  ti.rows = out_rows;
  ti.delta_norm = delta_norm;
  ti.frames_crc32 = crc;
  DELTAMAP_RETURN_IF_ERROR(
      WriteNewVectors(kv, opts, in.record.id, ti.id, idx->vectors(), old_rows, in.cancel, progress));
  DELTAMAP_RETURN_IF_ERROR(Proceed(in.cancel));
  BuildOutput out;
  out.record = NextRecord(in.record, ti, k, iopt.type);
  progress("commit", 0.0);
  DELTAMAP_RETURN_IF_ERROR(Publish(kv, opts, in.map, in.traverse, out.record, pca_blob, index_blob));
  // 6. The snapshot to serve.
  MapSnapshot s;
  s.name = in.map;
  s.id = out.record.id;
  s.config = cfg;
  s.generation = out.record.generation;
  s.stored_dim = k;
  s.traverses = out.record.traverses;
  s.pca = pca;
  s.index = std::move(idx);
  s.index_options = iopt;
  if (in.old) {
    s.positions = in.old->positions;
    s.frame_ids = in.old->frame_ids;
  }
  out.snapshot = MakeSnapshot(std::move(s));
  return out;
}

Result<BuildOutput> RemoveTraverse(KvStore& kv, const MapStoreOptions& opts, const MapRecord& record,
                                   const std::shared_ptr<const MapSnapshot>& old, size_t gone) {
  const TraverseInfo removed = record.traverses[gone];
  BuildOutput out;
  out.record = record;
  out.record.traverses.erase(out.record.traverses.begin() + static_cast<long>(gone));
  AssignRowOffsets(&out.record.traverses);
  out.record.generation += 1;
  uint64_t rows = 0;
  for (const auto& t : out.record.traverses) rows += t.rows;
  const size_t k = record.stored_dim;
  const index::IndexOptions iopt = ResolveIndex(record.config, rows, opts.exact_max_rows);
  std::shared_ptr<const index::NnIndex> idx;
  std::string blob;
  if (rows > 0) {
    index::Matrix all(rows, k);
    size_t dst = 0;
    for (const auto& t : record.traverses) {
      if (t.id == removed.id) continue;
      std::memcpy(all.row(dst), old->index->vectors().row(t.row_offset), t.rows * k * sizeof(float));
      dst += t.rows;
    }
    DELTAMAP_ASSIGN_OR_RETURN(idx, index::BuildIndex(std::move(all), iopt));
    DELTAMAP_ASSIGN_OR_RETURN(blob, idx->SerializeStructure());
  }
  out.record.index_type = index::IndexTypeName(iopt.type);
  KvStore::Batch b;
  b.Put(Cf::kMeta, keys::MapRecord(old->name), EncodeMapRecord(out.record));
  if (idx)
    b.Put(Cf::kBlobs, keys::Blob(record.id, BlobKind::kIndex), blob);
  else
    b.Delete(Cf::kBlobs, keys::Blob(record.id, BlobKind::kIndex));
  const std::string vp = keys::VectorsOfTraverse(record.id, removed.id);
  b.DeleteRange(Cf::kVectors, vp, keys::PrefixEnd(vp));
  b.Delete(Cf::kBlobs, keys::Blob(record.id, BlobKind::kPositions, removed.id));
  b.Delete(Cf::kBlobs, keys::Blob(record.id, BlobKind::kFrameIds, removed.id));
  DELTAMAP_RETURN_IF_ERROR(kv.Write(b, opts.sync));
  MapSnapshot s = *old;
  s.generation = out.record.generation;
  s.traverses = out.record.traverses;
  s.positions.erase(s.positions.begin() + static_cast<long>(gone));
  if (gone < s.frame_ids.size()) s.frame_ids.erase(s.frame_ids.begin() + static_cast<long>(gone));
  s.index = std::move(idx);
  s.index_options = iopt;
  out.snapshot = MakeSnapshot(std::move(s));
  return out;
}

}  // namespace deltamap::api
