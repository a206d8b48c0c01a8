#include "backup_health.h"

#include <chrono>

namespace deltamap::server {
namespace {

int64_t Now() {
  return std::chrono::duration_cast<std::chrono::seconds>(std::chrono::system_clock::now().time_since_epoch()).count();
}

}  // namespace

void BackupHealth::Succeeded(uint64_t id, uint64_t term) {
  std::lock_guard<std::mutex> l(mu_);
  st_.last_success = Now();
  st_.failing_since = 0;
  st_.manifest_id = id;
  st_.manifest_term = term;
  st_.last_error.clear();
}

bool BackupHealth::Failed(const std::string& error) {
  std::lock_guard<std::mutex> l(mu_);
  ++st_.failures;
  const bool first = st_.failing_since == 0 || st_.last_error != error;
  if (st_.failing_since == 0) st_.failing_since = Now();
  st_.last_error = error;
  return first;
}

BackupHealth::State BackupHealth::state() const {
  std::lock_guard<std::mutex> l(mu_);
  return st_;
}

std::string BackupHealth::Degraded(double threshold_s) const {
  std::lock_guard<std::mutex> l(mu_);
  if (st_.failing_since == 0 || static_cast<double>(Now() - st_.failing_since) <= threshold_s) return "";
  return "backups have failed for " + std::to_string(Now() - st_.failing_since) + " s: " + st_.last_error;
}

}  // namespace deltamap::server
