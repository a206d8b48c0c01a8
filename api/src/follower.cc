// Follower: local copies under <data_dir>/replica, restore, open and swap.
#include "deltamap/api/follower.h"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <vector>

#include <sstream>

#include "deltamap/api/backups.h"

namespace deltamap::api {
namespace fs = std::filesystem;

namespace {

constexpr const char* kMarker = "RESTORED";

int64_t NowSeconds() {
  return std::chrono::duration_cast<std::chrono::seconds>(std::chrono::system_clock::now().time_since_epoch()).count();
}

// Numbered copies under `replica`, ascending, with whether each is complete.
std::vector<std::pair<uint64_t, bool>> Copies(const std::string& replica) {
  std::vector<std::pair<uint64_t, bool>> out;
  std::error_code ec;
  for (fs::directory_iterator it(replica, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string n = it->path().filename().string();
    if (n.empty() || n.size() > 18 || !std::all_of(n.begin(), n.end(), ::isdigit)) continue;
    std::error_code mec;
    out.emplace_back(std::stoull(n), fs::exists(it->path() / kMarker, mec));
  }
  std::sort(out.begin(), out.end());
  return out;
}

// What copy `dir` holds, from its marker: the manifest (a bare id from
// older versions gives a manifest of that id and no maps).
BackupManifest MarkerManifest(const std::string& dir, uint64_t id) {
  std::ifstream in(dir + "/" + kMarker, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  auto m = ParseBackupManifest(ss.str());
  if (m.ok()) return *m;
  BackupManifest bare;
  bare.id = id;
  return bare;
}

Status WriteMarker(const std::string& dir, const BackupManifest& m) {
  const std::string tmp = dir + "/" + kMarker + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << BackupManifestJson(m);
    if (!out.flush()) return Status::Internal("cannot write '" + tmp + "'");
  }
  std::error_code ec;
  fs::rename(tmp, dir + "/" + kMarker, ec);
  return ec ? Status::Internal("cannot write the marker of '" + dir + "': " + ec.message()) : Status::Ok();
}

}  // namespace

Follower::~Follower() = default;

Result<std::unique_ptr<Follower>> Follower::Open(Options opts) {
  if (opts.backup_dir.empty()) return Status::InvalidArgument("a follower needs a backup directory to follow");
  auto f = std::unique_ptr<Follower>(new Follower());
  if (!opts.store.engine) opts.store.engine = storage::Engine::Create();
  f->opts_ = std::move(opts);
  const std::string replica = f->opts_.data_dir + "/replica";
  std::error_code ec;
  fs::create_directories(replica, ec);
  if (ec) return Status::Internal("creating '" + replica + "': " + ec.message());
  for (fs::directory_iterator it(replica, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string n = it->path().filename().string();
    std::error_code rec;
    if (n.size() > std::string(kRestoringSuffix).size() && n.ends_with(kRestoringSuffix)) fs::remove_all(it->path(), rec);
  }
  const auto copies = Copies(replica);
  uint64_t serve = 0;
  for (const auto& [n, complete] : copies) serve = complete && n > 0 ? n : serve;
  for (const auto& [n, complete] : copies) {
    if (n != serve) fs::remove_all(replica + "/" + std::to_string(n), ec);
  }
  f->serving_dir_ = replica + "/" + std::to_string(serve);  // 0: an empty store until the first backup
  MapStoreOptions mo = f->opts_.store;
  mo.path = f->serving_dir_;
  DELTAMAP_ASSIGN_OR_RETURN(f->store_, MapStore::Open(mo));
  if (fs::exists(f->serving_dir_ + "/" + kMarker, ec)) f->served_ = MarkerManifest(f->serving_dir_, serve);
  f->state_.serving = f->served_.id;
  f->state_.serving_term = f->served_.term;
  return f;
}

Result<bool> Follower::Poll() {
  State st = state();
  st.last_poll = NowSeconds();
  auto swapped = PollLocked(&st);
  st.error = swapped.ok() ? "" : swapped.status().message();
  std::lock_guard<std::mutex> l(mu_);
  state_ = st;
  return swapped;
}

const BackupManifest* Follower::Choose(const std::vector<BackupManifest>& backups, const BackupManifest& served,
                                       State* st) {
  if (served.id > 0 && backups.back().id < served.id && refused_ids_.insert(backups.back().id).second) {
    ++st->refused;
    st->refusal = "the newest backup in '" + opts_.backup_dir + "' is " + std::to_string(backups.back().id) +
                  ", older than the " + std::to_string(served.id) + " served: the directory went backwards";
  }
  for (auto it = backups.rbegin(); it != backups.rend() && it->id > served.id; ++it) {
    const Status s = served.id == 0 ? Status::Ok() : CheckSuccession(served, *it);
    if (s.ok()) return &*it;
    if (refused_ids_.insert(it->id).second) {
      ++st->refused;
      st->refusal = s.message();
      if (opts_.store.log) opts_.store.log("backup_refused", "", s.message());
    }
  }
  return nullptr;
}

Result<bool> Follower::PollLocked(State* st) {
  st->damaged.clear();
  DELTAMAP_ASSIGN_OR_RETURN(std::vector<BackupManifest> backups, ListBackups(opts_.backup_dir, &st->damaged));
  st->current = false;
  if (backups.empty()) {
    // A directory that lost every manifest while this node serves one is
    // unmounted or wiped: nothing to take, and no ground to campaign on.
    st->current = serving_manifest().id == 0;
    if (!st->current) st->refusal = "'" + opts_.backup_dir + "' holds no backup, yet this node serves one: is it mounted?";
    return false;
  }
  st->newest = backups.back().id;
  const BackupManifest served = serving_manifest();
  const BackupManifest* pick = Choose(backups, served, st);
  if (!pick) {
    st->current = true;
    return false;
  }
  const BackupManifest newest = *pick;
  const auto t0 = std::chrono::steady_clock::now();
  DELTAMAP_RETURN_IF_ERROR(TakeMapByMap(newest, st));
  {
    std::lock_guard<std::mutex> l(mu_);
    served_ = newest;
  }
  st->serving = newest.id;
  st->serving_term = newest.term;
  st->current = Choose(backups, newest, st) == nullptr;
  st->last_restore_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return true;
}

Status Follower::TakeMapByMap(const BackupManifest& next, State* st) {
  std::set<std::string> named;
  for (const auto& m : next.maps) {
    named.insert(m.name);
    auto have = store_->GetStatus(m.name);
    auto id = store_->MapId(m.name);
    if (have.ok() && id.ok() && *id == m.id && have->generation == m.generation && have->state != MapState::kFailed)
      continue;  // the copy served is this one
    const std::string incoming = serving_dir_ + "/maps/" + std::to_string(m.id) + ".incoming";
    std::error_code ec;
    fs::remove_all(incoming, ec);  // an earlier attempt that did not finish
    DELTAMAP_RETURN_IF_ERROR(RestoreMapBackup(opts_.backup_dir, m, incoming));
    DELTAMAP_RETURN_IF_ERROR(store_->InstallMap(m.name, m.id, incoming));
    ++st->maps_restored;
  }
  // Maps served that the backup lacks: deleted on purpose (CheckSuccession
  // let it through), or written here and never published (a writer that
  // stepped down).
  for (const auto& s : store_->List()) {
    if (!named.count(s.name)) DELTAMAP_RETURN_IF_ERROR(store_->DeleteMap(s.name));
  }
  DELTAMAP_RETURN_IF_ERROR(store_->RecordDeletions(next.deleted));
  return WriteMarker(serving_dir_, next);
}

BackupManifest Follower::serving_manifest() const {
  std::lock_guard<std::mutex> l(mu_);
  return served_;
}

void Follower::Published(const BackupManifest& m) {
  if (Status s = WriteMarker(serving_dir_, m); !s.ok() && opts_.store.log)
    opts_.store.log("replica_marker_failed", "", s.message());
  std::lock_guard<std::mutex> l(mu_);
  served_ = m;
  state_.serving = m.id;
  state_.serving_term = m.term;
  state_.newest = std::max(state_.newest, m.id);
}

Follower::State Follower::state() const {
  std::lock_guard<std::mutex> l(mu_);
  return state_;
}

}  // namespace deltamap::api
