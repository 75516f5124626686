#include "client/topomap_client.h"

#include <fstream>
#include <sstream>
#include <thread>

#include "absl/strings/str_cat.h"

namespace topomap::client {
namespace {

// The contents of the PEM file `path`; `field` names the option in errors.
absl::StatusOr<std::string> ReadPem(const char* field,
                                    const std::string& path) {
  std::ifstream in(path);
  if (!in) {
    return absl::NotFoundError(absl::StrCat(field, ": cannot read ", path));
  }
  std::stringstream pem;
  pem << in.rdbuf();
  if (pem.str().find("-----BEGIN ") == std::string::npos) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": ", path, " is not a PEM file"));
  }
  return pem.str();
}

}  // namespace

absl::Status FromGrpc(const grpc::Status& status) {
  if (status.ok()) return absl::OkStatus();
  return absl::Status(static_cast<absl::StatusCode>(status.error_code()),
                      status.error_message());
}

absl::Status ClientOptions::Validate() const {
  if (server.empty()) return absl::InvalidArgumentError("server: empty");
  if (deadline.count() <= 0) {
    return absl::InvalidArgumentError("deadline: must be > 0");
  }
  if (max_retries < 0) {
    return absl::InvalidArgumentError("max_retries: must be >= 0");
  }
  if (initial_backoff.count() < 0) {
    return absl::InvalidArgumentError("initial_backoff: must be >= 0");
  }
  if (tls_cert_file.empty() != tls_key_file.empty()) {
    return absl::InvalidArgumentError(
        "tls_cert_file and tls_key_file: give both or neither");
  }
  if (!tls_server_name.empty() && tls_ca_file.empty()) {
    return absl::InvalidArgumentError(
        "tls_server_name: only means something with TLS; give tls_ca_file "
        "too");
  }
  if (!tls_cert_file.empty() && tls_ca_file.empty()) {
    return absl::InvalidArgumentError(
        "tls_cert_file: a client certificate needs TLS; give tls_ca_file "
        "(the CA of the server's certificate) too");
  }
  return absl::OkStatus();
}

void WatchCancellation::Cancel() {
  std::lock_guard<std::mutex> l(mu_);
  cancelled_ = true;
  if (ctx_ != nullptr) ctx_->TryCancel();
}

bool WatchCancellation::cancelled() const {
  std::lock_guard<std::mutex> l(mu_);
  return cancelled_;
}

bool WatchCancellation::Attach(grpc::ClientContext* ctx) {
  std::lock_guard<std::mutex> l(mu_);
  if (cancelled_) return false;
  ctx_ = ctx;
  return true;
}

void WatchCancellation::Detach() {
  std::lock_guard<std::mutex> l(mu_);
  ctx_ = nullptr;
}

absl::StatusOr<std::unique_ptr<TopomapClient>> TopomapClient::Create(
    const ClientOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  std::shared_ptr<grpc::ChannelCredentials> creds;
  if (options.tls_ca_file.empty()) {
    creds = grpc::InsecureChannelCredentials();
  } else {
    grpc::SslCredentialsOptions ssl;
    absl::StatusOr<std::string> ca =
        ReadPem("tls_ca_file", options.tls_ca_file);
    if (!ca.ok()) return ca.status();
    ssl.pem_root_certs = *std::move(ca);
    if (!options.tls_cert_file.empty()) {
      absl::StatusOr<std::string> cert =
          ReadPem("tls_cert_file", options.tls_cert_file);
      if (!cert.ok()) return cert.status();
      absl::StatusOr<std::string> key =
          ReadPem("tls_key_file", options.tls_key_file);
      if (!key.ok()) return key.status();
      ssl.pem_cert_chain = *std::move(cert);
      ssl.pem_private_key = *std::move(key);
    }
    creds = grpc::SslCredentials(ssl);
  }
  grpc::ChannelArguments args;
  // Map graphs and backups can be large; the server bounds what it sends.
  args.SetMaxReceiveMessageSize(64 << 20);
  args.SetMaxSendMessageSize(64 << 20);
  if (!options.tls_server_name.empty()) {
    args.SetSslTargetNameOverride(options.tls_server_name);
  }
  return std::unique_ptr<TopomapClient>(new TopomapClient(
      options, grpc::CreateCustomChannel(options.server, creds, args)));
}

