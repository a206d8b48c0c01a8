// StopToken: why a long computation should end early. Set by whoever waits
// for it (the client went away, the server shuts down) or by its deadline
// passing; read by the computation at its own checkpoints (every few dozen
// frames), which then return status(). Thread-safe: Cancel and stopped may
// race from any threads.
#pragma once

#include <atomic>
#include <chrono>
#include <string>

#include "deltamap/base/status.h"

namespace deltamap {

class StopToken {
 public:
  using Clock = std::chrono::steady_clock;
  enum class Reason : int { kNone = 0, kClientGone, kShutdown, kDeadline };

  StopToken() = default;  // no deadline; stops only when cancelled
  explicit StopToken(Clock::time_point deadline, double deadline_s = 0)
      : deadline_(deadline), deadline_s_(deadline_s) {}
  StopToken(const StopToken&) = delete;
  StopToken& operator=(const StopToken&) = delete;

  // The first reason given stands.
  void Cancel(Reason why) {
    int none = 0;
    reason_.compare_exchange_strong(none, static_cast<int>(why));
  }
  // Cancelled, or past the deadline (which then becomes the reason).
  bool stopped() {
    if (reason_.load(std::memory_order_relaxed) != 0) return true;
    if (Clock::now() < deadline_) return false;
    Cancel(Reason::kDeadline);
    return true;
  }
  Reason reason() const { return static_cast<Reason>(reason_.load()); }
  // What a stopped computation returns: kUnavailable saying why.
  Status status() const {
    switch (reason()) {
      case Reason::kClientGone: return Status::Unavailable("stopped: the client closed the connection");
      case Reason::kShutdown: return Status::Unavailable("stopped: the server is shutting down; retry on another node");
      case Reason::kDeadline:
        return Status::Unavailable("stopped: the work ran past its deadline of " +
                                   std::to_string(static_cast<long>(deadline_s_)) +
                                   " s (--work-deadline); send fewer frames or candidates");
      case Reason::kNone: break;
    }
    return Status::Ok();
  }

 private:
  std::atomic<int> reason_{0};
  Clock::time_point deadline_ = Clock::time_point::max();
  double deadline_s_ = 0;
};

// True when `stop` is set and stopped (a null token never stops).
inline bool Stopped(StopToken* stop) { return stop && stop->stopped(); }

}  // namespace deltamap
