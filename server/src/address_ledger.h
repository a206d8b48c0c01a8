// AddressLedger: bytes buffered per client address before a request is
// admitted (its header parsed and its key checked). A connection charges
// what it holds of an unfinished header and releases it when the header is
// complete or the connection ends, so one address cannot hold more than its
// cap in partial headers however many connections it opens (slowloris).
// Thread-safe.
#pragma once

#include <cstddef>
#include <mutex>
#include <string>
#include <unordered_map>

namespace deltamap::server {

class AddressLedger {
 public:
  explicit AddressLedger(size_t cap_per_address) : cap_(cap_per_address) {}

  // Sets what `address` holds for one connection from *held to `bytes`.
  // False (and *held unchanged) when that would take the address over its
  // cap; a cap of 0 admits everything.
  bool Hold(const std::string& address, size_t* held, size_t bytes);
  // Releases everything one connection holds (*held becomes 0).
  void Release(const std::string& address, size_t* held);
  size_t held(const std::string& address) const;
  size_t cap() const { return cap_; }

 private:
  const size_t cap_;
  mutable std::mutex mu_;
  std::unordered_map<std::string, size_t> bytes_;  // addresses holding anything
};

}  // namespace deltamap::server
