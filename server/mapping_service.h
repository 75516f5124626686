#ifndef TOPOMAP_SERVER_MAPPING_SERVICE_H_
#define TOPOMAP_SERVER_MAPPING_SERVICE_H_

#include "server/service_context.h"
#include "topomap/v1/topomap.grpc.pb.h"

namespace topomap::server {

// topomap.v1.MappingService. Each frame: token, conversion (the image gate
// and descriptor checks run here, before any decode), the deadline check,
// one slot of the in-flight limit, MapEngine::Ingest (which answers after
// the store committed), the result. Thread-safe.
class MappingService final : public v1::MappingService::Service {
 public:
  explicit MappingService(const ServiceContext& ctx) : ctx_(ctx) {}

  grpc::Status IngestFrame(grpc::ServerContext* context,
                           const v1::IngestFrameRequest* request,
                           v1::IngestFrameResponse* response) override;
  // Frames are processed one at a time in arrival order, so the acks come
  // back in the order the frames were sent. At shutdown an idle stream is
  // cancelled and a busy one ends UNAVAILABLE after its frame's ack
  // (OpenStreams).
  grpc::Status IngestStream(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<v1::IngestAck, v1::IngestFrameRequest>* stream)
      override;

 private:
  absl::Status IngestOne(grpc::ServerContext* context, const char* method,
                         const v1::IngestFrameRequest& request,
                         v1::IngestResult* out);

  const ServiceContext& ctx_;
};

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_MAPPING_SERVICE_H_
