#ifndef TOPOMAP_SERVER_MAP_SERVICE_H_
#define TOPOMAP_SERVER_MAP_SERVICE_H_

#include "server/service_context.h"
#include "topomap/v1/topomap.grpc.pb.h"

namespace topomap::server {

// topomap.v1.MapService: one small handler per rpc (validate, convert, one
// engine call, convert back). Thread-safe: gRPC calls it from many threads.
class MapService final : public v1::MapService::Service {
 public:
  explicit MapService(const ServiceContext& ctx) : ctx_(ctx) {}

  grpc::Status CreateMap(grpc::ServerContext* context,
                         const v1::CreateMapRequest* request,
                         v1::CreateMapResponse* response) override;
  grpc::Status ListMaps(grpc::ServerContext* context,
                        const v1::ListMapsRequest* request,
                        v1::ListMapsResponse* response) override;
  grpc::Status DescribeMap(grpc::ServerContext* context,
                           const v1::DescribeMapRequest* request,
                           v1::MapDescription* response) override;
  grpc::Status DeleteMap(grpc::ServerContext* context,
                         const v1::DeleteMapRequest* request,
                         v1::DeleteMapResponse* response) override;
  grpc::Status AddSensor(grpc::ServerContext* context,
                         const v1::AddSensorRequest* request,
                         v1::AddSensorResponse* response) override;

 private:
  const ServiceContext& ctx_;
};

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_MAP_SERVICE_H_
