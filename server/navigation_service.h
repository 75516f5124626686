#ifndef TOPOMAP_SERVER_NAVIGATION_SERVICE_H_
#define TOPOMAP_SERVER_NAVIGATION_SERVICE_H_

#include "server/service_context.h"
#include "topomap/v1/topomap.grpc.pb.h"

namespace topomap::server {

// topomap.v1.NavigationService: read-only, served from the engine's
// consistent views while writes continue. Thread-safe.
class NavigationService final : public v1::NavigationService::Service {
 public:
  explicit NavigationService(const ServiceContext& ctx) : ctx_(ctx) {}

  grpc::Status Localize(grpc::ServerContext* context,
                        const v1::LocalizeRequest* request,
                        v1::LocalizeResponse* response) override;
  grpc::Status PlanPath(grpc::ServerContext* context,
                        const v1::PlanPathRequest* request,
                        v1::PlanPathResponse* response) override;

 private:
  const ServiceContext& ctx_;
};

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_NAVIGATION_SERVICE_H_
