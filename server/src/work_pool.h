// WorkPool: the threads heavy requests (batch matches, distance matrices)
// run on, apart from the I/O threads and from the pool that serves sessions
// and map reads, so that probes and session batches are never queued behind
// them. Admission is decided at Submit: a job is refused when the queue is
// full or when the memory its estimate says it will peak at does not fit
// what the admitted jobs (queued and running) already hold. Every admitted
// job runs; cancelling is the job's own business (its StopToken). No Beast
// here. Thread-safe.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>

#include "deltamap/base/stop.h"
#include <memory>
#include <thread>
#include <unordered_set>
#include <vector>

namespace deltamap::server {

class WorkPool {
 public:
  struct Options {
    int threads = 1;
    size_t max_queued = 16;                      // admitted jobs waiting for a thread at most
    uint64_t memory_budget = uint64_t{1} << 30;  // estimated peak bytes of admitted jobs at most
  };
  enum class Admission { kAdmitted, kQueueFull, kOverBudget, kNeverFits };

  explicit WorkPool(Options opts);
  ~WorkPool();  // runs what was admitted, then joins

  // Queues `job`, which will peak at about `peak_bytes`. kNeverFits: more
  // than the whole budget (it can never run); kQueueFull / kOverBudget:
  // retry later.
  Admission Submit(uint64_t peak_bytes, std::function<void()> job);
  // Seconds a job submitted now would likely wait: the queue ahead of it
  // times the mean run time of recent jobs, over the threads (at least 1).
  double ExpectedWaitS() const;
  size_t queued() const;
  size_t running() const;
  uint64_t admitted_bytes() const;
  const Options& options() const { return opts_; }
  void Join();  // runs what was admitted and stops the threads

 private:
  struct Job {
    uint64_t bytes;
    std::function<void()> run;
  };
  void Loop();

  const Options opts_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Job> queue_;
  size_t running_ = 0;
  uint64_t bytes_ = 0;      // of queued and running jobs
  double mean_run_s_ = 0;  // exponential mean of run times
  bool stopping_ = false;
  std::vector<std::thread> threads_;
};

// The stop tokens of heavy work admitted and not yet answered, so that the
// shutdown can stop them all. Thread-safe.
class StopRegistry {
 public:
  // A token tracked after StopAll is stopped at once.
  void Track(const std::shared_ptr<StopToken>& s) {
    std::lock_guard<std::mutex> g(mu_);
    if (stopped_) s->Cancel(StopToken::Reason::kShutdown);
    tokens_.insert(s);
  }
  void Untrack(const std::shared_ptr<StopToken>& s) {
    std::lock_guard<std::mutex> g(mu_);
    tokens_.erase(s);
  }
  void StopAll(StopToken::Reason why) {
    std::lock_guard<std::mutex> g(mu_);
    stopped_ = true;
    for (const auto& s : tokens_) s->Cancel(why);
  }

 private:
  std::mutex mu_;
  std::unordered_set<std::shared_ptr<StopToken>> tokens_;
  bool stopped_ = false;
};

}  // namespace deltamap::server
