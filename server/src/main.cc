// deltamapd: the deltamap service. Flags override environment variables
// (DELTAMAP_<FLAG>, e.g. DELTAMAP_DATA_DIR), which override defaults.
#include <malloc.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "deltamap/api/backups.h"
#include "deltamap/api/follower.h"
#include "deltamap/api/map_store.h"
#include "deltamap/api/rest.h"
#include "deltamap/api/session.h"
#include "deltamap/server/http_server.h"
#include "deltamap/server/metrics.h"
#include "deltamap/server/version.h"
#include "backup_health.h"
#include "build_resume.h"
#include "group_member.h"

namespace {

struct Flag {
  const char* name;
  const char* def;
  const char* help;
  bool secret;
};

const Flag kFlags[] = {
    {"data-dir", "data", "map store directory (embedded RocksDB)", false},
    {"listen", "127.0.0.1:8080", "HOST:PORT to serve on (port 0 = any)", false},
    {"io-threads", "1", "Beast I/O threads", false},
    {"workers", "2", "worker threads for sessions, map reads and writes", false},
    {"work-threads", "1", "threads for batch matches and distance matrices (apart from --workers)", false},
    {"work-queue", "16", "batch matches and distance matrices waiting at most (429 with Retry-After beyond)", false},
    {"work-memory", "1073741824",
     "estimated peak bytes of the batch matches and distance matrices admitted at once (429 beyond; 413 above it alone)",
     false},
    {"work-deadline", "120", "seconds a batch match or distance matrix may run (503 beyond)", false},
    {"admin-key", "", "bearer key for map writes and deletes (with only a vehicle key set, admin routes are closed)",
     true},
    {"vehicle-key", "", "bearer key for sessions and matching (empty = vehicle routes open)", true},
    {"admin-key-file", "", "read the admin key from this file instead (keeps it out of ps)", false},
    {"vehicle-key-file", "", "read the vehicle key from this file instead", false},
    {"metrics-key", "", "bearer key /metrics requires (empty = /metrics open)", true},
    {"metrics-key-file", "", "read the metrics key from this file instead", false},
    {"session-ttl", "300", "seconds before an idle session expires", false},
    {"max-sessions", "1024", "open sessions at most (429 with Retry-After beyond)", false},
    {"max-batch-frames", "1000", "frames per session batch at most", false},
    {"session-memory", "8589934592", "bytes the open sessions may hold, by their estimates (429 beyond; 0 = no budget)",
     false},
    {"session-memory-per-key", "6442450944",
     "bytes the sessions one key opened may hold (409 beyond: close some first; 0 = no budget)", false},
    {"max-body-bytes", "268435456", "upload body limit (traverses, chunks, match)", false},
    {"shutdown-grace", "25", "seconds to drain requests on SIGTERM", false},
    {"disk-reserve", "268435456",
     "bytes kept free on --data-dir's file system: writes that would leave less get 507 (deletions go on); half of "
     "it is held in a ballast file for deletions on a disk that fills anyway (0 = no checks)",
     false},
    {"max-staging-bytes", "0", "bytes of uploads in progress over all maps at most (507 beyond; 0 = no quota)", false},
    {"max-connections", "4096", "open connections at most (503 beyond; keep the fd limit above it)", false},
    {"request-timeout", "600", "seconds a request's body may take to arrive after its header (408 beyond)", false},
    {"max-preauth-bytes", "1048576",
     "bytes of unfinished request headers one client address may hold over its connections (429 beyond; 0 = no cap)",
     false},
    {"node-id", "", "this node's name in session ids {map}~{node}~{random} (default: the host name)", false},
    {"backup-dir", "", "directory POST /v1/admin/backups writes backups into (empty = backups off)", false},
    {"backup-keep", "4", "newest backups kept in --backup-dir (at least 2)", false},
    {"backup-every", "0",
     "seconds between automatic backups into --backup-dir when a map changed (0 = on request only)", false},
    {"follow", "", "follow the backups in this directory: serve the newest, read-only (empty = a writer)", false},
    {"group", "", "join replica group G: members elect their writer through --etcd and share --backup-dir", false},
    {"etcd", "", "etcd endpoints of the replica group, http://HOST:PORT[,http://HOST:PORT...]", false},
    {"lease-ttl", "5", "seconds a group writer's etcd lease lasts unrenewed (failover takes about this long)", false},
    {"advertise", "", "HOST:PORT other members and proxies reach this node at (default: --listen's)", false},
    {"backup-transfer", "shared",
     "how a group's backups reach its followers: shared (--backup-dir is one directory every member mounts) or http "
     "(each member's --backup-dir is its own; followers copy the writer's files over HTTP with the admin key)",
     false},
    {"follow-interval", "5", "seconds between looks for a newer backup when following", false},
    {"backup-degraded-after", "600",
     "seconds of failing backups after which /readyz says degraded (it stays 200; the alert fires)", false},
};

[[noreturn]] void Die(const std::string& msg) {
  std::fprintf(stderr, "deltamapd: %s\n", msg.c_str());
  std::exit(2);
}

std::string EnvName(const std::string& flag) {
  std::string e = "DELTAMAP_";
  for (char c : flag) e.push_back(c == '-' ? '_' : static_cast<char>(std::toupper(static_cast<unsigned char>(c))));
  return e;
}

void Log(const std::string& level, const std::string& msg, nlohmann::json extra = nlohmann::json::object()) {
  extra["ts"] = std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  extra["level"] = level;
  extra["msg"] = msg;
  std::fprintf(stdout, "%s\n", extra.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace).c_str());
  std::fflush(stdout);
}

