#include "build_resume.h"

#include <cstdio>
#include <memory>
#include <vector>

namespace deltamap::server {

Status ResumeBuild(api::MapStore& store, api::RestApi& api, const api::BackupManifest::Pending& p,
                   const std::string& file) {
  DELTAMAP_ASSIGN_OR_RETURN(api::MapStatus st, store.GetStatus(p.map));
  const size_t dim = st.config.dim;
  if (dim == 0) return Status::FailedPrecondition("map '" + p.map + "' has no dimension");
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> in(std::fopen(file.c_str(), "rb"), &std::fclose);
  if (!in) return Status::NotFound("the staged frames of " + p.map + "/" + p.traverse + " are not in '" + file + "'");
  constexpr size_t kRows = 8192;
  std::vector<float> buf(kRows * dim);
  for (uint64_t off = 0; off < p.frames;) {
    const size_t want = static_cast<size_t>(std::min<uint64_t>(kRows, p.frames - off));
    if (std::fread(buf.data(), sizeof(float) * dim, want, in.get()) != want) {
      return Status::Corruption("'" + file + "' holds fewer than the " + std::to_string(p.frames) + " frames listed");
    }
    DELTAMAP_RETURN_IF_ERROR(store.PutChunk(p.map, p.traverse, off, index::MatrixView(buf.data(), want, dim)).status());
    off += want;
  }
  return api.ResumeCommit(p.map, p.traverse);
}

}  // namespace deltamap::server
