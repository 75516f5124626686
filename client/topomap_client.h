#ifndef TOPOMAP_CLIENT_TOPOMAP_CLIENT_H_
#define TOPOMAP_CLIENT_TOPOMAP_CLIENT_H_

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "client/ingest_stream.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "topomap/v1/topomap.grpc.pb.h"

namespace topomap::client {

namespace v1 = ::topomap::v1;

// Metadata every map-scoped call carries (the map's id), so that a front
// door of several replicas (nginx's `hash $http_topomap_map consistent`,
// docs/SCALING.md) routes all calls of one map to the replica serving it.
inline constexpr char kMapMetadataKey[] = "topomap-map";

struct ClientOptions {
  // HOST:PORT of topomapd.
  std::string server = "127.0.0.1:50051";
  // Bearer token sent as `authorization` metadata; empty = none.
  std::string token;
  // PEM file of the CA that signed the server's certificate; empty = an
  // insecure (plaintext) channel.
  std::string tls_ca_file;
  // PEM certificate chain and private key this client presents to a server
  // that requires client certificates (mutual TLS, topomapd
  // --tls-client-ca). Both or neither; they need tls_ca_file.
  std::string tls_cert_file;
  std::string tls_key_file;
  // The name the server's certificate must carry when it differs from
  // the host part of `server` (e.g. a health check on 127.0.0.1 of a
  // server whose certificate names `server`); empty = that host. Needs
  // tls_ca_file.
  std::string tls_server_name;
  // Deadline of each attempt of a unary call (and of a whole GetMapGraph or
  // DownloadBackup stream). > 0.
  std::chrono::milliseconds deadline{30000};
  // UNAVAILABLE is retried this many times (>= 0), waiting initial_backoff,
  // then twice as long each time.
  int max_retries = 4;
  std::chrono::milliseconds initial_backoff{100};

  absl::Status Validate() const;
};

// Everything GetMapGraph returned, all pages merged.
struct MapGraph {
  std::vector<v1::PlaceMsg> places;
  std::vector<v1::PlaceEdgeMsg> edges;
  std::vector<v1::GcsNodeMsg> nodes;
  std::vector<v1::VehicleTrack> vehicles;
};

// Cancels a running Watch from another thread (e.g. a signal watcher).
// Thread-safe.
class WatchCancellation {
 public:
  void Cancel();
  bool cancelled() const;

 private:
  friend class TopomapClient;
  // Returns false when already cancelled.
  bool Attach(grpc::ClientContext* ctx);
  void Detach();
  mutable std::mutex mu_;
  grpc::ClientContext* ctx_ = nullptr;
  bool cancelled_ = false;
};

// A typed client of every topomapd service. Errors come back as values:
// the gRPC code unchanged as an absl::StatusCode, with the server's
// message. Every call carries a deadline (Watch excepted: it runs until
// cancelled); UNAVAILABLE is retried with exponential backoff, which is
// safe for ingest because the server answers an already ingested sequence
// with its stored result (duplicate = true).
//
// Thread-safe: one client may be shared by many threads (gRPC stubs are).
class TopomapClient {
 public:
  // InvalidArgument for bad options, NotFound if a TLS file (CA,
  // certificate, key) cannot be read. Does not connect (channels connect
  // lazily), so a server that rejects the certificate shows up as
  // UNAVAILABLE on the first call.
  static absl::StatusOr<std::unique_ptr<TopomapClient>> Create(
      const ClientOptions& options);

  // -- maps and sensors
  absl::StatusOr<std::vector<std::string>> ListMaps();
  absl::StatusOr<v1::MapDescription> CreateMap(
      const v1::CreateMapRequest& request);
  absl::StatusOr<v1::MapDescription> DescribeMap(const std::string& map_id);
  absl::Status DeleteMap(const std::string& map_id);
  absl::Status AddSensor(const std::string& map_id,
                         const v1::SensorSpec& sensor);

