// The only translation unit that includes prometheus-cpp.
#include "deltamap/server/metrics.h"

#include <prometheus/counter.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>
#include <prometheus/text_serializer.h>

#include <algorithm>
#include <map>
#include <mutex>
#include <set>
#include <tuple>

#include "deltamap/server/process_stats.h"

namespace deltamap::server {

namespace {

using prometheus::Counter;
using prometheus::Family;
using prometheus::Gauge;
using prometheus::Histogram;
using Buckets = Histogram::BucketBoundaries;

// A request's latency: probes in a millisecond up to whole-traverse matches
// and uploads of minutes.
const Buckets kRequestBuckets{0.001, 0.0025, 0.005, 0.01, 0.02, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 10, 30, 120, 600};
// One session batch (a few frames): sub-millisecond to a slow global search.
const Buckets kBatchBuckets{0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.02, 0.05, 0.1, 0.25, 1};
// A whole query traverse: Nordland's 3,576 frames take 0.4 s, a long drive minutes.
const Buckets kMatchBuckets{0.01, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60, 120, 300, 600};
// A commit: seconds for a small map, 83 s per 1M frames, 15+ min for 10M.
const Buckets kBuildBuckets{0.1, 0.5, 1, 5, 10, 30, 60, 120, 300, 600, 1200, 1800, 3600};

const char* const kMethods[] = {"GET", "PUT", "POST", "DELETE", "HEAD"};
const char* const kOutcomes[] = {"matched", "low_confidence", "no_match", "warming_up", "stationary"};
const char* const kStates[] = {"empty", "ingesting", "building", "ready", "failed"};

std::string MethodLabel(const std::string& m) {
  for (const char* k : kMethods) {
    if (m == k) return m;
  }
  return "OTHER";
}

}  // namespace

const std::vector<int>& Metrics::KnownStatuses() {
  static const std::vector<int> k = {200, 201, 202, 400, 401, 403, 404, 405, 409,
                                     410, 413, 415, 422, 429, 500, 503, 507};
  return k;
}

struct Metrics::Impl {
  std::shared_ptr<prometheus::Registry> reg = std::make_shared<prometheus::Registry>();
  Family<Counter>& requests = prometheus::BuildCounter()
                                  .Name("deltamap_http_requests_total")
                                  .Help("HTTP requests by method, route template and status code")
                                  .Register(*reg);
  Family<Histogram>& latency = prometheus::BuildHistogram()
                                   .Name("deltamap_http_request_duration_seconds")
                                   .Help("HTTP request latency (read to written) by route template")
                                   .Register(*reg);
  Family<Counter>& frames = prometheus::BuildCounter()
                                .Name("deltamap_frames_total")
                                .Help(
                                    "Query frames answered, by kind (session, match) and outcome; revisions not "
                                    "counted again")
                                .Register(*reg);
  Histogram& batch_seconds = prometheus::BuildHistogram()
                                 .Name("deltamap_session_batch_duration_seconds")
                                 .Help("Matching time of one session batch (projection, deltas, search, sequence)")
                                 .Register(*reg)
                                 .Add({}, kBatchBuckets);
  Histogram& match_seconds = prometheus::BuildHistogram()
                                 .Name("deltamap_match_duration_seconds")
                                 .Help("Matching time of one batch match (a whole query traverse)")
                                 .Register(*reg)
                                 .Add({}, kMatchBuckets);
  Histogram& build_seconds = prometheus::BuildHistogram()
                                 .Name("deltamap_build_duration_seconds")
                                 .Help("Time of one successful commit (descriptors, PCA, index, write)")
                                 .Register(*reg)
                                 .Add({}, kBuildBuckets);
  Gauge& sessions =
      prometheus::BuildGauge().Name("deltamap_sessions_active").Help("Open vehicle sessions").Register(*reg).Add({});
  Counter& evictions = prometheus::BuildCounter()
                           .Name("deltamap_session_evictions_total")
                           .Help("Sessions expired for idleness since start")
                           .Register(*reg)
                           .Add({});
  Gauge& storage_errors = prometheus::BuildGauge()
                              .Name("deltamap_storage_errors")
                              .Help("Databases (maps, catalog) whose writes a storage error stopped (disk full)")
                              .Register(*reg)
                              .Add({});
  Family<Gauge>& data_dir = prometheus::BuildGauge()
                                .Name("deltamap_data_dir_bytes")
                                .Help("The data directory's file system: free (to unprivileged users), total, the reserve kept free for "
                                      "deletions (writes below it get 507), the ballast file held and RocksDB's table files")
                                .Register(*reg);
  Family<Gauge>& follower = prometheus::BuildGauge()
                                .Name("deltamap_follower_backup")
                                .Help("A follower's backups: the one it serves and the newest it saw (0 on a writer)")
                                .Register(*reg);
  Gauge& follower_serving = follower.Add({{"kind", "serving"}});
  Gauge& follower_newest = follower.Add({{"kind", "newest"}});
  Gauge& follower_error = prometheus::BuildGauge()
                              .Name("deltamap_follower_poll_failing")
                              .Help("1 while a follower's last look for a newer backup failed, else 0")
                              .Register(*reg)
                              .Add({});
  Gauge& follower_refused = prometheus::BuildGauge()
                                .Name("deltamap_follower_refused_manifests")
                                .Help("Backup manifests a follower refused since start (an older term or id, maps lost "
                                      "without a recorded delete); GET /v1/admin/backups says why")
                                .Register(*reg)
                                .Add({});
  Gauge& follower_damaged = prometheus::BuildGauge()
                                .Name("deltamap_follower_damaged_manifests")
                                .Help("Manifests of the backup directory that cannot be read, skipped")
                                .Register(*reg)
                                .Add({});
  Family<Gauge>& backups = prometheus::BuildGauge()
                               .Name("deltamap_backup")
                               .Help("A writer's backups: last_success (seconds since the epoch, 0 none), failing_seconds "
                                     "(0 when the last worked), failures since start, the last manifest's id and term")
                               .Register(*reg);
  Gauge& backup_last = backups.Add({{"kind", "last_success"}});
  Gauge& backup_failing = backups.Add({{"kind", "failing_seconds"}});
  Gauge& backup_failures = backups.Add({{"kind", "failures"}});
  Gauge& backup_id = backups.Add({{"kind", "manifest_id"}});
  Gauge& backup_term = backups.Add({{"kind", "term"}});
  Family<Gauge>& group_role = prometheus::BuildGauge()
                                  .Name("deltamap_group_role")
                                  .Help("1 for this replica group member's role (writer, follower, candidate), else 0")
                                  .Register(*reg);
  Family<Gauge>& group_term = prometheus::BuildGauge()
                                  .Name("deltamap_group_term")
                                  .Help("The term of the replica group's writer as this member knows it")
                                  .Register(*reg);
  // Made at the first SetGroup (a member's group is fixed): none outside a group.
  Gauge* role_writer = nullptr;
  Gauge* role_follower = nullptr;
  Gauge* role_candidate = nullptr;
  Gauge* term = nullptr;
  Gauge& data_free = data_dir.Add({{"kind", "free"}});
  Gauge& data_total = data_dir.Add({{"kind", "total"}});
  Gauge& data_floor = data_dir.Add({{"kind", "reserve"}});
  Gauge& data_ballast = data_dir.Add({{"kind", "ballast"}});
  Gauge& data_tables = data_dir.Add({{"kind", "tables"}});
  Gauge& writable = prometheus::BuildGauge()
                        .Name("deltamap_writes_admitted")
                        .Help("Whether writes are admitted: the data directory has room above its reserve (1), or is "
                              "full (0; reads, sessions and deletions go on)")
                        .Register(*reg)
                        .Add({});
  Family<Gauge>& points =
      prometheus::BuildGauge().Name("deltamap_index_points").Help("Vectors in each map's index").Register(*reg);
  Family<Gauge>& progress = prometheus::BuildGauge()
                                .Name("deltamap_map_build_progress")
                                .Help("Progress (0-1) of each map's running build; 1 when none runs")
                                .Register(*reg);
  Family<Gauge>& queued = prometheus::BuildGauge()
                              .Name("deltamap_map_builds_queued")
                              .Help("Builds of each map waiting for the build pool")
                              .Register(*reg);
  Family<Gauge>& by_state = prometheus::BuildGauge().Name("deltamap_maps").Help("Maps by state").Register(*reg);
  Family<Gauge>& info = prometheus::BuildGauge()
                            .Name("deltamap_build_info")
                            .Help("Constant 1, labelled with the server's version and API version")
                            .Register(*reg);
  Family<Counter>& cpu = prometheus::BuildCounter()
                             .Name("process_cpu_seconds_total")
                             .Help("User and system CPU time spent")
                             .Register(*reg);
  Family<Gauge>& process =
      prometheus::BuildGauge().Name("process_resident_memory_bytes").Help("Resident memory size").Register(*reg);
  Family<Gauge>& vmem =
      prometheus::BuildGauge().Name("process_virtual_memory_bytes").Help("Virtual memory size").Register(*reg);
  Family<Gauge>& fds = prometheus::BuildGauge().Name("process_open_fds").Help("Open file descriptors").Register(*reg);
  Family<Gauge>& max_fds =
      prometheus::BuildGauge().Name("process_max_fds").Help("Limit of open file descriptors").Register(*reg);
  Family<Gauge>& start = prometheus::BuildGauge()
                             .Name("process_start_time_seconds")
                             .Help("Start time, since the Unix epoch")
                             .Register(*reg);
  Counter& cpu_total = cpu.Add({});
  Gauge& rss = process.Add({});
  Gauge& vsize = vmem.Add({});
  Gauge& open_fds = fds.Add({});
  Gauge& fd_limit = max_fds.Add({});
  Gauge& started = start.Add({});

