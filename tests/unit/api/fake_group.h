// A replica group view for REST tests: a member of group g1 whose writer is
// n0 at 10.0.0.7:8080, term 42; `writer` makes this node that writer.
// Replicas(m, g) is g + 1 for map "m" (so a test can tell it was asked).
#pragma once

#include <atomic>
#include <string>

#include "deltamap/api/group.h"

namespace deltamap::api::testing {

class FakeGroup : public GroupView {
 public:
  std::atomic<bool> writer{false};
  std::atomic<int> backups{0};
  GroupStatus status() const override {
    GroupStatus s;
    s.group = "g1";
    s.node = writer ? "n0" : "n1";
    s.role = writer ? "writer" : "follower";
    s.term = 42;
    s.writer = "n0";
    s.writer_address = "10.0.0.7:8080";
    s.serving_backup = 9;
    s.maps = {{"m", 3}};
    return s;
  }
  bool may_write() const override { return writer; }
  uint32_t Replicas(const std::string& map, uint64_t generation) const override {
    return map == "m" ? static_cast<uint32_t>(generation) + 1 : 0;
  }
  Result<BackupManifest> BackupNow() override {
    if (!writer) return Status::FailedPrecondition("not the writer");
    ++backups;
    BackupManifest m;
    m.id = 10;
    m.term = 42;
    m.catalog_backup = 1;
    return m;
  }
};

}  // namespace deltamap::api::testing
