// BuildPool: a fixed number of threads that run index builds (commits and
// traverse deletions) one after another from a FIFO queue, never two of the
// same map at once (a later map's job may overtake them), so a burst of
// uploads costs a queue, never a thread each, and builds never occupy the
// request workers. Jobs are tagged with their map so a map's status can say
// how many of its builds wait. The destructor waits for every queued and
// running job: a build is never abandoned half-way. Thread-safe.
#pragma once

#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace deltamap::api {

class BuildPool {
 public:
  // REQUIRES: workers >= 1.
  explicit BuildPool(size_t workers);
  ~BuildPool();
  BuildPool(const BuildPool&) = delete;
  BuildPool& operator=(const BuildPool&) = delete;

  // Queues `job` for `map`; returns how many jobs (of any map) were ahead of
  // it. A job that throws is contained (logged by the caller's job itself).
  size_t Submit(const std::string& map, std::function<void()> job);
  size_t queued(const std::string& map) const;   // waiting, not yet running, jobs of `map`
  size_t pending(const std::string& map) const;  // waiting or running jobs of `map`
  size_t queued() const;                         // waiting jobs of every map
  size_t running() const;
  // Blocks until no job is queued or running.
  void WaitIdle();

 private:
  struct Job {
    std::string map;
    std::function<void()> fn;
  };
  void Work();
  // REQUIRES: mu_ held. The first queued job whose map has none running.
  std::deque<Job>::iterator NextRunnable();

  mutable std::mutex mu_;
  std::condition_variable cv_;       // work arrived, or stopping
  std::condition_variable idle_cv_;  // a job finished
  std::deque<Job> queue_;
  std::map<std::string, size_t> queued_by_map_, running_by_map_;
  size_t running_ = 0;
  bool stopping_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace deltamap::api