  // -- mapping. `sequence` >= 0, strictly increasing per vehicle.
  absl::StatusOr<v1::IngestResult> IngestFrame(const std::string& map_id,
                                               const v1::Frame& frame);
  // One encoded JPEG/PNG of a camera sensor.
  absl::StatusOr<v1::IngestResult> IngestImage(const std::string& map_id,
                                               const std::string& vehicle_id,
                                               int64_t sequence,
                                               const std::string& sensor_id,
                                               std::string image_bytes,
                                               int64_t timestamp_us = 0);
  // Ready-made descriptors of one sensor.
  absl::StatusOr<v1::IngestResult> IngestDescriptors(
      const std::string& map_id, const std::string& vehicle_id,
      int64_t sequence, const std::string& sensor_id,
      const v1::PackedDescriptors& descriptors, int64_t timestamp_us = 0);
  // A MappingService.IngestStream into `map_id` with per-frame acks, a
  // bounded window of frames in flight, and reconnection with resending of
  // what was not acknowledged (client/ingest_stream.h has the contract).
  // Carries this client's token; its deadline and retries are `options`'
  // own, not ClientOptions'. InvalidArgument for bad options. The stream
  // shares this client's channel and may outlive the client.
  absl::StatusOr<std::unique_ptr<IngestStream>> OpenIngestStream(
      const std::string& map_id, const IngestStreamOptions& options,
      IngestStream::AckCallback on_ack);

  // -- navigation
  absl::StatusOr<v1::LocalizeResponse> LocalizeImage(
      const std::string& map_id, const std::string& sensor_id,
      std::string image_bytes);
  absl::StatusOr<v1::LocalizeResponse> Localize(
      const v1::LocalizeRequest& request);
  absl::StatusOr<v1::PlanPathResponse> PlanPath(
      const v1::PlanPathRequest& request);

  // -- inspection
  // Reads every page (of `page_size` items) into one MapGraph.
  absl::StatusOr<MapGraph> GetMapGraph(const std::string& map_id,
                                       bool include_trajectories = true,
                                       int page_size = 1000);
  // Calls `on_change` for every change until it returns false, `cancel`
  // is cancelled (both end OK), the map is deleted (OK, after the
  // map_deleted change was delivered) or the stream fails (its status).
  // `on_change` runs on the calling thread. Not retried.
  absl::Status Watch(const std::string& map_id,
                     const std::function<bool(const v1::MapChange&)>& on_change,
                     WatchCancellation* cancel = nullptr);

  // -- backup
  // A snapshot written as file `name` in the server's --backup-dir; its
  // size.
  absl::StatusOr<int64_t> BackupOnServer(const std::string& map_id,
                                         const std::string& name);
  // A snapshot streamed into the local file `local_path`; its size.
  absl::StatusOr<int64_t> DownloadBackup(const std::string& map_id,
                                         const std::string& local_path);

  // grpc.health.v1 Check of `service` ("" = the whole server): the
  // HealthCheckResponse::ServingStatus value, or the call's error.
  absl::StatusOr<grpc::health::v1::HealthCheckResponse::ServingStatus> Health(
      const std::string& service = "");

  const ClientOptions& options() const { return options_; }

 private:
  TopomapClient(ClientOptions options, std::shared_ptr<grpc::Channel> channel);

  // With the deadline, the token and, for a call on one map, its id as
  // kMapMetadataKey.
  std::unique_ptr<grpc::ClientContext> NewContext(
      const std::string& map_id = "") const;
  // Runs `attempt` (one rpc on a fresh context) with the retry policy.
  absl::Status WithRetries(
      const std::function<grpc::Status(grpc::ClientContext*)>& attempt,
      const std::string& map_id = "") const;

  ClientOptions options_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::MapService::Stub> maps_;
  std::unique_ptr<v1::MappingService::Stub> mapping_;
  std::unique_ptr<v1::NavigationService::Stub> navigation_;
  std::unique_ptr<v1::InspectionService::Stub> inspection_;
  std::unique_ptr<v1::BackupService::Stub> backup_;
  std::unique_ptr<grpc::health::v1::Health::Stub> health_;
};

// grpc::Status -> absl::Status (same code, same message).
absl::Status FromGrpc(const grpc::Status& status);

}  // namespace topomap::client

#endif  // TOPOMAP_CLIENT_TOPOMAP_CLIENT_H_
