#ifndef TOPOMAP_SERVER_SERVER_METRICS_H_
#define TOPOMAP_SERVER_SERVER_METRICS_H_

#include <grpcpp/support/status.h>

#include <functional>
#include <memory>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "core/common/ids.h"
#include "core/engine/engine_types.h"

namespace prometheus {
class Registry;
}  // namespace prometheus

namespace topomap::engine {
class MapEngine;
}

namespace topomap::server {

// What the metrics read at each scrape, for the gauges that describe the
// server's state rather than count events. Every member may be null.
struct MetricsSources {
  // Maps, cells, places, vehicles; may return null.
  std::function<const engine::MapEngine*()> engine;
  std::function<int()>
      open_streams;               // StreamLimiter::open(): streams + watchers
  std::function<int()> watchers;  // WatchHub::WatcherCount()
  std::string db_path;            // its size (with -wal) in bytes
};

// topomapd's Prometheus metrics (prometheus-cpp's registry and text
// format), served over HTTP at /metrics on --metrics-listen by
// cpp-httplib. Not by prometheus-cpp's own exposer: Debian's civetweb under
// it gives its workers a fixed 100 KiB stack, from which glibc also takes
// every library's static TLS (glog's and metis' 60 KB, through Ceres), and
// a scrape overflowed what was left once libpqxx added 4 KB more.
// docs/METRICS.md lists every series.
//
// Counters and histograms are fed by the rpc interceptor
// (rpc_metrics_interceptor.h), the ingest path and the store (timed_store.h);
// gauges are computed from MetricsSources when scraped.
//
// Thread-safe: every Observe* may run on any rpc thread at once, and a
// scrape may run meanwhile. The sources must outlive the object.
class ServerMetrics {
 public:
  // The metrics, without an HTTP endpoint until Listen (unit tests read
  // them with Text()).
  explicit ServerMetrics(MetricsSources sources);
  // Serves /metrics on `listen` (HOST:PORT, port 0 = any free one); call
  // once, when the sources are ready. Unavailable when the address cannot
  // be bound.
  absl::Status Listen(const std::string& listen);
  ~ServerMetrics();

  // The port the endpoint listens on; 0 without one.
  int port() const { return port_; }

  // One finished rpc: `full_method` as gRPC names it
  // ("/topomap.v1.MappingService/IngestFrame").
  void ObserveRpc(std::string_view full_method, grpc::StatusCode code,
                  double seconds);
  // A committed frame (duplicates are not counted).
  void ObserveFrame(const MapId& map, const engine::IngestResult& result);
  // Where a frame's time went: "perception" (decode, SIFT, before the map's
  // lock), "apply" (odometry, localisation, GCS, fusion, including the wait
  // for the map's write lock), "store" (the database commit).
  void ObserveStage(const MapId& map, std::string_view stage, double seconds);
  // One checkpoint written (a map's snapshot).
  void ObserveCheckpoint(double seconds);

  // Everything in Prometheus' text format, as /metrics serves it.
  std::string Text() const;

 private:
  struct Families;
  class StateCollector;

  std::shared_ptr<prometheus::Registry> registry_;
  std::unique_ptr<Families> families_;
  std::shared_ptr<StateCollector> state_;
  // The /metrics endpoint (cpp-httplib), and the thread that runs it.
  struct Endpoint;
  std::unique_ptr<Endpoint> endpoint_;
  int port_ = 0;
};

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_SERVER_METRICS_H_