using Config = std::map<std::string, std::string>;

// --NAME-file: the key is the file's content without trailing white space.
void ReadKeyFile(Config* cfg, const std::string& name) {
  const std::string path = (*cfg)[name + "-file"];
  if (path.empty()) return;
  if (!(*cfg)[name].empty()) Die("--" + name + " and --" + name + "-file are both set; use one");
  std::ifstream in(path, std::ios::binary);
  if (!in) Die("cannot read --" + name + "-file '" + path + "'");
  std::string key((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  while (!key.empty() && std::isspace(static_cast<unsigned char>(key.back()))) key.pop_back();
  if (key.empty()) Die("--" + name + "-file '" + path + "' is empty");
  (*cfg)[name] = key;
}

// Defaults, then DELTAMAP_* variables, then flags. Exits on --help,
// --version and any bad flag.
Config ParseConfig(int argc, char** argv) {
  Config cfg;
  for (const auto& f : kFlags) {
    const char* env = std::getenv(EnvName(f.name).c_str());
    cfg[f.name] = env ? env : f.def;
  }
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::printf("usage: deltamapd [--flag VALUE ...]\n\n");
      for (const auto& f : kFlags)
        std::printf("  --%-18s %s (env %s, default '%s')\n", f.name, f.help, EnvName(f.name).c_str(), f.def);
      std::exit(0);
    }
    if (a == "--version") {
      std::printf("deltamapd %s\n", deltamap::server::Version());
      std::exit(0);
    }
    if (a.rfind("--", 0) != 0) Die("unexpected argument '" + a + "'");
    std::string key = a.substr(2), val;
    const size_t eq = key.find('=');
    if (eq != std::string::npos) {
      val = key.substr(eq + 1);
      key = key.substr(0, eq);
    } else {
      if (i + 1 >= argc) Die("--" + key + " needs a value");
      val = argv[++i];
    }
    if (!cfg.count(key)) Die("unknown flag --" + key + " (see --help)");
    cfg[key] = val;
  }
  for (const char* k : {"admin-key", "vehicle-key", "metrics-key"}) ReadKeyFile(&cfg, k);
  return cfg;
}

