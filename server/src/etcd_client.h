// EtcdClient: the few calls of etcd v3 a replica group needs (leases, a
// create-if-absent transaction, reads of a key or a prefix, puts), through
// etcd's JSON gateway over plain HTTP (POST /v3/...), so no gRPC library is
// needed. Synchronous, one request at a time, each bounded by `timeout_s`;
// with several endpoints, one that fails is left for the next (sticky on the
// one that answers). Not thread-safe: one owner thread.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "deltamap/base/status.h"

namespace deltamap::server {

class EtcdClient {
 public:
  struct Kv {
    std::string key, value;
    int64_t create_revision = 0;  // the revision that created the key: grows with every re-creation
    int64_t mod_revision = 0;
    int64_t lease = 0;
  };

  // `endpoints`: http://HOST:PORT each. kInvalidArgument for one that is not.
  static Result<std::unique_ptr<EtcdClient>> Create(const std::vector<std::string>& endpoints, double timeout_s);
  ~EtcdClient();

  Result<int64_t> Grant(int64_t ttl_s);  // a new lease's id
  // Renews `lease` once; its remaining TTL in seconds, 0 when it is gone
  // (expired or revoked).
  Result<int64_t> KeepAlive(int64_t lease);
  Status Revoke(int64_t lease);
  // Creates `key` = `value` attached to `lease` unless the key exists. The
  // first is whether this call created it; the second, the key as it is
  // after the call (this one's or the existing one's).
  Result<std::pair<bool, Kv>> CreateIfAbsent(const std::string& key, const std::string& value, int64_t lease);
  Result<std::optional<Kv>> Get(const std::string& key);
  Result<std::vector<Kv>> Prefix(const std::string& prefix);
  Status Put(const std::string& key, const std::string& value, int64_t lease = 0);
  // Deletes `key` if it was created at `create_revision` (a writer
  // resigning deletes only its own election key).
  Status DeleteIfCreatedAt(const std::string& key, int64_t create_revision);

 private:
  struct Impl;
  EtcdClient();
  Result<std::string> Call(const std::string& path, const std::string& body);
  std::unique_ptr<Impl> impl_;
};

}  // namespace deltamap::server