  std::mutex mu;  // guards the caches below and the process counters
  std::map<std::tuple<std::string, std::string, int>, Counter*> req_by;
  std::map<std::string, Histogram*> lat_by;
  std::map<std::pair<int, std::string>, Counter*> frames_by;
  std::map<std::string, Gauge*> state_gauges;
  std::set<std::string> maps_seen;
  double evictions_seen = 0;

  Counter& RequestCounter(const std::string& method, const std::string& route, int status) {
    Counter*& c = req_by[{method, route, status}];
    if (!c) c = &requests.Add({{"method", method}, {"route", route}, {"code", std::to_string(status)}});
    return *c;
  }
  Histogram& Latency(const std::string& route) {
    Histogram*& h = lat_by[route];
    if (!h) h = &latency.Add({{"route", route}}, kRequestBuckets);
    return *h;
  }
  Counter& Frames(api::MatchKind kind, const char* outcome) {
    Counter*& c = frames_by[{static_cast<int>(kind), outcome}];
    if (!c) {
      c = &frames.Add({{"kind", kind == api::MatchKind::kSessionBatch ? "session" : "match"}, {"outcome", outcome}});
    }
    return *c;
  }
};

Metrics::Metrics(const std::string& version) : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  for (const auto& [method, route] : api::RestApi::Routes()) {
    m.Latency(route);
    for (int status : KnownStatuses()) m.RequestCounter(method, route, status);
  }
  for (int status : {200, 401}) m.RequestCounter("GET", "/metrics", status);
  m.Latency("/metrics");
  for (int status : {200, 308, 404}) m.RequestCounter("GET", "/ui", status);
  m.Latency("/ui");
  for (int status : {404, 405}) m.RequestCounter("GET", "unmatched", status);
  m.Latency("unmatched");
  for (api::MatchKind k : {api::MatchKind::kSessionBatch, api::MatchKind::kBatchMatch}) {
    for (const char* o : kOutcomes) m.Frames(k, o);
  }
  for (const char* s : kStates) m.state_gauges[s] = &m.by_state.Add({{"state", s}});
  m.info.Add({{"version", version.empty() ? "unknown" : version}, {"api", "v1"}}).Set(1);
}

