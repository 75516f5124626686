#ifndef TOPOMAP_SERVER_INSPECTION_SERVICE_H_
#define TOPOMAP_SERVER_INSPECTION_SERVICE_H_

#include "server/service_context.h"
#include "topomap/v1/topomap.grpc.pb.h"

namespace topomap::server {

// topomap.v1.InspectionService. GetMapGraph copies the map under its shared
// lock once (a consistent view) and pages it out after releasing it;
// WatchMap relays the WatchHub's changes. Thread-safe.
class InspectionService final : public v1::InspectionService::Service {
 public:
  explicit InspectionService(const ServiceContext& ctx) : ctx_(ctx) {}

  grpc::Status GetMapGraph(
      grpc::ServerContext* context, const v1::GetMapGraphRequest* request,
      grpc::ServerWriter<v1::MapGraphPage>* writer) override;
  grpc::Status WatchMap(grpc::ServerContext* context,
                        const v1::WatchMapRequest* request,
                        grpc::ServerWriter<v1::MapChange>* writer) override;

 private:
  const ServiceContext& ctx_;
};

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_INSPECTION_SERVICE_H_
