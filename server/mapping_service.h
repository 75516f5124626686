#ifndef TOPOMAP_SERVER_MAPPING_SERVICE_H_
#define TOPOMAP_SERVER_MAPPING_SERVICE_H_

#include <functional>
#include <memory>

#include "server/ingest_queue.h"
#include "server/service_context.h"
#include "topomap/v1/topomap.grpc.pb.h"

namespace topomap::server {

// topomap.v1.MappingService. Each frame: token, conversion (the image gate
// and descriptor checks run here, before any decode), MapEngine::Prepare
// (decoding, SIFT), then MapEngine::Commit, which answers after the store
// committed. The deadline is checked before the perception and again under
// the map's lock just before the frame is applied, so a call that gave up
// commits nothing. Thread-safe.
class MappingService final : public v1::MappingService::Service {
 public:
  explicit MappingService(const ServiceContext& ctx) : ctx_(ctx) {}

  grpc::Status IngestFrame(grpc::ServerContext* context,
                           const v1::IngestFrameRequest* request,
                           v1::IngestFrameResponse* response) override;
  // A reader thread reads and prepares the next frames while this thread
  // commits and acknowledges, strictly in arrival order, so the acks come
  // back in the order the frames were sent. At shutdown an idle stream is
  // cancelled and a busy one ends after the ack of the frame being applied
  // (OpenStreams); frames read ahead but not applied are not acknowledged.
  grpc::Status IngestStream(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<v1::IngestAck, v1::IngestFrameRequest>* stream)
      override;

 private:
  // IngestStream once the token was checked and a stream slot taken.
  grpc::Status RunStream(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<v1::IngestAck, v1::IngestFrameRequest>* stream);
  // Authorisation, conversion, `enter` (false: the frame is refused with
  // RESOURCE_EXHAUSTED; true: it is in flight, PendingFrame::entered) and
  // the engine's Prepare.
  std::unique_ptr<PendingFrame> Prepare(
      grpc::ServerContext* context, const char* method,
      const v1::IngestFrameRequest& request,
      const std::function<bool()>& enter) const;
  // The engine's Commit (or the frame's earlier failure), the watchers'
  // change and the result; finishes the frame's log line.
  absl::Status Commit(PendingFrame& frame, v1::IngestResult* out) const;

  const ServiceContext& ctx_;
};

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_MAPPING_SERVICE_H_