// --node-id, else the host name: a name as maps have (api::CheckName), of at
// most 63 characters (a Kubernetes pod name or a host name fits; '~', which
// separates a session id's fields, cannot be in it).
std::string NodeId(const Config& cfg) {
  std::string id = cfg.at("node-id");
  if (id.empty()) {
    char host[256] = {0};
    if (gethostname(host, sizeof(host) - 1) == 0) id = host;
    if (id.empty()) id = "local";
  }
  if (id.size() > 63 || !deltamap::api::CheckName("node", id).ok())
    Die("--node-id must be 1-63 characters of [A-Za-z0-9_.-], not '.' or '..', got '" + id + "'");
  return id;
}

double Num(const Config& cfg, const std::string& k) {
  const std::string& s = cfg.at(k);
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (!end || *end || s.empty() || v < 0) Die("--" + k + " must be a non-negative number, got '" + s + "'");
  return v;
}

deltamap::server::ServerOptions ServerOptionsOf(const Config& cfg) {
  const std::string& listen = cfg.at("listen");
  const size_t colon = listen.rfind(':');
  if (colon == std::string::npos) Die("--listen must be HOST:PORT");
  deltamap::server::ServerOptions so;
  so.host = listen.substr(0, colon);
  so.port = static_cast<uint16_t>(std::stoi(listen.substr(colon + 1)));
  so.io_threads = static_cast<int>(Num(cfg, "io-threads"));
  so.workers = static_cast<int>(Num(cfg, "workers"));
  so.heavy_workers = static_cast<int>(Num(cfg, "work-threads"));
  so.heavy_queue = static_cast<size_t>(Num(cfg, "work-queue"));
  so.heavy_memory_bytes = static_cast<uint64_t>(Num(cfg, "work-memory"));
  so.work_deadline_s = Num(cfg, "work-deadline");
  if (so.work_deadline_s < 1) Die("--work-deadline must be at least 1 second");
  so.metrics_key = cfg.at("metrics-key");
  so.max_connections = static_cast<size_t>(Num(cfg, "max-connections"));
  so.request_timeout_s = Num(cfg, "request-timeout");
  if (so.request_timeout_s < 1) Die("--request-timeout must be at least 1 second");
  so.max_preauth_bytes_per_address = static_cast<size_t>(Num(cfg, "max-preauth-bytes"));
  return so;
}

// The effective configuration (keys redacted), and a warning when no key is set.
void LogStart(const Config& cfg) {
  nlohmann::json effective = nlohmann::json::object();
  for (const auto& f : kFlags) effective[f.name] = f.secret && !cfg.at(f.name).empty() ? "<redacted>" : cfg.at(f.name);
  Log("info", "starting deltamapd", {{"version", deltamap::server::Version()}, {"config", effective}});
  const bool admin = !cfg.at("admin-key").empty(), vehicle = !cfg.at("vehicle-key").empty();
  if (!admin && !vehicle) {
    Log("warn", "NO API KEYS CONFIGURED: every route is open to anyone who can reach " + cfg.at("listen") +
                    " (set --admin-key and --vehicle-key, or DELTAMAP_ADMIN_KEY / DELTAMAP_VEHICLE_KEY)");
  } else if (!admin) {
    Log("warn",
        "only a vehicle key is configured: admin routes (map writes and deletes) are closed until an "
        "admin key is set");
  } else if (!vehicle) {
    Log("warn", "no vehicle key is configured: vehicle routes (sessions, matching) are open");
  }
}

deltamap::api::MapStoreOptions StoreOptionsOf(const Config& cfg) {
  deltamap::api::MapStoreOptions mo;
  mo.path = cfg.at("data-dir");
  mo.max_staging_bytes = static_cast<uint64_t>(Num(cfg, "max-staging-bytes"));
  mo.disk_reserve_bytes = static_cast<uint64_t>(Num(cfg, "disk-reserve"));
  mo.log = [](const std::string& ev, const std::string& map, const std::string& detail) {
    Log("warn", ev, {{"map", map}, {"detail", detail}});
  };
  return mo;
}