TopomapClient::TopomapClient(ClientOptions options,
                             std::shared_ptr<grpc::Channel> channel)
    : options_(std::move(options)),
      channel_(std::move(channel)),
      maps_(v1::MapService::NewStub(channel_)),
      mapping_(v1::MappingService::NewStub(channel_)),
      navigation_(v1::NavigationService::NewStub(channel_)),
      inspection_(v1::InspectionService::NewStub(channel_)),
      backup_(v1::BackupService::NewStub(channel_)),
      health_(grpc::health::v1::Health::NewStub(channel_)) {}

std::unique_ptr<grpc::ClientContext> TopomapClient::NewContext(
    const std::string& map_id) const {
  auto ctx = std::make_unique<grpc::ClientContext>();
  ctx->set_deadline(std::chrono::system_clock::now() + options_.deadline);
  if (!options_.token.empty()) {
    ctx->AddMetadata("authorization", absl::StrCat("Bearer ", options_.token));
  }
  // The front door of several replicas routes on it (docs/SCALING.md).
  if (!map_id.empty()) ctx->AddMetadata(kMapMetadataKey, map_id);
  return ctx;
}

absl::Status TopomapClient::WithRetries(
    const std::function<grpc::Status(grpc::ClientContext*)>& attempt,
    const std::string& map_id) const {
  auto backoff = options_.initial_backoff;
  for (int i = 0;; ++i) {
    std::unique_ptr<grpc::ClientContext> ctx = NewContext(map_id);
    grpc::Status s = attempt(ctx.get());
    if (s.error_code() != grpc::StatusCode::UNAVAILABLE ||
        i >= options_.max_retries) {
      return FromGrpc(s);
    }
    std::this_thread::sleep_for(backoff);
    backoff *= 2;
  }
}

absl::StatusOr<std::vector<std::string>> TopomapClient::ListMaps() {
  v1::ListMapsResponse resp;
  absl::Status s = WithRetries([&](grpc::ClientContext* c) {
    return maps_->ListMaps(c, v1::ListMapsRequest(), &resp);
  });
  if (!s.ok()) return s;
  return std::vector<std::string>(resp.map_ids().begin(), resp.map_ids().end());
}

absl::StatusOr<v1::MapDescription> TopomapClient::CreateMap(
    const v1::CreateMapRequest& request) {
  v1::CreateMapResponse resp;
  absl::Status s = WithRetries(
      [&](grpc::ClientContext* c) {
        return maps_->CreateMap(c, request, &resp);
      },
      request.map_id());
  if (!s.ok()) return s;
  return resp.map();
}

absl::StatusOr<v1::MapDescription> TopomapClient::DescribeMap(
    const std::string& map_id) {
  v1::DescribeMapRequest req;
  req.set_map_id(map_id);
  v1::MapDescription resp;
  absl::Status s = WithRetries(
      [&](grpc::ClientContext* c) { return maps_->DescribeMap(c, req, &resp); },
      map_id);
  if (!s.ok()) return s;
  return resp;
}

absl::Status TopomapClient::DeleteMap(const std::string& map_id) {
  v1::DeleteMapRequest req;
  req.set_map_id(map_id);
  v1::DeleteMapResponse resp;
  return WithRetries(
      [&](grpc::ClientContext* c) { return maps_->DeleteMap(c, req, &resp); },
      map_id);
}

absl::Status TopomapClient::AddSensor(const std::string& map_id,
                                      const v1::SensorSpec& sensor) {
  v1::AddSensorRequest req;
  req.set_map_id(map_id);
  *req.mutable_sensor() = sensor;
  v1::AddSensorResponse resp;
  return WithRetries(
      [&](grpc::ClientContext* c) { return maps_->AddSensor(c, req, &resp); },
      map_id);
}