Metrics::~Metrics() = default;

void Metrics::ObserveRequest(const std::string& method, const std::string& route, int status, double seconds) {
  std::lock_guard<std::mutex> l(impl_->mu);
  impl_->RequestCounter(MethodLabel(method), route, status).Increment();
  impl_->Latency(route).Observe(seconds);
}

void Metrics::SetSessions(double n) { impl_->sessions.Set(n); }

void Metrics::SetEvictionsTotal(double total) {
  std::lock_guard<std::mutex> l(impl_->mu);
  if (total > impl_->evictions_seen) impl_->evictions.Increment(total - impl_->evictions_seen);
  impl_->evictions_seen = std::max(impl_->evictions_seen, total);
}

void Metrics::SetStorageErrors(double n) { impl_->storage_errors.Set(n); }

void Metrics::SetMaps(const std::vector<api::MapStatus>& maps) {
  Impl& m = *impl_;
  std::lock_guard<std::mutex> l(m.mu);
  std::map<std::string, double> count;
  std::set<std::string> now;
  for (const api::MapStatus& s : maps) {
    const prometheus::Labels labels{{"map", s.name}};
    m.points.Add(labels).Set(static_cast<double>(s.frames));
    m.progress.Add(labels).Set(s.state == api::MapState::kBuilding ? s.progress : 1.0);
    m.queued.Add(labels).Set(static_cast<double>(s.builds_queued));
    count[api::MapStateName(s.state)] += 1;
    now.insert(s.name);
  }
  for (const std::string& gone : m.maps_seen) {
    if (now.count(gone)) continue;
    const prometheus::Labels labels{{"map", gone}};
    m.points.Remove(&m.points.Add(labels));
    m.progress.Remove(&m.progress.Add(labels));
    m.queued.Remove(&m.queued.Add(labels));
  }
  m.maps_seen = std::move(now);
  for (auto& [state, g] : m.state_gauges) g->Set(count[state]);
}