// What the server serves: its own store (a writer), or a follower's.
struct Serving {
  std::unique_ptr<deltamap::api::MapStore> own;
  std::unique_ptr<deltamap::api::Follower> follower;
  deltamap::api::MapStore& store() { return follower ? follower->store() : *own; }
};

Serving OpenStore(const Config& cfg) {
  Serving s;
  if (!cfg.at("group").empty()) {
    if (!cfg.at("follow").empty()) Die("--group and --follow are both set: a group member follows by itself");
    if (cfg.at("backup-dir").empty() || cfg.at("etcd").empty()) Die("--group needs --etcd and a shared --backup-dir");
    deltamap::api::Follower::Options fo{cfg.at("backup-dir"), cfg.at("data-dir"), StoreOptionsOf(cfg)};
    auto f = deltamap::api::Follower::Open(std::move(fo));
    if (!f.ok()) Die(f.status().ToString());
    s.follower = std::move(f).value();
    return s;
  }
  if (!cfg.at("follow").empty()) {
    if (!cfg.at("backup-dir").empty()) Die("--follow and --backup-dir are both set: a follower makes no backups");
    deltamap::api::Follower::Options fo{cfg.at("follow"), cfg.at("data-dir"), StoreOptionsOf(cfg)};
    auto f = deltamap::api::Follower::Open(std::move(fo));
    if (!f.ok()) Die(f.status().ToString());
    s.follower = std::move(f).value();
    return s;
  }
  auto store = deltamap::api::MapStore::Open(StoreOptionsOf(cfg));
  if (!store.ok()) Die(store.status().ToString());
  s.own = std::move(store).value();
  return s;
}

// Sleeps `seconds`, or less when *stop turns true (looked at every 50 ms):
// the background loops' pace, without holding up the shutdown.
void SleepUnless(const std::atomic<bool>& stop, double seconds) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (!stop && std::chrono::steady_clock::now() < until) std::this_thread::sleep_for(std::chrono::milliseconds(50));
}

// A follower looks for a newer backup every --follow-interval seconds until
// *stop, logging each swap and each new error once.
void Follow(const std::atomic<bool>& stop, deltamap::api::Follower& f, double interval_s) {
  std::string last_error;
  while (!stop) {
    auto swapped = f.Poll();
    const auto st = f.state();
    if (swapped.ok() && *swapped) {
      Log("info", "serving backup", {{"backup", st.serving}, {"restore_s", st.last_restore_s}});
    }
    if (!st.error.empty() && st.error != last_error) Log("error", "following backups failed", {{"detail", st.error}});
    last_error = st.error;
    SleepUnless(stop, interval_s);
  }
}

deltamap::api::RestOptions RestOptionsOf(const Config& cfg, deltamap::api::ApiObserver* observer) {
  deltamap::api::RestOptions ro;
  ro.admin_key = cfg.at("admin-key");
  ro.vehicle_key = cfg.at("vehicle-key");
  ro.max_body_bytes = static_cast<size_t>(Num(cfg, "max-body-bytes"));
  ro.version = deltamap::server::Version();
  ro.backup_dir = cfg.at("backup-dir");
  ro.backup_keep = static_cast<uint32_t>(Num(cfg, "backup-keep"));
  if (ro.backup_keep < 2)
    Die("--backup-keep must be at least 2 (the newest stays restorable while the next is written)");
  ro.observer = observer;
  ro.log_error = [](const std::string& what, const std::string& detail) { Log("error", what, {{"detail", detail}}); };
  return ro;
}

