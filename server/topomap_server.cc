#include "server/topomap_server.h"

#include <grpc/grpc.h>
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/impl/server_builder_option.h>
#include <grpcpp/impl/server_builder_plugin.h>
#include <grpcpp/resource_quota.h>
#include <grpcpp/security/server_credentials.h>
#include <grpcpp/server_builder.h>

#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"
#include "server/log_safe.h"
#include "server/rpc_metrics_interceptor.h"
#include "server/timed_store.h"

#if TOPOMAP_HAVE_STORAGE
#include "storage/postgres_store.h"
#include "storage/sqlite_store.h"
#endif

namespace topomap::server {
namespace {

absl::StatusOr<std::string> ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot read ", path));
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> Credentials(
    const ServerOptions& o) {
  if (o.tls_cert.empty()) return grpc::InsecureServerCredentials();
  grpc::SslServerCredentialsOptions ssl(
      o.tls_client_ca.empty()
          ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
          : GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
  TOPOMAP_ASSIGN_OR_RETURN(std::string cert, ReadFile(o.tls_cert));
  TOPOMAP_ASSIGN_OR_RETURN(std::string key, ReadFile(o.tls_key));
  ssl.pem_key_cert_pairs.push_back({key, cert});
  if (!o.tls_client_ca.empty()) {
    TOPOMAP_ASSIGN_OR_RETURN(ssl.pem_root_certs, ReadFile(o.tls_client_ca));
  }
  return grpc::SslServerCredentials(ssl);
}

// Takes a plugin out of a ServerBuilder. Needed for reflection: linking
// libgrpc++_reflection registers its plugin in a static initialiser, so
// every server of the process would serve reflection, --reflection or not
// (reflection_test caught it).
class WithoutPlugin final : public grpc::ServerBuilderOption {
 public:
  explicit WithoutPlugin(std::string name) : name_(std::move(name)) {}
  void UpdateArguments(grpc::ChannelArguments*) override {}
  void UpdatePlugins(std::vector<std::unique_ptr<grpc::ServerBuilderPlugin>>*
                         plugins) override {
    std::erase_if(*plugins, [&](const auto& p) { return p->name() == name_; });
  }

 private:
  const std::string name_;
};

}  // namespace

TopomapServer::TopomapServer(const ServerOptions& options,
                             std::shared_ptr<spdlog::logger> logger)
    : options_(options), logger_(std::move(logger)) {}

TopomapServer::~TopomapServer() { Shutdown(); }

absl::StatusOr<std::unique_ptr<TopomapServer>> TopomapServer::Start(
    const ServerOptions& options, std::shared_ptr<spdlog::logger> logger) {
  std::unique_ptr<TopomapServer> s(
      new TopomapServer(options, std::move(logger)));
  TOPOMAP_RETURN_IF_ERROR(s->Init());
  return s;
}

absl::Status TopomapServer::Init() {
  if (!options_.tokens.empty()) {
    TOPOMAP_ASSIGN_OR_RETURN(authorizer_,
                             TokenAuthorizer::FromFile(options_.tokens));
  }
#if TOPOMAP_HAVE_STORAGE
  std::unique_ptr<engine::MapStore> store;
  storage::SqliteStore* sqlite = nullptr;
  if (options_.DbIsPostgres()) {
    // Backups and the file checks are SQLite's; PostgreSQL has its own.
    storage::PostgresStoreOptions pg{.uri = options_.db};
    if (!options_.replica_id.empty()) {
      pg.lease_owner = MapOwnership::LeaseOwnerName(options_.replica_id);
    }
    TOPOMAP_ASSIGN_OR_RETURN(auto opened, storage::PostgresStore::Open(pg));
    if (!options_.replica_id.empty()) leases_ = opened.get();
    store = std::move(opened);
  } else {
    storage::StoreOptions so;
    so.path = options_.db;
    TOPOMAP_ASSIGN_OR_RETURN(auto opened, storage::SqliteStore::Open(so));
    sqlite = opened.get();
    store = std::move(opened);
  }
  auto observed = std::make_unique<ObservedStore>(std::move(store));
  observed_ = observed.get();
  store_ = std::move(observed);
  MakeMetrics();
  if (metrics_ != nullptr) {
    store_ = std::make_unique<TimedStore>(std::move(store_), metrics_.get());
  }
  if (sqlite != nullptr) {
    ctx_.backup_map = [sqlite](const MapId& id, const std::string& path) {
      return sqlite->BackupMap(id, path);
    };
    check_files_ = [sqlite] { return sqlite->CheckFiles(); };
  } else {
    ctx_.backup_map = [](const MapId&, const std::string&) {
      return absl::FailedPreconditionError(
          "the maps are in PostgreSQL (--db postgresql://...): back them up "
          "with pg_dump");
    };
  }
#else
  logger_->warn("built without storage/: maps are kept in memory only");
#endif
  if (store_ == nullptr) MakeMetrics();
  if (options_.log_summary_seconds > 0) {
    summary_ = std::make_unique<IngestSummary>(
        logger_, std::chrono::milliseconds(static_cast<int64_t>(
                     options_.log_summary_seconds * 1000)));
  }
  engine::EngineOptions engine_options;
  engine_options.perception_memory_bytes = options_.perception_memory_mb << 20;
  engine_ = std::make_unique<engine::MapEngine>(store_.get(), engine_options);
  frames_ = std::make_unique<MapFrames>(engine_.get());
  // At most one release a second: malloc_trim walks every arena.
  releaser_ = std::make_unique<HeapReleaser>(
      std::chrono::seconds(1), [logger = logger_] {
        const int64_t before = HeapReleaser::ResidentBytes();
        const auto start = std::chrono::steady_clock::now();
        HeapReleaser::TrimHeap();
        const double ms = std::chrono::duration<double, std::milli>(
                              std::chrono::steady_clock::now() - start)
                              .count();
        logger->info(
            "watch queues freed: heap returned to the system, resident {} -> "
            "{} MiB in {:.1f}ms",
            before >> 20, HeapReleaser::ResidentBytes() >> 20, ms);
      });
  hub_ = std::make_unique<WatchHub>(
      options_.watch_queue, static_cast<size_t>(options_.watch_queue_bytes),
      [releaser = releaser_.get()] { releaser->Request(); });
  limiter_ = std::make_unique<InflightLimiter>(options_.max_inflight_ingests);
  WatchHub* hub = hub_.get();
  MapFrames* frames = frames_.get();
  engine_->SetListener([hub, frames, metrics = metrics_.get(),
                        summary = summary_.get()](
                           const MapId& map, const VehicleId& vehicle,
                           const engine::IngestResult& result,
                           const engine::FrameChanges& changes) {
    if (metrics != nullptr) metrics->ObserveFrame(map, result);
    if (summary != nullptr) summary->Record(map, vehicle, result);
    // In commit order, holding up the map's next write: only copy into the
    // queues.
    if (!result.duplicate && hub->HasWatchers(map)) {
      // Peek: the ingest Get()s its map's frame before it commits.
      hub->Publish(
          map, ChangeToProto(map, frames->Peek(map), vehicle, result, changes));
    }
  });
  if (leases_ != nullptr) {
    // A replica loads a map when it takes its lease, not all at start.
    MapOwnershipOptions owned;
    owned.replica_id = options_.replica_id;
    owned.lease_ttl = absl::Seconds(options_.lease_ttl_seconds);
    owned.renew_interval = owned.lease_ttl / 3;
    owned.idle_release = absl::Seconds(options_.lease_idle_seconds);
    // Watchers keep their map here, and are told when it leaves.
    owned.in_use = [hub](const MapId& map) { return hub->HasWatchers(map); };
    owned.on_dropped = [hub, frames, replica = options_.replica_id](
                           const MapId& map, const std::string& why) {
      // Read again when it comes back: it may be another map by then.
      frames->Forget(map);
      hub->EndMap(map, absl::StrCat("map ", map.value(),
                                    " is no longer served by replica ", replica,
                                    " (", why,
                                    "); watch again to reach the replica "
                                    "that serves it now"));
    };
    TOPOMAP_RETURN_IF_ERROR(owned.Validate());
    ownership_ = std::make_unique<MapOwnership>(leases_, store_.get(),
                                                engine_.get(), owned, logger_);
    ownership_->Start();
    ctx_.ownership = ownership_.get();
    logger_->info(
        "replica {} of the maps in PostgreSQL: lease ttl {}s, released "
        "after {}s idle",
        LogSafe(options_.replica_id), options_.lease_ttl_seconds,
        options_.lease_idle_seconds);
  } else if (store_ != nullptr) {
    TOPOMAP_ASSIGN_OR_RETURN(engine::OpenSummary opened, engine_->Open());
    logger_->info(
        "loaded {} map(s) from {}, {} frame(s) replayed, {} mismatch(es)",
        opened.maps, options_.DbIsPostgres() ? "PostgreSQL" : options_.db,
        opened.frames_replayed, opened.replay_mismatches);
    for (const auto& [id, why] : opened.unavailable) {
      logger_->error(
          "map {} failed to load and is not served (the others are): {}",
          LogSafe(id.value()), LogSafe(why.ToString(), 1024));
    }
  }

  ctx_.engine = engine_.get();
  ctx_.frames = frames_.get();
  ctx_.hub = hub_.get();
  ctx_.authorizer = &authorizer_;
  ctx_.logger = logger_;
  ctx_.ingest_limiter = limiter_.get();
  ctx_.streams = &streams_;
  ctx_.metrics = metrics_.get();
  stream_limiter_ = std::make_unique<StreamLimiter>(
      StreamLimits{.max_streams = options_.EffectiveMaxStreams(),
                   .max_streams_per_peer = options_.max_streams_per_peer,
                   .max_streams_per_token = options_.max_streams_per_token});
  ctx_.stream_limiter = stream_limiter_.get();
  ctx_.limits.image_gate.max_width = options_.max_image_width;
  ctx_.limits.image_gate.max_height = options_.max_image_height;
  ctx_.limits.image_gate.max_bytes = options_.max_message_bytes;
  ctx_.limits.max_descriptors_per_frame = options_.max_keypoints_per_frame;

  health_service_ = std::make_unique<HealthService>(stream_limiter_.get());
  // NOT_SERVING while a stored map failed to load (ListMaps says which);
  // SERVING again once it is deleted.
  health_service_->Pin(kMapLoadingHealth, engine_->UnavailableMaps().empty());
  ctx_.on_maps_changed = [h = health_service_.get(), e = engine_.get()] {
    h->Pin(kMapLoadingHealth, e->UnavailableMaps().empty());
  };

  map_service_ = std::make_unique<MapService>(ctx_);
  mapping_service_ = std::make_unique<MappingService>(ctx_);
  navigation_service_ = std::make_unique<NavigationService>(ctx_);
  inspection_service_ = std::make_unique<InspectionService>(ctx_);
  backup_service_ = std::make_unique<BackupService>(
      ctx_, std::filesystem::absolute(options_.db).parent_path().string(),
      options_.backup_dir.empty()
          ? std::string()
          : std::filesystem::absolute(options_.backup_dir).string());

  // Our own grpc.health.v1 (see health_service.h), not gRPC's, probed
  // before the first call can arrive.
  grpc::EnableDefaultHealthCheckService(false);
  health_ = std::make_unique<HealthMonitor>(
      health_service_.get(),
      [db = options_.DbIsPostgres() ? std::string() : options_.db,
       observed = observed_, check_files = check_files_]() -> absl::Status {
        // The file open may no longer be the one at the path (unlinked,
        // moved, replaced): NOT_SERVING, and writes are refused.
        if (check_files) TOPOMAP_RETURN_IF_ERROR(check_files());
        if (!db.empty()) {
          TOPOMAP_RETURN_IF_ERROR(HealthMonitor::DatabaseWritable(db));
        }
        return observed == nullptr ? absl::OkStatus()
                                   : observed->last_write_failure();
      },
      std::vector<std::string>{
          "topomap.v1.MapService", "topomap.v1.MappingService",
          "topomap.v1.NavigationService", "topomap.v1.InspectionService",
          "topomap.v1.BackupService"},
      logger_, std::chrono::milliseconds(1000));
  if (observed_ != nullptr) {
    // A failed write turns health NOT_SERVING at once, not a period later.
    observed_->set_on_change([h = health_.get()] { h->Poke(); });
  }
  if (metrics_ != nullptr) {
    TOPOMAP_RETURN_IF_ERROR(metrics_->Listen(options_.metrics_listen));
    // Not "(port N)": that names the gRPC port in the log.
    const std::string& m = options_.metrics_listen;
    logger_->info("metrics at http://{}:{}/metrics", m.substr(0, m.rfind(':')),
                  metrics_->port());
  }
  if (!options_.http_listen.empty()) {
    web::HttpFrontOptions http;
    http.listen = options_.http_listen;
    TOPOMAP_ASSIGN_OR_RETURN(http_, web::HttpFront::Start(http, ctx_));
    const std::string& h = options_.http_listen;
    logger_->info("operator page at http://{}:{}/{}", h.substr(0, h.rfind(':')),
                  http_->port(),
                  authorizer_.enabled() ? " (read token required)" : "");
  }
  if (options_.reflection)
    grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  TOPOMAP_ASSIGN_OR_RETURN(auto creds, Credentials(options_));
  grpc::ServerBuilder builder;
  if (!options_.reflection) {
    builder.SetOption(
        std::make_unique<WithoutPlugin>("proto_server_reflection"));
  }
  builder.AddListeningPort(options_.listen, creds, &port_);
  // gRPC sets SO_REUSEPORT by default on Linux: a second topomapd on the
  // same port then binds too and takes part of the traffic to an empty
  // server. Off, the second one fails to start (issue 14 item 10).
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  if (options_.keepalive_seconds > 0) {
    // Pings idle connections; a client that does not answer within 20 s
    // is gone, and its calls (and their threads) end.
    builder.AddChannelArgument(
        GRPC_ARG_KEEPALIVE_TIME_MS,
        static_cast<int>(options_.keepalive_seconds * 1000));
    builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 20000);
    builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
    builder.AddChannelArgument(GRPC_ARG_HTTP2_MAX_PINGS_WITHOUT_DATA, 0);
  }
  builder.SetMaxReceiveMessageSize(
      static_cast<int>(options_.max_message_bytes));
  builder.SetMaxSendMessageSize(static_cast<int>(options_.max_message_bytes));
  grpc::ResourceQuota quota("topomapd");
  quota.SetMaxThreads(options_.threads);
  builder.SetResourceQuota(quota);
  std::vector<
      std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>>
      interceptors;
  interceptors.push_back(calls_.InterceptorFactory());
  if (metrics_ != nullptr) {
    interceptors.push_back(RpcMetricsInterceptorFactory(metrics_.get()));
  }
  builder.experimental().SetInterceptorCreators(std::move(interceptors));
  builder.RegisterService(map_service_.get());
  builder.RegisterService(mapping_service_.get());
  builder.RegisterService(navigation_service_.get());
  builder.RegisterService(inspection_service_.get());
  builder.RegisterService(backup_service_.get());
  builder.RegisterService(health_service_.get());
  // How long an idle rpc thread waits for work before looking again. At
  // shutdown a thread whose call just ended waits this long once more
  // before it can exit: gRPC's 10 s default added up to 10 s to every
  // stop with a call in flight (shutdown_test).
  builder.SetSyncServerOption(
      grpc::ServerBuilder::SyncServerOption::CQ_TIMEOUT_MSEC, 200);
  server_ = builder.BuildAndStart();
  if (server_ == nullptr || port_ == 0) {
    return absl::UnavailableError(absl::StrCat(
        "cannot listen on ", options_.listen,
        ": the address is in use (is another topomapd running on this "
        "port?) or not an address of this machine"));
  }
  if (options_.stream_idle_seconds > 0) {
    const auto idle = std::chrono::milliseconds(
        static_cast<int64_t>(options_.stream_idle_seconds * 1000));
    idle_reaper_ = std::thread([this, idle] {
      std::unique_lock lock(reaper_mu_);
      while (!reaper_cv_.wait_for(lock, std::chrono::seconds(1),
                                  [this] { return reaper_stop_; })) {
        if (int n = streams_.CancelIdle(idle); n > 0) {
          logger_->warn("cancelled {} IngestStream(s) idle for {} s", n,
                        options_.stream_idle_seconds);
        }
      }
    });
  }
  logger_->info("listening on {} (port {}){}{}", options_.listen, port_,
                authorizer_.enabled() ? ", tokens required" : "",
                options_.tls_cert.empty() ? "" : ", TLS");
  return absl::OkStatus();
}

void TopomapServer::MakeMetrics() {
  if (options_.metrics_listen.empty()) return;
  MetricsSources sources;
  // Read only by scrapes, which begin with Listen, once all of these exist.
  sources.engine = [this] { return engine_.get(); };
  sources.open_streams = [this] { return stream_limiter_->open(); };
  sources.watchers = [this] { return hub_->WatcherCount(); };
  if (store_ != nullptr && !options_.DbIsPostgres()) {
    sources.db_path = options_.db;
  }
  metrics_ = std::make_unique<ServerMetrics>(std::move(sources));
}

void TopomapServer::Shutdown() {
  if (shut_down_) return;
  shut_down_ = true;
  if (idle_reaper_.joinable()) {
    {
      std::lock_guard lock(reaper_mu_);
      reaper_stop_ = true;
    }
    reaper_cv_.notify_all();
    idle_reaper_.join();
  }
  // The page's event streams end within 200 ms; nothing of the page is
  // acknowledged work, so it goes first.
  if (http_ != nullptr) http_->Stop();
  if (server_ != nullptr) {
    logger_->info("shutting down: draining calls (up to {} s)",
                  options_.drain_seconds);
    // Long-lived streams would otherwise hold the drain for its whole
    // deadline: health watchers (told NOT_SERVING, then ended), map
    // watchers (closed), and vehicles' ingest streams idle between frames
    // (cancelled; one busy with a frame ends after that frame's ack).
    if (health_ != nullptr) health_->Stop();
    hub_->Shutdown();
    streams_.Shutdown();
    const auto deadline = std::chrono::system_clock::now() +
                          std::chrono::milliseconds(static_cast<int64_t>(
                              options_.drain_seconds * 1000));
    // grpc::Server::Shutdown refuses new calls at once, cancels those left
    // at the deadline, and returns only when every client connection has
    // closed. An idle client (a console between changes, any open channel)
    // answers the GOAWAY only on its gRPC's backup poll, 5 s by default and
    // twice over, so a stop took ~10 s with nothing left to drain. Hence:
    // once no handler runs, disconnect whoever is still connected.
    std::mutex mu;
    std::condition_variable cv;
    bool stopped = false;
    std::thread stopper([&] {
      server_->Shutdown(deadline);
      std::lock_guard lock(mu);
      stopped = true;
      cv.notify_all();
    });
    // Idle for five rounds (>= 0.5 s) first, so that the last responses
    // are read by their clients before the connections go.
    int idle_rounds = 0;
    while (true) {
      {
        std::unique_lock lock(mu);
        if (cv.wait_for(lock, std::chrono::milliseconds(100),
                        [&] { return stopped; })) {
          break;
        }
      }
      idle_rounds =
          calls_.WaitIdle(std::chrono::milliseconds(100)) ? idle_rounds + 1 : 0;
      // Repeated: a connection may arrive before gRPC stops listening.
      if (idle_rounds >= 5) grpc_server_cancel_all_calls(server_->c_server());
    }
    stopper.join();
    server_->Wait();
  }
  if (engine_ != nullptr && store_ != nullptr) {
    if (absl::Status s = engine_->CheckpointAll(); !s.ok()) {
      logger_->error("checkpoint at shutdown failed: {}", s.ToString());
    }
  }
  // A replica hands its maps over now rather than at the leases' expiry
  // (after the checkpoint: the next holder replays less).
  if (ownership_ != nullptr) ownership_->Stop();
  // The health probe reads the store: it stops before the store closes
  // (also when Init failed before the server started).
  if (health_ != nullptr) health_->Stop();
  // The metrics' scrapes and the summary read the engine: both go first.
  metrics_.reset();
  http_.reset();
  summary_.reset();
  ownership_.reset();
  engine_.reset();
  observed_ = nullptr;
  store_.reset();  // closes the database
  logger_->info("stopped");
}

}  // namespace topomap::server
