#include "deltamap/clients/stress_files.h"

#include <cstring>
#include <sstream>

#include "deltamap/clients/offline.h"
#include "deltamap/index/npy.h"

namespace deltamap::clients {
namespace {

std::string Json(const index::StressOptions& o, const index::StressStream& s, size_t source_rows) {
  std::ostringstream j;
  j << "{\"kind\": \"" << index::StressKindName(o.kind) << "\", \"seed\": " << o.seed
    << ", \"source_frames\": " << source_rows << ", \"frames\": " << s.rows.size() << ", \"jumps\": [";
  for (size_t i = 0; i < s.jumps.size(); ++i) j << (i ? ", " : "") << s.jumps[i];
  j << "], \"stopped\": [";
  bool first = true;
  for (size_t t = 0; t < s.stopped.size(); ++t) {
    if (!s.stopped[t]) continue;
    j << (first ? "" : ", ") << t;
    first = false;
  }
  j << "]}\n";
  return j.str();
}

}  // namespace

Status WriteStressStream(const std::string& in_npy, const index::StressOptions& o, const std::string& out_dir,
                         std::string* summary, index::StressStream* made) {
  DELTAMAP_ASSIGN_OR_RETURN(index::Matrix src, ReadNpyFile(in_npy));
  DELTAMAP_ASSIGN_OR_RETURN(index::StressStream s, index::MakeStressStream(src.rows(), o));
  index::Matrix out(s.rows.size(), src.dim());
  std::vector<double> truth(2 * s.rows.size(), 0.0), ref(2 * src.rows(), 0.0);
  for (size_t t = 0; t < s.rows.size(); ++t) {
    std::memcpy(out.row(t), src.row(static_cast<size_t>(s.rows[t])), src.dim() * sizeof(float));
    truth[2 * t] = static_cast<double>(s.rows[t]);
  }
  for (size_t i = 0; i < src.rows(); ++i) ref[2 * i] = static_cast<double>(i);
  DELTAMAP_RETURN_IF_ERROR(MakeDirs(out_dir));
  DELTAMAP_RETURN_IF_ERROR(WriteFile(out_dir + "/query.npy", index::EncodeNpy(out.view())));
  DELTAMAP_RETURN_IF_ERROR(
      WriteFile(out_dir + "/query_positions.npy", index::EncodeNpyDoubles(truth, s.rows.size(), 2)));
  DELTAMAP_RETURN_IF_ERROR(WriteFile(out_dir + "/ref_positions.npy", index::EncodeNpyDoubles(ref, src.rows(), 2)));
  DELTAMAP_RETURN_IF_ERROR(WriteFile(out_dir + "/stress.json", Json(o, s, src.rows())));
  std::ostringstream m;
  m << "deltamap: " << index::StressKindName(o.kind) << " stream of " << in_npy << " (seed " << o.seed
    << "): " << s.rows.size() << " frames from " << src.rows() << " into " << out_dir;
  *summary = m.str();
  if (made) *made = std::move(s);
  return Status::Ok();
}

}  // namespace deltamap::clients