// Expires idle sessions and refreshes the gauges once a second until *stop.
void Housekeeping(const std::atomic<bool>& stop, deltamap::api::SessionManager& sessions,
                  deltamap::api::MapStore& store, const std::string& data_dir,
                  deltamap::server::Metrics& metrics) {
  bool metrics_reported_errors = false;  // log a storage error once, when it starts
  bool was_writable = true;              // log a full disk once, when it starts
  for (int tick = 0; !stop; ++tick) {
    // Freed memory back to the kernel once a minute: sessions, uploads and
    // builds churn through glibc's per-thread arenas, which otherwise keep
    // their high-water mark (the soak benchmark measures this).
    if (tick % 60 == 59) malloc_trim(0);
    sessions.Expire();
    metrics.SetSessions(static_cast<double>(sessions.size()));
    metrics.SetEvictionsTotal(static_cast<double>(sessions.evictions()));
    metrics.SetMaps(store.List());
    struct statvfs fs {};
    if (statvfs(data_dir.c_str(), &fs) == 0) {
      metrics.SetDataDirSpace(static_cast<double>(fs.f_bavail) * static_cast<double>(fs.f_frsize),
                              static_cast<double>(fs.f_blocks) * static_cast<double>(fs.f_frsize));
    }
    store.RefreshDiskSpace();
    const auto disk = store.disk_state();
    metrics.SetDiskReserve(static_cast<double>(disk.floor_bytes), static_cast<double>(disk.ballast_bytes),
                           static_cast<double>(store.table_bytes()), disk.writable);
    if (!disk.writable && was_writable) {
      Log("error", "disk full: writes refused until space returns",
          {{"free_bytes", disk.free_bytes}, {"reserve_bytes", disk.floor_bytes}});
    } else if (disk.writable && !was_writable) {
      Log("info", "disk space is back: writes admitted", {{"free_bytes", disk.free_bytes}});
    }
    was_writable = disk.writable;
    const size_t errors = store.storage_errors();
    if (errors && !metrics_reported_errors) Log("error", "storage error: writes stopped", {{"databases", errors}});
    metrics_reported_errors = errors > 0;
    metrics.SetStorageErrors(static_cast<double>(errors));
    SleepUnless(stop, 1.0);
  }
}

// The backup and replication gauges, once a second until *stop: a writer's
// backups, a follower's (or group member's) copy, a group member's role.
void ReplicationGauges(const std::atomic<bool>& stop, const deltamap::server::BackupHealth& health,
                       const deltamap::api::Follower* follower, const deltamap::server::GroupMember* member,
                       deltamap::server::Metrics& metrics) {
  while (!stop) {
    const auto b = health.state();
    const double now = std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
    metrics.SetBackups(static_cast<double>(b.last_success), b.failing_since ? now - b.failing_since : 0,
                       static_cast<double>(b.failures), static_cast<double>(b.manifest_id),
                       static_cast<double>(b.manifest_term));
    if (follower) {
      const auto f = follower->state();
      metrics.SetFollower(static_cast<double>(f.serving), static_cast<double>(f.newest), !f.error.empty(),
                          static_cast<double>(f.refused), static_cast<double>(f.damaged.size()));
    }
    if (member) {
      const auto g = member->status();
      metrics.SetGroup(g.group, g.role, static_cast<double>(g.term));
    }
    SleepUnless(stop, 1.0);
  }
}

// A writer with --backup-every backs up once every interval in which a map
// changed (a commit, a deletion, a build's start or end), until *stop. A map
// being built is backed up as the generation it serves (CreateBackup reuses
// its last copy), so a build holds up no other map's backup.
void AutoBackup(const std::atomic<bool>& stop, deltamap::api::MapStore& store,
                const deltamap::api::BackupOptions& opts, double interval_s, deltamap::server::BackupHealth& health) {
  std::string last =
      deltamap::api::BackupSignature(store);  // what the store held at start is backed up at the first change
  bool first = true;
  while (!stop) {
    SleepUnless(stop, interval_s);
    if (stop) break;
    const std::string sig = deltamap::api::BackupSignature(store);
    if (sig == last && !first) continue;
    std::string retention_error;
    auto m = deltamap::api::CreateBackup(store, opts, &retention_error);
    if (!retention_error.empty()) Log("error", "backup retention failed", {{"detail", retention_error}});
    if (!m.ok()) {
      if (health.Failed(m.status().ToString()))
        Log("error", "automatic backup failed", {{"detail", m.status().ToString()}});
      continue;
    }
    health.Succeeded(m->id, m->term);
    Log("info", "backup",
        {{"backup", m->id}, {"maps", m->maps.size()}, {"seconds", m->seconds}, {"bytes_added", m->bytes_added}});
    last = sig;
    first = false;
  }
}

