#include "address_ledger.h"

namespace deltamap::server {

bool AddressLedger::Hold(const std::string& address, size_t* held, size_t bytes) {
  std::lock_guard<std::mutex> g(mu_);
  size_t& total = bytes_[address];
  const size_t others = total - *held;
  if (cap_ && bytes > *held && others + bytes > cap_) {
    if (total == 0) bytes_.erase(address);
    return false;
  }
  total = others + bytes;
  *held = bytes;
  if (total == 0) bytes_.erase(address);
  return true;
}

void AddressLedger::Release(const std::string& address, size_t* held) {
  if (*held == 0) return;
  std::lock_guard<std::mutex> g(mu_);
  auto it = bytes_.find(address);
  if (it != bytes_.end()) {
    it->second -= *held;
    if (it->second == 0) bytes_.erase(it);
  }
  *held = 0;
}

size_t AddressLedger::held(const std::string& address) const {
  std::lock_guard<std::mutex> g(mu_);
  auto it = bytes_.find(address);
  return it == bytes_.end() ? 0 : it->second;
}

}  // namespace deltamap::server
