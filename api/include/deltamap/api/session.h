// Vehicle sessions: a rolling window per vehicle on one map generation.
//
// A session pins the map snapshot it was opened on (a later commit does not
// change a running session) and streams its frames through a FrameStream
// (frame_stream.h): the map's encoder, the session's candidate search and
// the sequence stage of its method (filter, seqmatch or raw).
//
// Batches carry the sequence number of their first frame. A batch equal to
// the last one applied (same seq and length) gets the same answer again
// without being re-applied, so a vehicle can retry after a timeout; any
// other seq than the next expected one is kFailedPrecondition naming the
// expected seq. SessionManager is thread-safe; one session's batches are
// serialised.
#pragma once

#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "deltamap/api/frame_stream.h"
#include "deltamap/api/map_store.h"
#include "deltamap/api/session_types.h"
#include "deltamap/index/descriptors.h"

namespace deltamap::api {

struct SessionLimits {
  // This node's name in session ids ({map}~{node}~{128 random bits, hex}), so
  // a proxy routes a session's calls from its id alone; [A-Za-z0-9_.-].
  std::string node_id = "local";
  size_t max_sessions = 1024;
  double idle_ttl_s = 300;
  size_t max_batch_frames = 1000;
  // Bytes the open sessions may hold (EstimateSessionBytes at open), over
  // all and per owner (the key that opened them: "admin", "vehicle", or ""
  // with no keys). Beyond the total: kResourceExhausted with a retry time
  // (429); beyond an owner's: kFailedPrecondition (409), its own sessions
  // must close first. 0 = no budget.
  uint64_t memory_bytes = 0;
  uint64_t memory_bytes_per_owner = 0;
  // Events with a detail line ("session_stage_failed": a session's first
  // failed frame, once per session).
  std::function<void(const std::string& event, const std::string& map, const std::string& detail)> log;
};

// What a session with `opts` on `map` holds once warm: its encoder window,
// candidate lists, the sequence method's state (the dense filter's
// posteriors over every row and the lag's past ones dominate: about
// 8 x (11 x (lag + 3) + 24) x N bytes on an N-row map), its last batch and its
// trace ring. An estimate made before the session exists, for budgets;
// docs/reliability.md compares it with measured memory.
uint64_t EstimateSessionBytes(const MapSnapshot& map, const SessionOptions& opts, size_t max_batch_frames);

class SessionManager {
 public:
  using Clock = std::function<double()>;  // seconds, monotonic
  SessionManager(const MapStore& store, SessionLimits limits, Clock clock = {});

  // kNotFound (unknown map), kFailedPrecondition (map not ready),
  // kResourceExhausted (session cap: retry after *retry_after_s).
  Result<SessionInfo> Open(const std::string& map, const SessionOptions& opts, double* retry_after_s = nullptr,
                           const std::string& owner = "");
  // Frames [seq, seq + rows). See the header comment for retries and gaps;
  // *expected_seq is set on a gap. kGone (and the session is closed) when
  // its map was deleted since it opened, even if a map of the same name
  // exists again.
  Result<std::vector<FrameAnswer>> Post(const std::string& id, uint64_t seq, index::MatrixView frames,
                                        uint64_t* expected_seq = nullptr);
  Result<SessionInfo> Get(const std::string& id);
  // Every open session, by id.
  std::vector<SessionInfo> List() const;
  // The session's last kSessionTraceLength answers with seq >= since_seq,
  // oldest first (revisions included, under the seq that caused them), and
  // *info its state at the same moment (when info is not null).
  Result<std::vector<FrameAnswer>> Trace(const std::string& id, uint64_t since_seq, SessionInfo* info = nullptr) const;
  Status Close(const std::string& id);
  // Drops sessions idle longer than the TTL; returns how many.
  size_t Expire();
  size_t size() const;
  uint64_t evictions() const;

 private:
  struct Session {
    std::string id, map;
    uint32_t map_id = 0;  // of the generation it pinned
    SessionOptions opts;
    std::unique_ptr<FrameStream> stream;
    uint64_t generation = 0;
    uint64_t next_seq = 0;
    uint64_t last_seq = UINT64_MAX;
    size_t last_rows = 0;
    std::vector<FrameAnswer> last_results;
    std::deque<FrameAnswer> trace;  // at most kSessionTraceLength
    bool failure_logged = false;
    std::string owner;      // the key that opened it (its memory budget)
    uint64_t bytes = 0;     // EstimateSessionBytes, charged to the budgets
    double last_used = 0;
    mutable std::mutex mu;
  };
  SessionInfo InfoOf(const Session& s) const;  // REQUIRES: s.mu held
  double Now() const;
  std::string NewSessionId(const std::string& map) const;
  Result<std::shared_ptr<Session>> Find(const std::string& id) const;
  const MapStore& store_;
  SessionLimits limits_;
  Clock clock_;
  mutable std::mutex mu_;
  std::map<std::string, std::shared_ptr<Session>> sessions_;
  uint64_t evictions_ = 0;
  uint64_t bytes_ = 0;                          // of every open session (under mu_)
  std::map<std::string, uint64_t> owner_bytes_;  // per owner (under mu_)
  void Charge(const Session& s, bool add);       // REQUIRES: mu_ held
};

}  // namespace deltamap::api