std::string ListenHost(const Config& cfg) {
  const std::string& listen = cfg.at("listen");
  return listen.substr(0, listen.rfind(':'));
}

std::vector<std::string> SplitCommas(const std::string& s) {
  std::vector<std::string> out;
  size_t start = 0;
  while (start <= s.size()) {
    const size_t comma = std::min(s.find(',', start), s.size());
    if (comma > start) out.push_back(s.substr(start, comma - start));
    start = comma + 1;
  }
  return out;
}

std::unique_ptr<deltamap::server::GroupMember> JoinGroup(const Config& cfg, deltamap::api::Follower& follower,
                                                         const std::string& node, uint16_t port,
                                                         deltamap::server::BackupHealth* health) {
  deltamap::server::GroupOptions go;
  go.group = cfg.at("group");
  if (!deltamap::api::CheckName("group", go.group).ok()) Die("--group must be a name of [A-Za-z0-9_.-]");
  go.node = node;
  go.address = cfg.at("advertise");
  if (go.address.empty() && port != 0) go.address = ListenHost(cfg) + ":" + std::to_string(port);
  go.backup_dir = cfg.at("backup-dir");
  const std::string& transfer = cfg.at("backup-transfer");
  if (transfer != "shared" && transfer != "http") Die("--backup-transfer must be shared or http, got '" + transfer + "'");
  go.pull = transfer == "http";
  go.admin_key = cfg.at("admin-key");
  go.etcd = SplitCommas(cfg.at("etcd"));
  go.lease_ttl_s = Num(cfg, "lease-ttl");
  go.backup_keep = static_cast<uint32_t>(Num(cfg, "backup-keep"));
  if (const double every = Num(cfg, "backup-every"); every > 0) go.backup_every_s = every;
  auto m = deltamap::server::GroupMember::Create(
      std::move(go), follower, [](const std::string& level, const std::string& msg, const std::string& detail) {
        Log(level, msg, {{"detail", detail}});
      },
      health);
  if (!m.ok()) Die(m.status().ToString());
  return std::move(m).value();
}

// FLANN's k-means search reserves a heap of one 16-byte entry per point of
// the index it searches, on every query: 80 MB for a 5M-row shard. Above
// glibc's largest dynamic mmap threshold (32 MiB) every such reserve was an
// mmap and a munmap, whose page faults and TLB shootdowns cost about a tenth
// of the server's CPU on a 10M-frame map (docs/performance.md, "Ten million
// frames"). Below 256 MiB, allocations now come from the heap; the 5 GB
// vector matrix of such a map is still mapped, and housekeeping's
// malloc_trim gives idle pages back every minute.
void TuneAllocator() {
  mallopt(M_MMAP_THRESHOLD, 256 << 20);
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
}

}  // namespace