void Metrics::SetDataDirSpace(double free_bytes, double total_bytes) {
  impl_->data_free.Set(free_bytes);
  impl_->data_total.Set(total_bytes);
}

void Metrics::SetDiskReserve(double floor_bytes, double ballast_bytes, double table_bytes, bool writable) {
  impl_->data_tables.Set(table_bytes);
  impl_->data_floor.Set(floor_bytes);
  impl_->data_ballast.Set(ballast_bytes);
  impl_->writable.Set(writable ? 1 : 0);
}

void Metrics::SetFollower(double serving, double newest, bool failing, double refused, double damaged) {
  impl_->follower_serving.Set(serving);
  impl_->follower_newest.Set(newest);
  impl_->follower_error.Set(failing ? 1 : 0);
  impl_->follower_refused.Set(refused);
  impl_->follower_damaged.Set(damaged);
}

void Metrics::SetBackups(double last_success, double failing_s, double failures, double manifest_id, double term) {
  impl_->backup_last.Set(last_success);
  impl_->backup_failing.Set(failing_s);
  impl_->backup_failures.Set(failures);
  impl_->backup_id.Set(manifest_id);
  impl_->backup_term.Set(term);
}

void Metrics::SetGroup(const std::string& group, const std::string& role, double term) {
  Impl& m = *impl_;
  if (!m.term) {
    m.role_writer = &m.group_role.Add({{"group", group}, {"role", "writer"}});
    m.role_follower = &m.group_role.Add({{"group", group}, {"role", "follower"}});
    m.role_candidate = &m.group_role.Add({{"group", group}, {"role", "candidate"}});
    m.term = &m.group_term.Add({{"group", group}});
  }
  m.role_writer->Set(role == "writer" ? 1 : 0);
  m.role_follower->Set(role == "follower" ? 1 : 0);
  m.role_candidate->Set(role == "candidate" ? 1 : 0);
  m.term->Set(term);
}

void Metrics::OnFrames(api::MatchKind kind, const api::FrameOutcomes& f, double seconds) {
  Impl& m = *impl_;
  {
    std::lock_guard<std::mutex> l(m.mu);
    const std::pair<const char*, size_t> by[] = {{"matched", f.matched},
                                                 {"low_confidence", f.low_confidence},
                                                 {"no_match", f.no_match},
                                                 {"warming_up", f.warming_up},
                                                 {"stationary", f.stationary}};
    for (const auto& [outcome, n] : by) {
      if (n) m.Frames(kind, outcome).Increment(static_cast<double>(n));
    }
  }
  (kind == api::MatchKind::kSessionBatch ? m.batch_seconds : m.match_seconds).Observe(seconds);
}

void Metrics::OnBuildSeconds(double seconds) { impl_->build_seconds.Observe(seconds); }

std::string Metrics::Serialize() const {
  Impl& m = *impl_;
  const ProcessStats p = ReadProcessStats();
  {
    std::lock_guard<std::mutex> l(m.mu);
    if (p.cpu_seconds > m.cpu_total.Value()) m.cpu_total.Increment(p.cpu_seconds - m.cpu_total.Value());
  }
  m.rss.Set(p.resident_bytes);
  m.vsize.Set(p.virtual_bytes);
  m.open_fds.Set(p.open_fds);
  m.fd_limit.Set(p.max_fds);
  m.started.Set(p.start_time_seconds);
  return prometheus::TextSerializer().Serialize(m.reg->Collect());
}

}  // namespace deltamap::server
