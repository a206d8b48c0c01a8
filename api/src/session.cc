#include "deltamap/api/session.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <random>

namespace deltamap::api {

SessionManager::SessionManager(const MapStore& store, SessionLimits limits, Clock clock)
    : store_(store), limits_(limits), clock_(std::move(clock)) {}

double SessionManager::Now() const {
  if (clock_) return clock_();
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// "{map}~{node}~" and 128 bits from the kernel's CSPRNG (getrandom /
// /dev/urandom) as 32 hex digits: a proxy routes on the first two fields,
// and ids cannot be guessed, so a session cannot be hijacked by counting.
std::string SessionManager::NewSessionId(const std::string& map) const {
  static const char* kHex = "0123456789abcdef";
  std::random_device urandom("/dev/urandom");
  std::string id = map + "~" + limits_.node_id + "~";
  for (int w = 0; w < 4; ++w) {
    const uint32_t v = urandom();
    for (int i = 7; i >= 0; --i) id.push_back(kHex[(v >> (4 * i)) & 15]);
  }
  return id;
}

void SessionManager::Charge(const Session& s, bool add) {
  if (add) {
    bytes_ += s.bytes;
    owner_bytes_[s.owner] += s.bytes;
    return;
  }
  bytes_ -= s.bytes;
  auto it = owner_bytes_.find(s.owner);
  if (it != owner_bytes_.end() && (it->second -= s.bytes) == 0) owner_bytes_.erase(it);
}

namespace {
std::string MiB(uint64_t b) { return std::to_string((b + (1 << 20) - 1) >> 20) + " MiB"; }
}  // namespace

Result<SessionInfo> SessionManager::Open(const std::string& map, const SessionOptions& opts, double* retry_after_s,
                                         const std::string& owner) {
  if (opts.seqmatch_length < 0 || opts.seqmatch_length > 1000)
    return Status::InvalidArgument("seqmatch_length must be in [0, 1000]");
  if (opts.candidates < 1 || opts.candidates > 1000) return Status::InvalidArgument("candidates must be in [1, 1000]");
  if (!(opts.max_ratio > 0) || opts.max_ratio > 1.0f) return Status::InvalidArgument("max_ratio must be in (0, 1]");
  if (opts.track_window < 1 || opts.track_window > 100000)
    return Status::InvalidArgument("track_window must be in [1, 100000]");
  if (opts.global_every < 1 || opts.global_every > 100000)
    return Status::InvalidArgument("global_every must be in [1, 100000]");
  if (opts.global_checks < 0 || opts.global_checks > 1000000)
    return Status::InvalidArgument("global_checks must be in [0, 1000000]");
  if (opts.search_checks < 0 || opts.search_checks > 1000000)
    return Status::InvalidArgument("search_checks must be in [0, 1000000]");
  if (!(opts.track_max_ratio > 0) || opts.track_max_ratio > 1.0f) {
    return Status::InvalidArgument("track_max_ratio must be in (0, 1]");
  }
  DELTAMAP_ASSIGN_OR_RETURN(MapStatus st, store_.GetStatus(map));
  auto snap = store_.Snapshot(map);
  if (!snap) {
    return Status::FailedPrecondition("map '" + map + "' is " + MapStateName(st.state) + "; sessions need a ready map");
  }
  if (opts.min_confidence > 1.0f || (opts.min_confidence < 0.0f && opts.min_confidence != -1.0f) ||
      !(opts.min_confidence == opts.min_confidence)) {
    return Status::InvalidArgument("min_confidence must be in [0, 1] (or -1 for the method's default)");
  }
  if (opts.lag < -1 || opts.lag > 20) return Status::InvalidArgument("lag must be in [0, 20] (or -1 for 3)");
  DELTAMAP_RETURN_IF_ERROR(CheckVelocities(opts.velocities));
  const uint64_t bytes = EstimateSessionBytes(*snap, opts, limits_.max_batch_frames);
  Expire();
  std::lock_guard<std::mutex> l(mu_);
  if (sessions_.size() >= limits_.max_sessions) {
    if (retry_after_s) *retry_after_s = std::max(1.0, limits_.idle_ttl_s / 10);
    return Status::ResourceExhausted("too many sessions (" + std::to_string(limits_.max_sessions) + ")");
  }
  const std::string who = owner.empty() ? "sessions" : "the " + owner + " key's sessions";
  if (limits_.memory_bytes_per_owner && owner_bytes_[owner] + bytes > limits_.memory_bytes_per_owner) {
    return Status::FailedPrecondition(
        "this session would hold about " + MiB(bytes) + ", and " + who + " hold " + MiB(owner_bytes_[owner]) +
        " of their budget of " + MiB(limits_.memory_bytes_per_owner) +
        " (--session-memory-per-key); close sessions, or ask for less (a smaller lag, seqmatch)");
  }
  if (limits_.memory_bytes && bytes_ + bytes > limits_.memory_bytes) {
    if (retry_after_s) *retry_after_s = std::max(1.0, limits_.idle_ttl_s / 10);
    return Status::ResourceExhausted("this session would hold about " + MiB(bytes) + ", and the open sessions hold " +
                                     MiB(bytes_) + " of the node's session memory budget of " +
                                     MiB(limits_.memory_bytes) + " (--session-memory); retry later");
  }
  auto s = std::make_shared<Session>();
  s->owner = owner;
  s->bytes = bytes;
  s->id = NewSessionId(map);
  s->map = map;
  s->opts = opts;
  s->generation = snap->generation;
  s->map_id = snap->id;
  s->stream = std::make_unique<FrameStream>(snap, opts);
  s->last_used = Now();
  sessions_[s->id] = s;
  Charge(*s, true);
  SessionInfo info;
  info.id = s->id;
  info.map = map;
  info.dim = static_cast<uint32_t>(s->stream->dim());
  info.generation = s->generation;
  info.expires_in_s = limits_.idle_ttl_s;
  info.options = opts;
  info.search = s->stream->search_mode();
  info.memory_bytes = bytes;
  return info;
}

Result<std::shared_ptr<SessionManager::Session>> SessionManager::Find(const std::string& id) const {
  std::lock_guard<std::mutex> l(mu_);
  auto it = sessions_.find(id);
  if (it == sessions_.end()) return Status::NotFound("session '" + id + "' does not exist (or expired)");
  SessionIdParts parts;
  if (!ParseSessionId(id, &parts) || parts.map != it->second->map) {  // never for an id this node made
    return Status::NotFound("session '" + id + "' does not name its map");
  }
  return it->second;
}

Result<std::vector<FrameAnswer>> SessionManager::Post(const std::string& id, uint64_t seq, index::MatrixView frames,
                                                      uint64_t* expected_seq) {
  DELTAMAP_ASSIGN_OR_RETURN(std::shared_ptr<Session> s, Find(id));
  std::lock_guard<std::mutex> sl(s->mu);
  s->last_used = Now();
  const auto current = store_.MapId(s->map);
  if (!current.ok() || *current != s->map_id) {
    (void)Close(id);
    return Status::Gone("map '" + s->map + "' was deleted after session '" + id +
                        "' opened; the session is closed (open a new one on the map)");
  }
  if (frames.rows() == 0) return Status::Unprocessable("batch has no frames");
  if (frames.rows() > limits_.max_batch_frames) {
    return Status::ResourceExhausted("batch of " + std::to_string(frames.rows()) + " frames exceeds the limit of " +
                                     std::to_string(limits_.max_batch_frames));
  }
  if (seq == s->last_seq && frames.rows() == s->last_rows) return s->last_results;  // a retry
  if (seq != s->next_seq) {
    if (expected_seq) *expected_seq = s->next_seq;
    return Status::FailedPrecondition("expected seq " + std::to_string(s->next_seq) + ", got " + std::to_string(seq) +
                                      (seq < s->next_seq ? " (already applied)" : " (gap)"));
  }
  if (frames.dim() != s->stream->dim()) {
    return Status::Unprocessable("dimension mismatch: map '" + s->map + "' takes " + std::to_string(s->stream->dim()) +
                                 "-D descriptors, batch has " + std::to_string(frames.dim()));
  }
  const int64_t bad = index::FirstNonFiniteRow(frames);
  if (bad >= 0)
    return Status::Unprocessable("frame " + std::to_string(seq + static_cast<uint64_t>(bad)) + " contains NaN or Inf");
  std::vector<FrameAnswer> out;
  out.reserve(2 * frames.rows());  // a frame and, with the filter's lag, a revision
  s->stream->PushBatch(frames, seq, &out);
  s->last_seq = seq;
  s->last_rows = frames.rows();
  s->last_results = out;
  s->next_seq = seq + frames.rows();
  for (const FrameAnswer& f : out) {
    s->trace.push_back(f);
    if (s->trace.size() > kSessionTraceLength) s->trace.pop_front();
  }
  if (!s->failure_logged && !s->stream->first_failure().empty()) {
    s->failure_logged = true;
    if (limits_.log) limits_.log("session_stage_failed", s->map, id + ": " + s->stream->first_failure());
  }
  return out;
}

SessionInfo SessionManager::InfoOf(const Session& s) const {
  SessionInfo info;
  info.id = s.id;
  info.map = s.map;
  info.dim = static_cast<uint32_t>(s.stream->dim());
  info.generation = s.generation;
  info.next_seq = s.next_seq;
  info.frames = s.next_seq;
  info.idle_seconds = Now() - s.last_used;
  info.expires_in_s = std::max(0.0, limits_.idle_ttl_s - info.idle_seconds);
  info.options = s.opts;
  info.search = s.stream->search_mode();
  info.tracking = s.stream->tracking();
  info.global_searches = s.stream->global_searches();
  info.local_searches = s.stream->local_searches();
  info.memory_bytes = s.bytes;
  return info;
}

Result<SessionInfo> SessionManager::Get(const std::string& id) {
  DELTAMAP_ASSIGN_OR_RETURN(std::shared_ptr<Session> s, Find(id));
  std::lock_guard<std::mutex> sl(s->mu);
  return InfoOf(*s);
}

std::vector<SessionInfo> SessionManager::List() const {
  std::vector<std::shared_ptr<Session>> all;
  {
    std::lock_guard<std::mutex> l(mu_);
    for (const auto& [id, s] : sessions_) all.push_back(s);
  }
  std::vector<SessionInfo> out;
  out.reserve(all.size());
  for (const auto& s : all) {
    std::lock_guard<std::mutex> sl(s->mu);
    out.push_back(InfoOf(*s));
  }
  return out;
}

Result<std::vector<FrameAnswer>> SessionManager::Trace(const std::string& id, uint64_t since_seq,
                                                      SessionInfo* info) const {
  DELTAMAP_ASSIGN_OR_RETURN(std::shared_ptr<Session> s, Find(id));
  std::lock_guard<std::mutex> sl(s->mu);
  if (info) *info = InfoOf(*s);
  std::vector<FrameAnswer> out;
  for (const FrameAnswer& t : s->trace) {
    if (t.seq >= since_seq) out.push_back(t);
  }
  return out;
}

Status SessionManager::Close(const std::string& id) {
  std::lock_guard<std::mutex> l(mu_);
  auto it = sessions_.find(id);
  if (it == sessions_.end()) return Status::NotFound("session '" + id + "' does not exist (or expired)");
  Charge(*it->second, false);
  sessions_.erase(it);
  return Status::Ok();
}

size_t SessionManager::Expire() {
  const double now = Now();
  std::lock_guard<std::mutex> l(mu_);
  size_t n = 0;
  for (auto it = sessions_.begin(); it != sessions_.end();) {
    if (now - it->second->last_used > limits_.idle_ttl_s) {
      Charge(*it->second, false);
      it = sessions_.erase(it);
      ++n;
    } else {
      ++it;
    }
  }
  evictions_ += n;
  return n;
}

size_t SessionManager::size() const {
  std::lock_guard<std::mutex> l(mu_);
  return sessions_.size();
}

uint64_t SessionManager::evictions() const {
  std::lock_guard<std::mutex> l(mu_);
  return evictions_;
}

}  // namespace deltamap::api
