// GroupView: what the REST layer needs of a replica group (docs/scaling.md,
// "Replica groups"). The election itself runs in server/ (etcd); the REST
// layer asks who may write, who the writer is, and how many followers serve
// a map's generation.
#pragma once

#include <cstdint>
#include <map>
#include <string>

#include "deltamap/api/backups.h"
#include "deltamap/base/status.h"

namespace deltamap::api {

struct GroupStatus {
  std::string group;
  std::string node;
  std::string role;  // "writer", "follower" or "candidate"
  uint64_t term = 0;  // the current writer's term (0: none known)
  std::string writer;          // the current writer's node id ("" when none)
  std::string writer_address;  // its HOST:PORT
  uint64_t serving_backup = 0;
  std::map<std::string, uint64_t> maps;  // what this node serves: map -> generation
};

class GroupView {
 public:
  virtual ~GroupView() = default;
  virtual GroupStatus status() const = 0;
  // Whether this node takes writes now: it is the elected writer, has
  // published its term's first backup, and renewed its lease recently
  // enough that the lease cannot have ended (fencing).
  virtual bool may_write() const = 0;
  // Followers of the group that serve `map` at `generation`, as they last
  // reported it.
  virtual uint32_t Replicas(const std::string& map, uint64_t generation) const = 0;
  // A backup now, of the writer's term (POST /v1/admin/backups in a group);
  // kFailedPrecondition on a node that is not the writer.
  virtual Result<BackupManifest> BackupNow() = 0;
};

}  // namespace deltamap::api
