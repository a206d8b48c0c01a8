// ResumeBuild: a new replica group writer finishing a commit its
// predecessor acknowledged and was building when it died (a manifest's
// `pending`, docs/scaling.md): the staged frames, kept with the backups as
// raw float32 rows, are staged again on this node's map (chunks it already
// holds are acknowledged as duplicates) and the commit is queued as POST
// .../commit would queue it.
#pragma once

#include <string>

#include "deltamap/api/backups.h"
#include "deltamap/api/map_store.h"
#include "deltamap/api/rest.h"
#include "deltamap/base/status.h"

namespace deltamap::server {

Status ResumeBuild(api::MapStore& store, api::RestApi& api, const api::BackupManifest::Pending& p,
                   const std::string& file);

}  // namespace deltamap::server
