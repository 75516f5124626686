#include "server/topomap_server.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/resource_quota.h>
#include <grpcpp/security/server_credentials.h>
#include <grpcpp/server_builder.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"

#if TOPOMAP_HAVE_STORAGE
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
  storage::StoreOptions so;
  so.path = options_.db;
  TOPOMAP_ASSIGN_OR_RETURN(auto store, storage::SqliteStore::Open(so));
  storage::SqliteStore* sqlite = store.get();
  store_ = std::move(store);
  ctx_.backup_map = [sqlite](const MapId& id, const std::string& path) {
    return sqlite->BackupMap(id, path);
  };
#else
  logger_->warn("built without storage/: maps are kept in memory only");
#endif
  engine_ = std::make_unique<engine::MapEngine>(store_.get());
  hub_ = std::make_unique<WatchHub>(options_.watch_queue);
  limiter_ = std::make_unique<InflightLimiter>(options_.max_inflight_ingests);
  WatchHub* hub = hub_.get();
  engine_->SetListener([hub](const MapId& map, const VehicleId& vehicle,
                             const engine::IngestResult& result,
                             const engine::FrameChanges& changes) {
    // Under the map's write lock: only copy into the queues.
    if (!result.duplicate && hub->HasWatchers(map)) {
      hub->Publish(map, ChangeToProto(map, vehicle, result, changes));
    }
  });
  ctx_.engine_publishes = true;
  if (store_ != nullptr) {
    TOPOMAP_ASSIGN_OR_RETURN(engine::OpenSummary opened, engine_->Open());
    logger_->info(
        "loaded {} map(s) from {}, {} frame(s) replayed, {} mismatch(es)",
        opened.maps, options_.db, opened.frames_replayed,
        opened.replay_mismatches);
  }

  ctx_.engine = engine_.get();
  ctx_.hub = hub_.get();
  ctx_.authorizer = &authorizer_;
  ctx_.logger = logger_;
  ctx_.ingest_limiter = limiter_.get();
  ctx_.limits.image_gate.max_width = options_.max_image_width;
  ctx_.limits.image_gate.max_height = options_.max_image_height;
  ctx_.limits.image_gate.max_bytes = options_.max_message_bytes;
  ctx_.limits.max_descriptors_per_frame = options_.max_keypoints_per_frame;

  map_service_ = std::make_unique<MapService>(ctx_);
  mapping_service_ = std::make_unique<MappingService>(ctx_);
  navigation_service_ = std::make_unique<NavigationService>(ctx_);
  inspection_service_ = std::make_unique<InspectionService>(ctx_);
  backup_service_ = std::make_unique<BackupService>(
      ctx_, std::filesystem::absolute(options_.db).parent_path().string());

  grpc::EnableDefaultHealthCheckService(true);
  if (options_.reflection)
    grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  TOPOMAP_ASSIGN_OR_RETURN(auto creds, Credentials(options_));
  grpc::ServerBuilder builder;
  builder.AddListeningPort(options_.listen, creds, &port_);
  builder.SetMaxReceiveMessageSize(
      static_cast<int>(options_.max_message_bytes));
  builder.SetMaxSendMessageSize(static_cast<int>(options_.max_message_bytes));
  grpc::ResourceQuota quota("topomapd");
  quota.SetMaxThreads(options_.threads);
  builder.SetResourceQuota(quota);
  builder.RegisterService(map_service_.get());
  builder.RegisterService(mapping_service_.get());
  builder.RegisterService(navigation_service_.get());
  builder.RegisterService(inspection_service_.get());
  builder.RegisterService(backup_service_.get());
  server_ = builder.BuildAndStart();
  if (server_ == nullptr || port_ == 0) {
    return absl::UnavailableError(
        absl::StrCat("cannot listen on ", options_.listen));
  }
  health_ = std::make_unique<HealthMonitor>(
      server_->GetHealthCheckService(), options_.db,
      std::vector<std::string>{
          "topomap.v1.MapService", "topomap.v1.MappingService",
          "topomap.v1.NavigationService", "topomap.v1.InspectionService",
          "topomap.v1.BackupService"},
      logger_, std::chrono::milliseconds(1000));
  logger_->info("listening on {} (port {}){}{}", options_.listen, port_,
                authorizer_.enabled() ? ", tokens required" : "",
                options_.tls_cert.empty() ? "" : ", TLS");
  return absl::OkStatus();
}

void TopomapServer::Shutdown() {
  if (shut_down_) return;
  shut_down_ = true;
  if (server_ != nullptr) {
    logger_->info("shutting down: draining calls (up to {} s)",
                  options_.drain_seconds);
    if (health_ != nullptr) health_->Stop();
    // Watch streams would otherwise hold the drain for its whole deadline.
    hub_->Shutdown();
    server_->Shutdown(std::chrono::system_clock::now() +
                      std::chrono::milliseconds(
                          static_cast<int64_t>(options_.drain_seconds * 1000)));
    server_->Wait();
  }
  if (engine_ != nullptr && store_ != nullptr) {
    if (absl::Status s = engine_->CheckpointAll(); !s.ok()) {
      logger_->error("checkpoint at shutdown failed: {}", s.ToString());
    }
  }
  engine_.reset();
  store_.reset();  // closes the database
  logger_->info("stopped");
}

}  // namespace topomap::server
