// GroupMember: this node's part in a replica group (docs/scaling.md,
// "Replica groups"). Every member runs the same loop, one tick a fifth of
// the lease TTL:
//
//   - keeps its etcd lease alive (one lease per member, --lease-ttl);
//   - with no writer elected, and its copy the newest backup it may take,
//     campaigns: a create-if-absent of <prefix>/writer under its lease. The
//     winner's term is that key's create revision, which grows with every
//     election. It publishes a backup of its term at once, then takes writes;
//   - as the writer, backs up every change into the shared backup directory
//     (each manifest carries the term, so a deposed writer can never publish
//     again: CreateBackup refuses under a newer term) and stops taking writes
//     when its lease could have ended (renewed less than 0.8 TTL ago, judged
//     by its own clock), when the lease is revoked, or when the key is not its own;
//   - as a follower, takes each newer backup (api::Follower, which refuses one
//     that goes back in id or term or loses maps);
//   - reports what it serves under <prefix>/members/<node> (with its lease,
//     so a dead member's report goes with it); the writer counts those
//     reports into each map's `replicas`.
//
// <prefix> is /deltamap/groups/<group>. Run() on one thread; the GroupView
// calls from any.
#pragma once

#include <atomic>
#include <chrono>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "deltamap/api/follower.h"
#include "deltamap/api/group.h"
#include "backup_health.h"
#include "backup_puller.h"
#include "etcd_client.h"

namespace deltamap::server {

struct GroupOptions {
  std::string group;
  std::string node;
  std::string address;     // HOST:PORT others reach this node at (or SetAddress())
  std::string backup_dir;  // shared by the group's members
  std::vector<std::string> etcd;
  double lease_ttl_s = 5;
  uint32_t backup_keep = 4;
  double backup_every_s = 1;  // the writer looks for changes to back up this often
  // --backup-transfer http: backup_dir is this member's own, and as a
  // follower it copies the writer's backup files into it over HTTP with
  // admin_key (BackupPuller) before each look for a newer backup.
  bool pull = false;
  std::string admin_key;
};

class GroupMember final : public api::GroupView {
 public:
  using LogFn = std::function<void(const std::string& level, const std::string& msg, const std::string& detail)>;
  // `health` (not owned, may be null) gets every backup's outcome.
  static Result<std::unique_ptr<GroupMember>> Create(GroupOptions opts, api::Follower& follower, LogFn log,
                                                     BackupHealth* health = nullptr);
  ~GroupMember() override;

  // HOST:PORT others reach this node at; set before Run() when the options
  // had none (a server listening on port 0 learns its port at start).
  const std::string& address() const { return address_; }
  void SetAddress(std::string a) { address_ = std::move(a); }
  // Ticks until *stop.
  void Run(const std::atomic<bool>& stop);
  // At shutdown, after Run() returned: a writer hands over at once (deletes
  // its election key) and every member revokes its lease.
  void Resign();

  api::GroupStatus status() const override;
  bool may_write() const override;
  uint32_t Replicas(const std::string& map, uint64_t generation) const override;
  Result<api::BackupManifest> BackupNow() override;

  // For metrics: elections this node won, and manifests the writer published.
  uint64_t elections_won() const { return elections_won_; }
  // What a new writer does with a commit its predecessor acknowledged and
  // was building (a manifest's `pending`): `file` holds its staged frames.
  // Called on Run()'s thread: it must return at once (start the work apart).
  using ResumeFn = std::function<void(const api::BackupManifest::Pending& p, const std::string& file)>;
  void SetResume(ResumeFn fn) { resume_ = std::move(fn); }

 private:
  using Clock = std::chrono::steady_clock;
  struct Member {
    std::string node, role;
    uint64_t serving_backup = 0, serving_term = 0;
    std::map<std::string, uint64_t> maps;
  };
  GroupMember(GroupOptions opts, api::Follower& follower, LogFn log, std::unique_ptr<EtcdClient> etcd,
              BackupHealth* health);
  void Tick();
  bool RenewLease();
  void Campaign();
  void BecomeWriter(int64_t term);
  void StepDown(const std::string& why);
  void FollowWriter(const EtcdClient::Kv& key);
  void PollBackups();
  // Whether no live member reports a newer backup than the one this serves.
  bool HoldsTheNewestCopy();
  void BackupIfChanged();
  void ReadMembers();
  void Report();
  Result<api::BackupManifest> Publish(uint64_t term);
  std::string Key(const std::string& leaf) const { return "/deltamap/groups/" + opts_.group + "/" + leaf; }

  const GroupOptions opts_;
  api::Follower& follower_;
  const LogFn log_;
  std::unique_ptr<EtcdClient> etcd_;  // Run()'s thread only
  std::unique_ptr<BackupPuller> puller_;  // with pull; Run()'s thread only
  BackupHealth* const health_;

  // Run()'s thread only.
  std::string address_;
  int64_t lease_ = 0;
  Clock::time_point renewed_{};
  Clock::time_point last_backup_look_{};
  std::string last_signature_;
  std::string last_backup_error_;  // logged once until it changes or a backup works
  std::string last_pull_error_;
  std::string last_report_;
  int ticks_since_report_ = 0;

  mutable std::mutex mu_;  // guards the fields below
  std::string role_ = "candidate";
  uint64_t term_ = 0;
  std::string writer_, writer_address_;
  std::vector<Member> members_;
  std::mutex backup_mu_;  // one Publish() at a time
  ResumeFn resume_;
  std::vector<api::BackupManifest::Pending> resuming_;  // guarded by backup_mu_: listed until built

  std::atomic<bool> writable_{false};          // writer with its term's first backup published
  std::atomic<int64_t> write_until_ns_{0};     // steady clock: writes stop here unless renewed
  std::atomic<uint64_t> elections_won_{0};
};

}  // namespace deltamap::server
