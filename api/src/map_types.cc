#include "deltamap/api/map_types.h"

#include <algorithm>
#include <cctype>

namespace deltamap::api {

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
         flann.trees == o.flann.trees && flann.checks == o.flann.checks && sequence == o.sequence && whiten == o.whiten;
}

Status ValidateMapConfig(const MapConfig& c) {
  if (c.dim < 1 || c.dim > 65536) return Status::InvalidArgument("dim must be in [1, 65536]");
  if (c.descriptor != index::DescriptorOp::kRaw)
    DELTAMAP_RETURN_IF_ERROR(index::ValidateLength(c.descriptor, c.delta_length));
  if (c.pca_components < 0 || c.pca_components > 4096)
    return Status::InvalidArgument("pca_components must be in [0, 4096]");
  if (c.seqmatch_length < 1 || c.seqmatch_length > 1000)
    return Status::InvalidArgument("seqmatch_length must be in [1, 1000]");
  if (c.whiten && c.pca_components == 0) {
    return Status::InvalidArgument("whiten needs a PCA (pca_components > 0): it scales the PCA's components");
  }
  if (c.flann.branching < 2 || c.flann.iterations < 1 || c.flann.trees < 1 || c.flann.checks < 0) {
    return Status::InvalidArgument("bad FLANN parameters");
  }
  return Status::Ok();
}

Status CheckName(const std::string& what, const std::string& s) {
  const bool chars = !s.empty() && s.size() <= kMaxNameLength && std::all_of(s.begin(), s.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.';
  });
  if (!chars || s == "." || s == "..") {
    return Status::InvalidArgument(what + " name must be 1-" + std::to_string(kMaxNameLength) +
                                   " characters of [A-Za-z0-9_.-], not '.' or '..'");
  }
  return Status::Ok();
}

std::pair<size_t, int64_t> MapSnapshot::Locate(uint64_t row) const {
  const auto it = std::upper_bound(segment_starts.begin(), segment_starts.end(), static_cast<int64_t>(row));
  const size_t t = static_cast<size_t>(it - segment_starts.begin()) - 1;
  const TraverseInfo& ti = traverses[t];
  return {t, ti.first_centre + static_cast<int64_t>(row - ti.row_offset)};
}

void AssignRowOffsets(std::vector<TraverseInfo>* traverses) {
  uint64_t off = 0;
  for (auto& t : *traverses) {
    t.row_offset = off;
    off += t.rows;
  }
}

std::shared_ptr<const MapSnapshot> MakeSnapshot(MapSnapshot s) {
  AssignRowOffsets(&s.traverses);
  s.segment_starts.clear();
  for (const auto& t : s.traverses) s.segment_starts.push_back(static_cast<int64_t>(t.row_offset));
  s.positions.resize(s.traverses.size());
  s.frame_ids.resize(s.traverses.size());
  std::vector<double> norms;
  for (const auto& t : s.traverses)
    if (t.delta_norm > 0) norms.push_back(t.delta_norm);
  std::sort(norms.begin(), norms.end());
  s.delta_norm = norms.empty() ? 0.0 : norms[norms.size() / 2];
  return std::make_shared<const MapSnapshot>(std::move(s));
}

index::IndexOptions ResolveIndex(const MapConfig& c, uint64_t rows, uint64_t exact_max_rows) {
  index::IndexOptions o = c.flann;
  const bool flann = c.index == IndexChoice::kFlann || (c.index == IndexChoice::kAuto && rows > exact_max_rows);
  o.type = flann ? index::IndexType::kFlannKMeans : index::IndexType::kExact;
  return o;
}

}  // namespace deltamap::api
