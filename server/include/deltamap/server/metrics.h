// Prometheus metrics of deltamapd (prometheus-cpp core, served on the API
// port by the server). Families are created once; label sets are bounded:
// route templates and status classes, never session or vehicle ids.
#pragma once

#include <memory>
#include <string>

#include "deltamap/api/rest.h"

namespace deltamap::server {

class Metrics : public api::ApiObserver {
 public:
  Metrics();
  ~Metrics() override;
  void ObserveRequest(const std::string& route, int status, double seconds);
  void AddFramesMatched(double n);
  void SetSessions(double n);
  void SetEvictions(double total);
  void SetStorageErrors(double n);  // databases whose writes are stopped (disk full)
  void SetMapPoints(const std::string& map, double n);
  void ObserveSearch(double seconds);  // one session batch or match request
  void ObserveBuild(double seconds);   // one commit
  // api::ApiObserver
  void OnFramesMatched(size_t frames) override { AddFramesMatched(static_cast<double>(frames)); }
  void OnSearchSeconds(double seconds) override { ObserveSearch(seconds); }
  void OnBuildSeconds(double seconds) override { ObserveBuild(seconds); }
  std::string Serialize() const;  // Prometheus text format 0.0.4

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace deltamap::server
