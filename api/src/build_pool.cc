#include "deltamap/api/build_pool.h"

#include <algorithm>

namespace deltamap::api {

BuildPool::BuildPool(size_t workers) {
  for (size_t i = 0; i < workers; ++i) threads_.emplace_back([this] { Work(); });
}

BuildPool::~BuildPool() {
  {
    std::lock_guard<std::mutex> l(mu_);
    stopping_ = true;
  }
  cv_.notify_all();
  for (auto& t : threads_) t.join();
}

size_t BuildPool::Submit(const std::string& map, std::function<void()> job) {
  size_t ahead = 0;
  {
    std::lock_guard<std::mutex> l(mu_);
    ahead = queue_.size() + running_;
    queue_.push_back({map, std::move(job)});
    ++queued_by_map_[map];
  }
  cv_.notify_one();
  return ahead;
}

size_t BuildPool::queued(const std::string& map) const {
  std::lock_guard<std::mutex> l(mu_);
  auto it = queued_by_map_.find(map);
  return it == queued_by_map_.end() ? 0 : it->second;
}

size_t BuildPool::pending(const std::string& map) const {
  std::lock_guard<std::mutex> l(mu_);
  auto q = queued_by_map_.find(map);
  auto r = running_by_map_.find(map);
  return (q == queued_by_map_.end() ? 0 : q->second) + (r == running_by_map_.end() ? 0 : r->second);
}

size_t BuildPool::queued() const {
  std::lock_guard<std::mutex> l(mu_);
  return queue_.size();
}

size_t BuildPool::running() const {
  std::lock_guard<std::mutex> l(mu_);
  return running_;
}

void BuildPool::WaitIdle() {
  std::unique_lock<std::mutex> l(mu_);
  idle_cv_.wait(l, [this] { return queue_.empty() && running_ == 0; });
}

std::deque<BuildPool::Job>::iterator BuildPool::NextRunnable() {
  return std::find_if(queue_.begin(), queue_.end(), [this](const Job& j) { return !running_by_map_.count(j.map); });
}

void BuildPool::Work() {
  std::unique_lock<std::mutex> l(mu_);
  for (;;) {
    cv_.wait(l, [this] { return (stopping_ && queue_.empty()) || NextRunnable() != queue_.end(); });
    if (queue_.empty()) return;  // stopping, and every queued job has run
    auto it = NextRunnable();
    Job job = std::move(*it);
    queue_.erase(it);
    if (--queued_by_map_[job.map] == 0) queued_by_map_.erase(job.map);
    ++running_;
    ++running_by_map_[job.map];
    l.unlock();
    try {
      job.fn();
    } catch (...) {  // a job reports its own failures; never take the pool down
    }
    l.lock();
    --running_;
    if (--running_by_map_[job.map] == 0) running_by_map_.erase(job.map);
    idle_cv_.notify_all();
    cv_.notify_all();  // a job of this map may run now
  }
}

}  // namespace deltamap::api
