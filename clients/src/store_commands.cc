// `deltamap store ...`: offline administration of a map store directory
// (the embedded RocksDB a deltamapd serves). Links api/; never talks HTTP.
// The store directory must not be open by a running server (RocksDB's lock).
#include "deltamap/clients/store_commands.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <iostream>

#include "deltamap/api/backups.h"
#include "deltamap/api/map_store.h"
#include "deltamap/api/matcher.h"
#include "deltamap/clients/offline.h"
#include "deltamap/index/npy.h"

namespace deltamap::clients {
namespace {

using Clock = std::chrono::steady_clock;

Result<std::unique_ptr<api::MapStore>> OpenStore(const std::string& dir) {
  if (dir.empty()) return Status::InvalidArgument("--data-dir is required");
  api::MapStoreOptions o;
  o.path = dir;
  o.log = [](const std::string& ev, const std::string& map, const std::string& detail) {
    std::fprintf(stderr, "deltamap: store event %s%s%s: %s\n", ev.c_str(), map.empty() ? "" : " ", map.c_str(),
                 detail.c_str());
  };
  return api::MapStore::Open(o);
}

std::string Fmt(const char* f, double v) {
  char b[64];
  std::snprintf(b, sizeof(b), f, v);
  return b;
}

void PrintStatus(const api::MapStatus& s, std::ostream& out) {
  out << "map " << s.name << ": " << api::MapStateName(s.state) << ", generation " << s.generation << ", " << s.frames
      << " vectors of dim " << s.stored_dim << " (input " << s.config.dim << "-D, "
      << index::DescriptorOpName(s.config.descriptor) << " L=" << s.config.delta_length << ", pca "
      << s.config.pca_components << ", seqmatch " << s.config.seqmatch_length << ", index "
      << api::IndexChoiceName(s.config.index) << (s.index_description.empty() ? "" : " = " + s.index_description)
      << ")";
  if (s.explained_variance > 0) out << ", PCA explained variance " << Fmt("%.3f", s.explained_variance);
  out << "\n";
  if (!s.message.empty()) out << "  message: " << s.message << "\n";
  for (const auto& t : s.traverses) {
    out << "  traverse " << t.name << ": " << t.frames << " frames, " << t.rows << " vectors (centres "
        << t.first_centre << ".." << t.first_centre + static_cast<int64_t>(t.rows) - 1 << ")"
        << (t.has_positions ? ", positions" : "") << (t.has_frame_ids ? ", frame ids" : "") << "\n";
  }
  for (const auto& [t, n] : s.staging) out << "  staging " << t << ": " << n << " contiguous frames\n";
}

}  // namespace

Status StoreCreate(const std::string& dir, const std::string& map, const api::MapConfig& cfg, std::ostream& out) {
  DELTAMAP_ASSIGN_OR_RETURN(auto store, OpenStore(dir));
  bool created = false;
  DELTAMAP_RETURN_IF_ERROR(store->CreateMap(map, cfg, &created));
  out << (created ? "created" : "exists, same configuration:") << " map " << map << "\n";
  return Status::Ok();
}

Status StoreIngest(const std::string& dir, const std::string& map, const std::string& traverse, const std::string& npy,
                   size_t chunk, std::ostream& out) {
  if (chunk == 0) return Status::InvalidArgument("--chunk must be >= 1");
  DELTAMAP_ASSIGN_OR_RETURN(auto store, OpenStore(dir));
  DELTAMAP_ASSIGN_OR_RETURN(auto reader, NpyRowReader::Open(npy));
  const bool tty = isatty(STDERR_FILENO);
  // Resume: skip what is already staged for this traverse.
  uint64_t start = 0;
  DELTAMAP_ASSIGN_OR_RETURN(api::MapStatus st, store->GetStatus(map));
  for (const auto& [t, n] : st.staging) {
    if (t == traverse) start = n;
  }
  if (start > reader->rows()) return Status::FailedPrecondition("more frames are staged than the file has");
  if (start) {
    // Position the reader after the staged prefix by reading through it.
    index::Matrix skip;
    for (uint64_t off = 0; off < start; off += chunk)
      DELTAMAP_RETURN_IF_ERROR(reader->Next(std::min<uint64_t>(chunk, start - off), &skip));
    std::fprintf(stderr, "deltamap: resuming %s/%s at frame %llu\n", map.c_str(), traverse.c_str(),
                 static_cast<unsigned long long>(start));
  }
  const auto t0 = Clock::now();
  index::Matrix rows;
  for (uint64_t off = start; off < reader->rows(); off += chunk) {
    const size_t n = static_cast<size_t>(std::min<uint64_t>(chunk, reader->rows() - off));
    DELTAMAP_RETURN_IF_ERROR(reader->Next(n, &rows));
    auto r = store->PutChunk(map, traverse, off, rows.view());
    if (!r.ok()) return r.status();
    if (tty) {
      const double secs = std::chrono::duration<double>(Clock::now() - t0).count();
      const double done = static_cast<double>(off + n - start), rate = done / std::max(secs, 1e-9);
      std::fprintf(stderr, "\rupload %llu/%llu frames  %.0f frames/s  ETA %.0f s   ",
                   static_cast<unsigned long long>(off + n), static_cast<unsigned long long>(reader->rows()), rate,
                   static_cast<double>(reader->rows() - off - n) / std::max(rate, 1e-9));
    }
  }
  if (tty) std::fprintf(stderr, "\n");
  std::string last_phase;
  auto res = store->Commit(map, traverse, [&](const std::string& phase, double f) {
    if (!tty) return;
    if (phase != last_phase && !last_phase.empty()) std::fprintf(stderr, "\n");
    last_phase = phase;
    std::fprintf(stderr, "\rbuild %-8s %3.0f%%", phase.c_str(), 100.0 * f);
  });
  if (tty) std::fprintf(stderr, "\n");
  if (!res.ok()) return res.status();
  const double secs = std::chrono::duration<double>(Clock::now() - t0).count();
  out << "committed " << map << "/" << traverse << ": " << reader->rows() << " frames in " << Fmt("%.2f", secs)
      << " s\n";
  PrintStatus(*res, out);
  return Status::Ok();
}

Status StorePositions(const std::string& dir, const std::string& map, const std::string& traverse,
                      const std::string& npy, std::ostream& out) {
  DELTAMAP_ASSIGN_OR_RETURN(auto store, OpenStore(dir));
  DELTAMAP_ASSIGN_OR_RETURN(std::string bytes, ReadFile(npy));
  uint64_t rows = 0;
  auto xy = index::ParseNpyDoubles(bytes, 2, &rows);
  if (!xy.ok()) return Status(xy.status().code(), npy + ": " + xy.status().message());
  DELTAMAP_RETURN_IF_ERROR(store->PutPositions(map, traverse, std::move(xy).value()));
  out << "stored " << rows << " positions for " << map << "/" << traverse << "\n";
  return Status::Ok();
}

Status StoreFrameIds(const std::string& dir, const std::string& map, const std::string& traverse,
                     const std::string& npy, std::ostream& out) {
  DELTAMAP_ASSIGN_OR_RETURN(auto store, OpenStore(dir));
  DELTAMAP_ASSIGN_OR_RETURN(std::string bytes, ReadFile(npy));
  uint64_t rows = 0;
  auto ids = index::ParseNpyDoubles(bytes, 1, &rows);
  if (!ids.ok()) return Status(ids.status().code(), npy + ": " + ids.status().message());
  DELTAMAP_RETURN_IF_ERROR(store->PutFrameIds(map, traverse, std::move(ids).value()));
  out << "stored " << rows << " frame ids for " << map << "/" << traverse << "\n";
  return Status::Ok();
}

Status StoreStatus(const std::string& dir, const std::string& map, std::ostream& out) {
  DELTAMAP_ASSIGN_OR_RETURN(auto store, OpenStore(dir));
  if (!map.empty()) {
    DELTAMAP_ASSIGN_OR_RETURN(api::MapStatus s, store->GetStatus(map));
    PrintStatus(s, out);
    return Status::Ok();
  }
  const auto all = store->List();
  if (all.empty()) out << "no maps in " << dir << "\n";
  for (const auto& s : all) PrintStatus(s, out);
  return Status::Ok();
}

Status StoreDelete(const std::string& dir, const std::string& map, const std::string& traverse, std::ostream& out) {
  DELTAMAP_ASSIGN_OR_RETURN(auto store, OpenStore(dir));
  if (traverse.empty()) {
    DELTAMAP_RETURN_IF_ERROR(store->DeleteMap(map));
    out << "deleted map " << map << "\n";
  } else {
    DELTAMAP_RETURN_IF_ERROR(store->DeleteTraverse(map, traverse));
    out << "deleted traverse " << map << "/" << traverse << "\n";
  }
  return Status::Ok();
}

Status StoreBackup(const std::string& dir, const std::string& to, std::ostream& out) {
  DELTAMAP_ASSIGN_OR_RETURN(auto store, OpenStore(dir));
  DELTAMAP_RETURN_IF_ERROR(store->Backup(to));
  out << "backup of " << dir << " written to " << to << " (open it with --data-dir " << to << ")\n";
  return Status::Ok();
}

Status StoreRestore(const std::string& backup_dir, uint64_t id, const std::string& to, std::ostream& out) {
  std::vector<std::string> damaged;
  DELTAMAP_ASSIGN_OR_RETURN(std::vector<api::BackupManifest> all, api::ListBackups(backup_dir, &damaged));
  for (const auto& d : damaged) out << "skipped a damaged manifest: " << d << "\n";
  if (all.empty()) return Status::NotFound("no backup in '" + backup_dir + "'");
  const api::BackupManifest* m = &all.back();
  if (id != 0) {
    auto it = std::find_if(all.begin(), all.end(), [id](const api::BackupManifest& b) { return b.id == id; });
    if (it == all.end()) return Status::NotFound("no backup " + std::to_string(id) + " in '" + backup_dir + "'");
    m = &*it;
  }
  DELTAMAP_RETURN_IF_ERROR(api::RestoreBackup(backup_dir, *m, to));
  DELTAMAP_ASSIGN_OR_RETURN(auto store, OpenStore(to));
  for (const auto& e : m->maps) {
    DELTAMAP_ASSIGN_OR_RETURN(api::MapStatus s, store->GetStatus(e.name));
    if (s.generation != e.generation) {
      return Status::Corruption("restored map '" + e.name + "' is at generation " + std::to_string(s.generation) +
                                ", the backup says " + std::to_string(e.generation));
    }
    out << e.name << ": generation " << e.generation << ", " << e.frames << " frames, " << api::MapStateName(s.state)
        << "\n";
  }
  out << "backup " << m->id << " of " << backup_dir << " restored into " << to << " (serve it with --data-dir " << to
      << ")\n";
  return Status::Ok();
}

Status StoreMatch(const std::string& dir, const std::string& map, const std::string& query_npy,
                  const api::MatchParams& params, const std::string& out_csv, std::ostream& out) {
  DELTAMAP_ASSIGN_OR_RETURN(auto store, OpenStore(dir));
  auto snap = store->Snapshot(map);
  if (!snap) {
    DELTAMAP_ASSIGN_OR_RETURN(api::MapStatus s, store->GetStatus(map));
    return Status::FailedPrecondition("map '" + map + "' is " + api::MapStateName(s.state) + ", not ready" +
                                      (s.message.empty() ? "" : ": " + s.message));
  }
  DELTAMAP_ASSIGN_OR_RETURN(index::Matrix q, ReadNpyFile(query_npy));
  // SeqMatch's CSV lists every frame's candidates.
  api::MatchParams p = params;
  DELTAMAP_ASSIGN_OR_RETURN(const api::SequenceMethod method, api::ResolveMatchMethod(*snap, p));
  p.ranked = method == api::SequenceMethod::kSeqMatch;
  DELTAMAP_ASSIGN_OR_RETURN(auto matches, api::MatchQuery(*snap, q.view(), p));
  std::vector<MatchRow> rows;
  for (const auto& m : matches) {
    MatchRow r;
    r.query = static_cast<int64_t>(m.seq);
    r.match = m.frame;
    r.distance = m.score;
    r.single_frame_distance = m.single_frame_score;
    r.ratio = m.ratio;
    if (m.ranked) r.ranked = *m.ranked;
    rows.push_back(std::move(r));
  }
  std::string csv = MatchesToCsv(rows);
  if (out_csv.empty()) {
    out << csv;
  } else {
    DELTAMAP_RETURN_IF_ERROR(WriteFile(out_csv, csv));
  }
  return Status::Ok();
}

}  // namespace deltamap::clients
