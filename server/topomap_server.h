#ifndef TOPOMAP_SERVER_TOPOMAP_SERVER_H_
#define TOPOMAP_SERVER_TOPOMAP_SERVER_H_

#include <grpcpp/server.h>

#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>

#include "absl/status/statusor.h"
#include "core/engine/map_engine.h"
#include "core/engine/map_store.h"
#include "server/backup_service.h"
#include "server/call_counter.h"
#include "server/health_monitor.h"
#include "server/health_service.h"
#include "server/heap_releaser.h"
#include "server/ingest_summary.h"
#include "server/inspection_service.h"
#include "server/map_ownership.h"
#include "server/map_service.h"
#include "server/mapping_service.h"
#include "server/navigation_service.h"
#include "server/observed_store.h"
#include "server/open_streams.h"
#include "server/server_metrics.h"
#include "server/server_options.h"
#include "server/service_context.h"
#include "server/stream_limiter.h"
#include "server/web/http_front.h"
#include "spdlog/logger.h"

namespace topomap::server {

// topomapd's lifecycle: opens the store, loads the maps into the engine,
// serves the API, and on Shutdown drains calls, checkpoints the maps and
// closes the database, in that order, so nothing acknowledged is lost.
//
// Start() and Shutdown() are called from one thread (main); the services
// run on gRPC's threads in between.
class TopomapServer {
 public:
  // `options` must be valid (ServerOptions::Validate). Errors: the store or
  // the tokens file cannot be opened, the maps cannot be loaded, the port
  // cannot be bound (Unavailable).
  static absl::StatusOr<std::unique_ptr<TopomapServer>> Start(
      const ServerOptions& options, std::shared_ptr<spdlog::logger> logger);
  ~TopomapServer();

  int port() const { return port_; }
  // Idempotent. Ends the long-lived streams (health and map watchers,
  // idle ingest streams), waits at most options.drain_seconds for the
  // other calls in flight, then checkpoints and closes the database.
  void Shutdown();

 private:
  TopomapServer(const ServerOptions& options,
                std::shared_ptr<spdlog::logger> logger);
  absl::Status Init();
  // metrics_, with --metrics-listen; its endpoint starts later (Listen).
  void MakeMetrics();

  const ServerOptions options_;
  const std::shared_ptr<spdlog::logger> logger_;
  std::unique_ptr<engine::MapStore> store_;  // null: maps in memory only
  ObservedStore* observed_ = nullptr;        // store_ itself, or null
  // The store's FileGuard check (SqliteStore::CheckFiles); empty without
  // storage.
  std::function<absl::Status()> check_files_;
  // --metrics-listen (null = off) and the periodic ingest line (null with
  // --log-summary-seconds 0); both are fed by the engine's listener and
  // go before the engine at shutdown.
  std::unique_ptr<ServerMetrics> metrics_;
  std::unique_ptr<IngestSummary> summary_;
  std::unique_ptr<engine::MapEngine> engine_;
  std::unique_ptr<MapFrames> frames_;  // each map's API world frame
  // --replica-id: the maps this replica holds the lease of; null = one
  // server serving every map. leases_ is the PostgresStore inside store_.
  engine::MapLeases* leases_ = nullptr;
  std::unique_ptr<MapOwnership> ownership_;
  TokenAuthorizer authorizer_;
  // Gives the freed queues of watchers that left or fell behind back to
  // the system; outlives hub_, which calls it.
  std::unique_ptr<HeapReleaser> releaser_;
  std::unique_ptr<WatchHub> hub_;
  std::unique_ptr<InflightLimiter> limiter_;
  OpenStreams streams_;
  std::unique_ptr<StreamLimiter> stream_limiter_;
  // Cancels idle IngestStreams every second (--stream-idle-seconds).
  std::thread idle_reaper_;
  std::mutex reaper_mu_;
  std::condition_variable reaper_cv_;
  bool reaper_stop_ = false;  // guarded by reaper_mu_
  CallCounter calls_;
  ServiceContext ctx_;
  std::unique_ptr<MapService> map_service_;
  std::unique_ptr<MappingService> mapping_service_;
  std::unique_ptr<NavigationService> navigation_service_;
  std::unique_ptr<InspectionService> inspection_service_;
  std::unique_ptr<BackupService> backup_service_;
  std::unique_ptr<HealthService> health_service_;  // outlives server_
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<HealthMonitor> health_;
  // --http-listen (null = off): reads engine_ and hub_, stops before them.
  std::unique_ptr<web::HttpFront> http_;
  int port_ = 0;
  bool shut_down_ = false;
};

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_TOPOMAP_SERVER_H_
