#include "work_pool.h"

#include <algorithm>
#include <chrono>

namespace deltamap::server {

WorkPool::WorkPool(Options opts) : opts_(opts) {
  for (int i = 0; i < std::max(1, opts_.threads); ++i) threads_.emplace_back([this] { Loop(); });
}

WorkPool::~WorkPool() { Join(); }

void WorkPool::Join() {
  {
    std::lock_guard<std::mutex> g(mu_);
    if (stopping_ && threads_.empty()) return;
    stopping_ = true;
  }
  cv_.notify_all();
  for (auto& t : threads_) t.join();
  threads_.clear();
}

WorkPool::Admission WorkPool::Submit(uint64_t peak_bytes, std::function<void()> job) {
  {
    std::lock_guard<std::mutex> g(mu_);
    if (peak_bytes > opts_.memory_budget) return Admission::kNeverFits;
    if (queue_.size() >= opts_.max_queued) return Admission::kQueueFull;
    if (bytes_ + peak_bytes > opts_.memory_budget) return Admission::kOverBudget;
    bytes_ += peak_bytes;
    queue_.push_back({peak_bytes, std::move(job)});
  }
  cv_.notify_one();
  return Admission::kAdmitted;
}

void WorkPool::Loop() {
  std::unique_lock<std::mutex> lk(mu_);
  for (;;) {
    cv_.wait(lk, [this] { return stopping_ || !queue_.empty(); });
    if (queue_.empty()) return;  // stopping, and nothing left to run
    Job job = std::move(queue_.front());
    queue_.pop_front();
    ++running_;
    lk.unlock();
    const auto t0 = std::chrono::steady_clock::now();
    job.run();
    job.run = nullptr;  // its captures go before the budget is released
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    lk.lock();
    --running_;
    bytes_ -= job.bytes;
    mean_run_s_ = mean_run_s_ == 0 ? s : 0.8 * mean_run_s_ + 0.2 * s;
  }
}

double WorkPool::ExpectedWaitS() const {
  std::lock_guard<std::mutex> g(mu_);
  const double ahead = static_cast<double>(queue_.size() + running_);
  return std::max(1.0, ahead * mean_run_s_ / std::max(1, opts_.threads));
}

size_t WorkPool::queued() const {
  std::lock_guard<std::mutex> g(mu_);
  return queue_.size();
}

size_t WorkPool::running() const {
  std::lock_guard<std::mutex> g(mu_);
  return running_;
}

uint64_t WorkPool::admitted_bytes() const {
  std::lock_guard<std::mutex> g(mu_);
  return bytes_;
}

}  // namespace deltamap::server