absl::StatusOr<v1::IngestResult> TopomapClient::IngestFrame(
    const std::string& map_id, const v1::Frame& frame) {
  v1::IngestFrameRequest req;
  req.set_map_id(map_id);
  *req.mutable_frame() = frame;
  v1::IngestFrameResponse resp;
  absl::Status s = WithRetries(
      [&](grpc::ClientContext* c) {
        return mapping_->IngestFrame(c, req, &resp);
      },
      map_id);
  if (!s.ok()) return s;
  return resp.result();
}

absl::StatusOr<v1::IngestResult> TopomapClient::IngestImage(
    const std::string& map_id, const std::string& vehicle_id, int64_t sequence,
    const std::string& sensor_id, std::string image_bytes,
    int64_t timestamp_us) {
  v1::Frame f;
  f.set_vehicle_id(vehicle_id);
  f.set_sequence(sequence);
  f.set_timestamp_us(timestamp_us);
  v1::Observation* o = f.add_observations();
  o->set_sensor_id(sensor_id);
  o->set_image(std::move(image_bytes));
  return IngestFrame(map_id, f);
}

absl::StatusOr<v1::IngestResult> TopomapClient::IngestDescriptors(
    const std::string& map_id, const std::string& vehicle_id, int64_t sequence,
    const std::string& sensor_id, const v1::PackedDescriptors& descriptors,
    int64_t timestamp_us) {
  v1::Frame f;
  f.set_vehicle_id(vehicle_id);
  f.set_sequence(sequence);
  f.set_timestamp_us(timestamp_us);
  v1::Observation* o = f.add_observations();
  o->set_sensor_id(sensor_id);
  *o->mutable_descriptors() = descriptors;
  return IngestFrame(map_id, f);
}

absl::StatusOr<std::unique_ptr<IngestStream>> TopomapClient::OpenIngestStream(
    const std::string& map_id, const IngestStreamOptions& options,
    IngestStream::AckCallback on_ack) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  std::vector<std::pair<std::string, std::string>> metadata;
  if (!options_.token.empty()) {
    metadata.emplace_back("authorization",
                          absl::StrCat("Bearer ", options_.token));
  }
  metadata.emplace_back(kMapMetadataKey, map_id);
  return std::make_unique<IngestStream>(channel_, map_id, std::move(metadata),
                                        options, std::move(on_ack));
}

absl::StatusOr<v1::LocalizeResponse> TopomapClient::LocalizeImage(
    const std::string& map_id, const std::string& sensor_id,
    std::string image_bytes) {
  v1::LocalizeRequest req;
  req.set_map_id(map_id);
  v1::Observation* o = req.add_observations();
  o->set_sensor_id(sensor_id);
  o->set_image(std::move(image_bytes));
  return Localize(req);
}

absl::StatusOr<v1::LocalizeResponse> TopomapClient::Localize(
    const v1::LocalizeRequest& request) {
  v1::LocalizeResponse resp;
  absl::Status s = WithRetries(
      [&](grpc::ClientContext* c) {
        return navigation_->Localize(c, request, &resp);
      },
      request.map_id());
  if (!s.ok()) return s;
  return resp;
}

absl::StatusOr<v1::PlanPathResponse> TopomapClient::PlanPath(
    const v1::PlanPathRequest& request) {
  v1::PlanPathResponse resp;
  absl::Status s = WithRetries(
      [&](grpc::ClientContext* c) {
        return navigation_->PlanPath(c, request, &resp);
      },
      request.map_id());
  if (!s.ok()) return s;
  return resp;
}