int main(int argc, char** argv) {
  TuneAllocator();
  const Config cfg = ParseConfig(argc, argv);
  const deltamap::server::ServerOptions so = ServerOptionsOf(cfg);
  LogStart(cfg);
  // Signals are handled by this thread's sigwait; block them everywhere else.
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGINT);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);

  Serving serving = OpenStore(cfg);
  deltamap::api::MapStore* store = &serving.store();
  deltamap::api::SessionLimits lim;
  lim.idle_ttl_s = Num(cfg, "session-ttl");
  lim.max_sessions = static_cast<size_t>(Num(cfg, "max-sessions"));
  lim.max_batch_frames = static_cast<size_t>(Num(cfg, "max-batch-frames"));
  lim.memory_bytes = static_cast<uint64_t>(Num(cfg, "session-memory"));
  lim.memory_bytes_per_owner = static_cast<uint64_t>(Num(cfg, "session-memory-per-key"));
  lim.node_id = NodeId(cfg);
  lim.log = [](const std::string& ev, const std::string& map, const std::string& detail) {
    Log("warn", ev, {{"map", map}, {"detail", detail}});
  };
  deltamap::api::SessionManager sessions(*store, lim);
  deltamap::server::Metrics metrics(deltamap::server::Version());
  deltamap::api::RestOptions ro = RestOptionsOf(cfg, &metrics);
  ro.node_id = lim.node_id;
  ro.follower = serving.follower.get();
  deltamap::server::BackupHealth health;
  std::unique_ptr<deltamap::server::GroupMember> member;
  if (!cfg.at("group").empty()) member = JoinGroup(cfg, *serving.follower, lim.node_id, so.port, &health);
  ro.group = member.get();
  ro.degraded = [&health, after = Num(cfg, "backup-degraded-after")] { return health.Degraded(after); };
  deltamap::api::RestApi api(*store, sessions, ro);
  deltamap::server::HttpServer server(api, &metrics, so);
  if (auto s = server.Start(); !s.ok()) Die(s.ToString());
  if (member && member->address().empty()) member->SetAddress(ListenHost(cfg) + ":" + std::to_string(server.port()));
  std::mutex resumes_mu;
  std::vector<std::thread> resumes;  // builds a new writer resumes, joined at shutdown
  if (member) {
    member->SetResume([&](const deltamap::api::BackupManifest::Pending& p, const std::string& file) {
      std::lock_guard<std::mutex> l(resumes_mu);
      resumes.emplace_back([&api, store, p, file] {
        const auto s = deltamap::server::ResumeBuild(*store, api, p, file);
        Log(s.ok() ? "info" : "error", s.ok() ? "resumed build queued" : "resuming a build failed",
            {{"map", p.map}, {"traverse", p.traverse}, {"detail", s.ToString()}});
      });
    });
  }
  Log("info", "serving", {{"listen", so.host + ":" + std::to_string(server.port())}, {"data_dir", cfg.at("data-dir")}});

  std::atomic<bool> stop{false};
  std::thread housekeeping([&] { Housekeeping(stop, sessions, *store, cfg.at("data-dir"), metrics); });
  std::thread replication([&] { ReplicationGauges(stop, health, serving.follower.get(), member.get(), metrics); });
  std::thread follow, backups, group;
  if (member) {
    group = std::thread([&stop, &member] { member->Run(stop); });
  } else if (const double every = Num(cfg, "backup-every"); every > 0) {
    if (ro.backup_dir.empty()) Die("--backup-every needs --backup-dir");
    const deltamap::api::BackupOptions bo{ro.backup_dir, ro.backup_keep, ro.node_id};
    backups = std::thread([&stop, store, bo, every, &health] { AutoBackup(stop, *store, bo, every, health); });
  }
  if (serving.follower && !member) {
    const double interval = Num(cfg, "follow-interval");
    if (interval < 0.1) Die("--follow-interval must be at least 0.1 seconds");
    follow = std::thread([&serving, &stop, interval] { Follow(stop, *serving.follower, interval); });
  }
  int sig = 0;
  sigwait(&set, &sig);
  Log("info", "shutting down", {{"signal", sig}, {"grace_s", Num(cfg, "shutdown-grace")}});
  server.Shutdown(Num(cfg, "shutdown-grace"));
  stop = true;
  housekeeping.join();
  replication.join();
  if (follow.joinable()) follow.join();
  if (backups.joinable()) backups.join();
  if (group.joinable()) group.join();
  for (auto& t : resumes) t.join();
  if (member) member->Resign();
  store->CancelBuilds();  // each stops at its next step; its map serves its last generation
  if (api.builds_running()) Log("info", "cancelling builds", {{"builds", api.builds_running()}});
  api.WaitForBuilds();  // a build must never run under a closed store
  if (auto s = store->Close(); !s.ok()) Log("error", "closing the store failed", {{"detail", s.ToString()}});
  Log("info", "stopped");
  return 0;
}
