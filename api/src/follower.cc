// Follower: local copies under <data_dir>/replica, restore, open and swap.
#include "deltamap/api/follower.h"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <vector>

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
  f->state_.serving = serve;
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

Result<bool> Follower::PollLocked(State* st) {
  DELTAMAP_ASSIGN_OR_RETURN(std::vector<BackupManifest> backups, ListBackups(opts_.backup_dir));
  if (backups.empty()) return false;
  const BackupManifest& newest = backups.back();
  st->newest = newest.id;
  if (newest.id == st->serving) return false;
  const auto t0 = std::chrono::steady_clock::now();
  const std::string target = opts_.data_dir + "/replica/" + std::to_string(newest.id);
  std::error_code ec;
  fs::remove_all(target, ec);  // an earlier attempt that did not finish
  if (Status s = RestoreBackup(opts_.backup_dir, newest, target); !s.ok()) {
    fs::remove_all(target, ec);
    return s;
  }
  std::ofstream(target + "/" + kMarker) << newest.id << "\n";
  MapStoreOptions mo = opts_.store;
  mo.path = target;
  auto fresh = MapStore::Open(mo);
  if (!fresh.ok()) {
    fs::remove_all(target, ec);
    return fresh.status();
  }
  const Status closed = store_->Replace(std::move(fresh).value());
  fs::remove_all(serving_dir_, ec);  // closed now; sessions on it hold snapshots, not files
  serving_dir_ = target;
  st->serving = newest.id;
  st->last_restore_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!closed.ok() && opts_.store.log) opts_.store.log("replica_close_failed", "", closed.message());
  return true;
}

Follower::State Follower::state() const {
  std::lock_guard<std::mutex> l(mu_);
  return state_;
}

}  // namespace deltamap::api
