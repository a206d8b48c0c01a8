// GroupMember: the election loop of a replica group's member (the design is
// in group_member.h and docs/scaling.md).
#include "group_member.h"

#include <cmath>
#include <nlohmann/json.hpp>
#include <thread>

#include "deltamap/api/backups.h"

namespace deltamap::server {

using Json = nlohmann::json;

namespace {

int64_t Ns(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(t.time_since_epoch()).count();
}

std::string Str(const Json& j, const char* k) { return j.contains(k) && j[k].is_string() ? j[k].get<std::string>() : ""; }

}  // namespace

GroupMember::GroupMember(GroupOptions opts, api::Follower& follower, LogFn log, std::unique_ptr<EtcdClient> etcd,
                         BackupHealth* health)
    : opts_(std::move(opts)),
      follower_(follower),
      log_(std::move(log)),
      etcd_(std::move(etcd)),
      health_(health),
      address_(opts_.address) {
  if (opts_.pull) puller_ = std::make_unique<BackupPuller>(opts_.backup_dir, opts_.admin_key, 30.0);
}

GroupMember::~GroupMember() = default;

Result<std::unique_ptr<GroupMember>> GroupMember::Create(GroupOptions opts, api::Follower& follower, LogFn log,
                                                         BackupHealth* health) {
  if (opts.group.empty()) return Status::InvalidArgument("a replica group needs a name (--group)");
  if (opts.backup_dir.empty()) return Status::InvalidArgument("a replica group needs --backup-dir, shared by its members");
  if (opts.lease_ttl_s < 2) return Status::InvalidArgument("--lease-ttl must be at least 2 seconds");
  // An etcd call may take at most a fifth of the TTL, so a writer cut off
  // from etcd still learns it in time to stop writing before the lease ends.
  DELTAMAP_ASSIGN_OR_RETURN(auto etcd, EtcdClient::Create(opts.etcd, std::max(0.2, opts.lease_ttl_s / 5)));
  return std::unique_ptr<GroupMember>(
      new GroupMember(std::move(opts), follower, std::move(log), std::move(etcd), health));
}

void GroupMember::Run(const std::atomic<bool>& stop) {
  const auto tick = std::chrono::duration<double>(std::clamp(opts_.lease_ttl_s / 5, 0.1, 1.0));
  while (!stop) {
    const auto next = Clock::now() + std::chrono::duration_cast<Clock::duration>(tick);
    Tick();
    while (!stop && Clock::now() < next) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

void GroupMember::Tick() {
  const bool writer = writable_ || status().role == "writer";
  if (!RenewLease()) {
    const auto lease_end = renewed_ + std::chrono::duration_cast<Clock::duration>(
                                          std::chrono::duration<double>(opts_.lease_ttl_s));
    if (writer && Clock::now() >= lease_end) StepDown("its etcd lease could not be renewed within the TTL");
    return;
  }
  auto key = etcd_->Get(Key("writer"));
  if (!key.ok()) return;
  if (writer) {
    if (!*key || (*key)->create_revision != static_cast<int64_t>(status().term)) {
      StepDown("its election key is gone or another member's");
    } else {
      BackupIfChanged();
      ReadMembers();
    }
  } else if (*key) {
    FollowWriter(**key);
    PollBackups();
  } else {
    {
      std::lock_guard<std::mutex> l(mu_);
      role_ = "candidate";
      writer_.clear();
      writer_address_.clear();
    }
    PollBackups();
    Campaign();
  }
  Report();
}

bool GroupMember::RenewLease() {
  const auto t = Clock::now();
  if (lease_ == 0) {
    auto l = etcd_->Grant(static_cast<int64_t>(std::ceil(opts_.lease_ttl_s)));
    if (!l.ok()) return false;
    lease_ = *l;
    renewed_ = t;
    last_report_.clear();  // the report went with the old lease
    return true;
  }
  auto left = etcd_->KeepAlive(lease_);
  if (!left.ok()) return false;
  if (*left == 0) {
    lease_ = 0;
    last_report_.clear();
    if (writable_ || status().role == "writer") StepDown("its etcd lease ended (revoked or expired)");
    return false;
  }
  renewed_ = t;
  write_until_ns_ = Ns(t + std::chrono::duration_cast<Clock::duration>(
                               std::chrono::duration<double>(0.8 * opts_.lease_ttl_s)));
  return true;
}

bool GroupMember::HoldsTheNewestCopy() {
  ReadMembers();
  const api::BackupManifest mine = follower_.serving_manifest();
  std::lock_guard<std::mutex> l(mu_);
  for (const auto& m : members_) {
    if (std::make_pair(m.serving_term, m.serving_backup) > std::make_pair(mine.term, mine.id)) return false;
  }
  return true;
}

void GroupMember::Campaign() {
  const api::Follower::State st = follower_.state();
  // Only the newest copy may win: the newest this member may take from its
  // backup directory, and no older than any live member reports (with
  // --backup-transfer http each member's directory is its own copy).
  if (!st.error.empty() || !st.current || !HoldsTheNewestCopy()) return;
  const std::string value = Json{{"node", opts_.node}, {"address", address_}}.dump();
  auto r = etcd_->CreateIfAbsent(Key("writer"), value, lease_);
  if (!r.ok()) return;
  if (r->first) {
    BecomeWriter(r->second.create_revision);
  } else {
    FollowWriter(r->second);
  }
}

void GroupMember::BecomeWriter(int64_t term) {
  const api::BackupManifest before = follower_.serving_manifest();
  {
    std::lock_guard<std::mutex> b(backup_mu_);
    resuming_.clear();
    for (const auto& p : before.pending) {
      auto s = follower_.store().GetStatus(p.map);
      auto id = follower_.store().MapId(p.map);
      const bool built = s.ok() && std::any_of(s->traverses.begin(), s->traverses.end(),
                                               [&](const auto& t) { return t.name == p.traverse; });
      if (s.ok() && id.ok() && *id == p.id && !built) resuming_.push_back(p);
    }
  }
  {
    std::lock_guard<std::mutex> l(mu_);
    role_ = "writer";
    term_ = static_cast<uint64_t>(term);
    writer_ = opts_.node;
    writer_address_ = address_;
  }
  auto m = Publish(static_cast<uint64_t>(term));
  if (!m.ok()) {
    (void)etcd_->DeleteIfCreatedAt(Key("writer"), term);
    StepDown("its term's first backup failed: " + m.status().ToString());
    return;
  }
  last_signature_ = api::BackupSignature(follower_.store());
  write_until_ns_ = Ns(renewed_ + std::chrono::duration_cast<Clock::duration>(
                                      std::chrono::duration<double>(0.8 * opts_.lease_ttl_s)));
  writable_ = true;
  ++elections_won_;
  log_("info", "elected writer",
       Json{{"term", term}, {"backup", m->id}, {"maps", m->maps.size()}}.dump());
  std::vector<api::BackupManifest::Pending> resume;
  {
    std::lock_guard<std::mutex> b(backup_mu_);
    resume = resuming_;
  }
  for (const auto& p : resume) {
    log_("info", "resuming an acknowledged build", Json{{"map", p.map}, {"traverse", p.traverse}}.dump());
    if (resume_) resume_(p, opts_.backup_dir + "/" + p.file);
  }
}

void GroupMember::StepDown(const std::string& why) {
  const bool was = writable_.exchange(false);
  {
    std::lock_guard<std::mutex> l(mu_);
    if (role_ != "writer" && !was) return;
    role_ = "candidate";
    writer_.clear();
    writer_address_.clear();
  }
  log_("warn", "stopped taking writes", why);
}

void GroupMember::FollowWriter(const EtcdClient::Kv& key) {
  const Json v = Json::parse(key.value, nullptr, false);
  std::lock_guard<std::mutex> l(mu_);
  role_ = "follower";
  term_ = static_cast<uint64_t>(key.create_revision);
  writer_ = v.is_object() ? Str(v, "node") : "";
  writer_address_ = v.is_object() ? Str(v, "address") : "";
}

void GroupMember::PollBackups() {
  std::string writer;
  {
    std::lock_guard<std::mutex> l(mu_);
    writer = writer_address_;
  }
  if (puller_ && !writer.empty() && writer != address_) {
    auto pass = puller_->Mirror(writer);
    const std::string err = pass.ok() ? "" : pass.status().ToString();
    if (!err.empty() && err != last_pull_error_) log_("error", "copying the writer's backups failed", err);
    last_pull_error_ = err;
    if (!pass.ok()) return;
  }
  const uint64_t before = follower_.state().serving;
  auto swapped = follower_.Poll();
  const auto st = follower_.state();
  if (swapped.ok() && *swapped) {
    log_("info", "serving backup",
         Json{{"backup", st.serving}, {"from", before}, {"term", st.serving_term}, {"restore_s", st.last_restore_s}}
             .dump());
  }
}

Result<api::BackupManifest> GroupMember::Publish(uint64_t term) {
  std::lock_guard<std::mutex> b(backup_mu_);
  // Resumed builds stay listed until this store has committed them.
  std::erase_if(resuming_, [this](const api::BackupManifest::Pending& p) {
    auto s = follower_.store().GetStatus(p.map);
    return !s.ok() || std::any_of(s->traverses.begin(), s->traverses.end(),
                                  [&](const auto& t) { return t.name == p.traverse; });
  });
  std::string retention_error;
  auto m = api::CreateBackup(follower_.store(), {opts_.backup_dir, opts_.backup_keep, opts_.node, term, resuming_},
                             &retention_error);
  if (!retention_error.empty()) log_("error", "backup retention failed", retention_error);
  if (m.ok()) follower_.Published(*m);
  if (health_ && m.ok()) health_->Succeeded(m->id, m->term);
  if (health_ && !m.ok()) health_->Failed(m.status().ToString());
  return m;
}

void GroupMember::BackupIfChanged() {
  const auto now = Clock::now();
  if (now - last_backup_look_ < std::chrono::duration<double>(opts_.backup_every_s)) return;
  last_backup_look_ = now;
  const std::string sig = api::BackupSignature(follower_.store());
  if (sig == last_signature_) return;
  auto m = Publish(status().term);
  if (!m.ok()) {
    if (m.status().ToString() != last_backup_error_) log_("error", "automatic backup failed", m.status().ToString());
    last_backup_error_ = m.status().ToString();
    return;
  }
  last_backup_error_.clear();
  last_signature_ = sig;
  log_("info", "backup",
       Json{{"backup", m->id}, {"term", m->term}, {"maps", m->maps.size()}, {"seconds", m->seconds}}.dump());
}

void GroupMember::ReadMembers() {
  auto all = etcd_->Prefix(Key("members/"));
  if (!all.ok()) return;
  std::vector<Member> members;
  for (const auto& kv : *all) {
    const Json v = Json::parse(kv.value, nullptr, false);
    if (!v.is_object() || Str(v, "node") == opts_.node) continue;
    Member m{Str(v, "node"), Str(v, "role"), 0, 0, {}};
    if (v.contains("serving_backup") && v["serving_backup"].is_number_unsigned())
      m.serving_backup = v["serving_backup"].get<uint64_t>();
    if (v.contains("serving_term") && v["serving_term"].is_number_unsigned())
      m.serving_term = v["serving_term"].get<uint64_t>();
    if (v.contains("maps") && v["maps"].is_object()) {
      for (const auto& [name, gen] : v["maps"].items())
        if (gen.is_number_unsigned()) m.maps[name] = gen.get<uint64_t>();
    }
    members.push_back(std::move(m));
  }
  std::lock_guard<std::mutex> l(mu_);
  members_ = std::move(members);
}

void GroupMember::Report() {
  if (lease_ == 0) return;
  const api::GroupStatus s = status();
  Json maps = Json::object();
  for (const auto& [name, gen] : s.maps) maps[name] = gen;
  const std::string value = Json{{"node", s.node},
                                 {"address", address_},
                                 {"role", s.role},
                                 {"term", s.term},
                                 {"serving_backup", s.serving_backup},
                                 {"serving_term", follower_.serving_manifest().term},
                                 {"maps", maps}}
                                .dump();
  if (value == last_report_ && ++ticks_since_report_ < 10) return;
  if (etcd_->Put(Key("members/" + opts_.node), value, lease_).ok()) {
    last_report_ = value;
    ticks_since_report_ = 0;
  }
}

void GroupMember::Resign() {
  if (writable_.exchange(false)) {
    (void)etcd_->DeleteIfCreatedAt(Key("writer"), static_cast<int64_t>(status().term));
    log_("info", "handed the writer role over", "");
  }
  if (lease_) (void)etcd_->Revoke(lease_);
  lease_ = 0;
}

api::GroupStatus GroupMember::status() const {
  api::GroupStatus s;
  {
    std::lock_guard<std::mutex> l(mu_);
    s.role = role_;
    s.term = term_;
    s.writer = writer_;
    s.writer_address = writer_address_;
  }
  s.group = opts_.group;
  s.node = opts_.node;
  s.serving_backup = follower_.state().serving;
  for (const auto& m : follower_.store().List()) s.maps[m.name] = m.generation;
  return s;
}

bool GroupMember::may_write() const {
  return writable_ && Ns(Clock::now()) < write_until_ns_.load();
}

uint32_t GroupMember::Replicas(const std::string& map, uint64_t generation) const {
  std::lock_guard<std::mutex> l(mu_);
  uint32_t n = 0;
  for (const auto& m : members_) {
    const auto it = m.maps.find(map);
    n += m.role == "follower" && it != m.maps.end() && it->second == generation;
  }
  return n;
}

Result<api::BackupManifest> GroupMember::BackupNow() {
  if (!may_write()) return Status::FailedPrecondition("this node is not the group's writer; back up on the writer");
  return Publish(status().term);
}

}  // namespace deltamap::server
