#ifndef TOPOMAP_SERVER_HEALTH_SERVICE_H_
#define TOPOMAP_SERVER_HEALTH_SERVICE_H_

#include <grpcpp/health_check_service_interface.h>

#include <condition_variable>
#include <cstdint>
#include <map>
#include <mutex>
#include <set>
#include <string>

#include "grpc/health/v1/health.grpc.pb.h"
#include "server/stream_limiter.h"

namespace topomap::server {

// The health name that is NOT_SERVING while a map of the database failed
// to load (ListMaps lists them); the rest of the server serves meanwhile.
inline constexpr char kMapLoadingHealth[] = "topomap.v1.MapLoading";

// grpc.health.v1.Health (gRPC's doc/health-checking.md), in place of
// gRPC's built-in service because that one keeps Watch streams open after
// its Shutdown(), so an idle load balancer held topomapd's shutdown for
// the whole --drain-seconds (shutdown_test). Here Shutdown() reports
// NOT_SERVING to every watcher and then ends their streams with
// UNAVAILABLE, before the server drains.
//
//   Check: the status of a registered name ("" is the whole server);
//     NOT_FOUND for any other name.
//   Watch: the current status at once (SERVICE_UNKNOWN for a name not
//     registered yet), then every change, until the client cancels or the
//     service shuts down.
//
// Thread-safe: gRPC's threads run Check/Watch while any thread sets
// statuses.
class HealthService final : public grpc::health::v1::Health::Service,
                            public grpc::HealthCheckServiceInterface {
 public:
  // `limiter` (may be null) caps the open Watch streams with the others;
  // it must outlive the service.
  explicit HealthService(StreamLimiter* limiter = nullptr);

  // HealthCheckServiceInterface. Registers `service` if new; ignored after
  // Shutdown().
  void SetServingStatus(const std::string& service, bool serving) override;
  // Every registered name, "" included, except pinned ones.
  void SetServingStatus(bool serving) override;
  // Sets `service` and keeps it out of SetServingStatus(bool): a status
  // of its own (e.g. "topomap.v1.MapLoading"), changed only by Pin again
  // or Shutdown().
  void Pin(const std::string& service, bool serving);
  // Every name NOT_SERVING for good; Watch streams get that and end.
  void Shutdown() override;

  grpc::Status Check(grpc::ServerContext* context,
                     const grpc::health::v1::HealthCheckRequest* request,
                     grpc::health::v1::HealthCheckResponse* response) override;
  grpc::Status Watch(grpc::ServerContext* context,
                     const grpc::health::v1::HealthCheckRequest* request,
                     grpc::ServerWriter<grpc::health::v1::HealthCheckResponse>*
                         writer) override;

 private:
  using Status = grpc::health::v1::HealthCheckResponse::ServingStatus;

  StreamLimiter* const limiter_;
  std::mutex mu_;
  std::condition_variable changed_;
  std::map<std::string, Status> statuses_;  // guarded by mu_
  std::set<std::string> pinned_;            // guarded by mu_
  uint64_t version_ = 0;                    // +1 per change, guarded by mu_
  bool shut_down_ = false;                  // guarded by mu_
};

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_HEALTH_SERVICE_H_