absl::StatusOr<MapGraph> TopomapClient::GetMapGraph(const std::string& map_id,
                                                    bool include_trajectories,
                                                    int page_size) {
  v1::GetMapGraphRequest req;
  req.set_map_id(map_id);
  req.set_page_size(page_size);
  req.set_include_trajectories(include_trajectories);
  MapGraph graph;
  // A retried stream starts over: the pages come from one consistent view
  // per call, so mixing two calls' pages could tear the graph.
  absl::Status s = WithRetries(
      [&](grpc::ClientContext* c) {
        graph = MapGraph();
        auto reader = inspection_->GetMapGraph(c, req);
        v1::MapGraphPage page;
        bool last = false;
        while (reader->Read(&page)) {
          for (auto& p : *page.mutable_places()) graph.places.push_back(p);
          for (auto& e : *page.mutable_edges()) graph.edges.push_back(e);
          for (auto& n : *page.mutable_nodes()) graph.nodes.push_back(n);
          for (auto& v : *page.mutable_vehicles()) graph.vehicles.push_back(v);
          last = last || page.last();
        }
        grpc::Status st = reader->Finish();
        if (st.ok() && !last) {
          return grpc::Status(grpc::StatusCode::DATA_LOSS,
                              "map graph stream ended without its last page");
        }
        return st;
      },
      map_id);
  if (!s.ok()) return s;
  return graph;
}

absl::Status TopomapClient::Watch(
    const std::string& map_id,
    const std::function<bool(const v1::MapChange&)>& on_change,
    WatchCancellation* cancel) {
  grpc::ClientContext ctx;
  if (!options_.token.empty()) {
    ctx.AddMetadata("authorization", absl::StrCat("Bearer ", options_.token));
  }
  ctx.AddMetadata(kMapMetadataKey, map_id);
  if (cancel != nullptr && !cancel->Attach(&ctx)) return absl::OkStatus();
  v1::WatchMapRequest req;
  req.set_map_id(map_id);
  auto reader = inspection_->WatchMap(&ctx, req);
  v1::MapChange change;
  bool stopped = false;
  while (reader->Read(&change)) {
    if (!on_change(change) || change.map_deleted()) {
      stopped = true;
      ctx.TryCancel();
      break;
    }
  }
  grpc::Status s = reader->Finish();
  const bool cancelled = cancel != nullptr && cancel->cancelled();
  if (cancel != nullptr) cancel->Detach();
  if (stopped || cancelled) return absl::OkStatus();
  return FromGrpc(s);
}

absl::StatusOr<int64_t> TopomapClient::BackupOnServer(const std::string& map_id,
                                                      const std::string& name) {
  v1::BackupMapRequest req;
  req.set_map_id(map_id);
  req.set_name(name);
  v1::BackupMapResponse resp;
  absl::Status s = WithRetries(
      [&](grpc::ClientContext* c) { return backup_->BackupMap(c, req, &resp); },
      map_id);
  if (!s.ok()) return s;
  return resp.bytes();
}

absl::StatusOr<int64_t> TopomapClient::DownloadBackup(
    const std::string& map_id, const std::string& local_path) {
  v1::DownloadBackupRequest req;
  req.set_map_id(map_id);
  int64_t written = 0;
  absl::Status s = WithRetries(
      [&](grpc::ClientContext* c) {
        std::ofstream out(local_path, std::ios::binary | std::ios::trunc);
        if (!out) {
          return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                              "cannot write " + local_path);
        }
        written = 0;
        auto reader = backup_->DownloadBackup(c, req);
        v1::BackupChunk chunk;
        while (reader->Read(&chunk)) {
          if (chunk.offset() != written) {
            return grpc::Status(grpc::StatusCode::DATA_LOSS,
                                "backup chunk out of order");
          }
          out.write(chunk.data().data(), chunk.data().size());
          written += chunk.data().size();
        }
        grpc::Status st = reader->Finish();
        out.close();
        if (st.ok() && !out) {
          return grpc::Status(grpc::StatusCode::INTERNAL,
                              "write failed: " + local_path);
        }
        return st;
      },
      map_id);
  if (!s.ok()) return s;
  return written;
}

absl::StatusOr<grpc::health::v1::HealthCheckResponse::ServingStatus>
TopomapClient::Health(const std::string& service) {
  grpc::health::v1::HealthCheckRequest req;
  req.set_service(service);
  grpc::health::v1::HealthCheckResponse resp;
  absl::Status s = WithRetries(
      [&](grpc::ClientContext* c) { return health_->Check(c, req, &resp); });
  if (!s.ok()) return s;
  return resp.status();
}

}  // namespace topomap::client
