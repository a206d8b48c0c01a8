// The only translation unit that includes prometheus-cpp.
#include "deltamap/server/metrics.h"

#include <prometheus/counter.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>
#include <prometheus/text_serializer.h>

#include <map>
#include <mutex>

namespace deltamap::server {

struct Metrics::Impl {
  std::shared_ptr<prometheus::Registry> reg = std::make_shared<prometheus::Registry>();
  prometheus::Family<prometheus::Counter>& requests = prometheus::BuildCounter()
                                                          .Name("deltamap_http_requests_total")
                                                          .Help("HTTP requests by route and status class")
                                                          .Register(*reg);
  prometheus::Family<prometheus::Histogram>& latency = prometheus::BuildHistogram()
                                                           .Name("deltamap_http_request_duration_seconds")
                                                           .Help("HTTP request latency by route")
                                                           .Register(*reg);
  prometheus::Counter& frames = prometheus::BuildCounter()
                                    .Name("deltamap_frames_matched_total")
                                    .Help("Query frames matched")
                                    .Register(*reg)
                                    .Add({});
  prometheus::Gauge& sessions =
      prometheus::BuildGauge().Name("deltamap_sessions_active").Help("Open vehicle sessions").Register(*reg).Add({});
  prometheus::Gauge& evictions = prometheus::BuildGauge()
                                     .Name("deltamap_session_evictions")
                                     .Help("Sessions expired since start")
                                     .Register(*reg)
                                     .Add({});
  prometheus::Gauge& storage_errors =
      prometheus::BuildGauge()
          .Name("deltamap_storage_errors")
          .Help("Databases (maps, catalog) whose writes a storage error stopped (disk full)")
          .Register(*reg)
          .Add({});
  prometheus::Family<prometheus::Gauge>& points =
      prometheus::BuildGauge().Name("deltamap_index_points").Help("Vectors in each map's index").Register(*reg);
  prometheus::Histogram& search = prometheus::BuildHistogram()
                                      .Name("deltamap_search_duration_seconds")
                                      .Help("Search + SeqMatch time per session batch or match request")
                                      .Register(*reg)
                                      .Add({}, prometheus::Histogram::BucketBoundaries{0.0005, 0.001, 0.0025, 0.005,
                                                                                       0.01, 0.02, 0.05, 0.1, 0.25, 1});
  prometheus::Histogram& build =
      prometheus::BuildHistogram()
          .Name("deltamap_index_build_duration_seconds")
          .Help("Commit time of a traverse (descriptors, PCA, index)")
          .Register(*reg)
          .Add({}, prometheus::Histogram::BucketBoundaries{0.1, 0.5, 1, 5, 10, 30, 60, 120, 300});
  std::mutex mu;  // guards the label caches below
  std::map<std::pair<std::string, std::string>, prometheus::Counter*> req_by;
  std::map<std::string, prometheus::Histogram*> lat_by;
};

Metrics::Metrics() : impl_(std::make_unique<Impl>()) {}
Metrics::~Metrics() = default;

void Metrics::ObserveRequest(const std::string& route, int status, double seconds) {
  const std::string cls = std::to_string(status / 100) + "xx";
  std::lock_guard<std::mutex> l(impl_->mu);
  auto& c = impl_->req_by[{route, cls}];
  if (!c) c = &impl_->requests.Add({{"route", route}, {"code", cls}});
  c->Increment();
  auto& h = impl_->lat_by[route];
  if (!h) {
    h = &impl_->latency.Add(
        {{"route", route}},
        prometheus::Histogram::BucketBoundaries{0.001, 0.0025, 0.005, 0.01, 0.02, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 10});
  }
  h->Observe(seconds);
}

void Metrics::AddFramesMatched(double n) { impl_->frames.Increment(n); }
void Metrics::SetSessions(double n) { impl_->sessions.Set(n); }
void Metrics::SetEvictions(double total) { impl_->evictions.Set(total); }
void Metrics::SetStorageErrors(double n) { impl_->storage_errors.Set(n); }
void Metrics::SetMapPoints(const std::string& map, double n) {
  std::lock_guard<std::mutex> l(impl_->mu);
  impl_->points.Add({{"map", map}}).Set(n);
}

void Metrics::ObserveSearch(double seconds) { impl_->search.Observe(seconds); }
void Metrics::ObserveBuild(double seconds) { impl_->build.Observe(seconds); }

std::string Metrics::Serialize() const { return prometheus::TextSerializer().Serialize(impl_->reg->Collect()); }

}  // namespace deltamap::server
