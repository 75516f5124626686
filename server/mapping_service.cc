#include "server/mapping_service.h"

#include "core/common/status_macros.h"
#include "server/call_scope.h"
#include "server/status_conversion.h"

namespace topomap::server {

absl::Status MappingService::IngestOne(grpc::ServerContext* context,
                                       const char* method,
                                       const v1::IngestFrameRequest& request,
                                       v1::IngestResult* out) {
  CallScope call(ctx_, context, method, Access::kWrite);
  call.set_map(request.map_id());
  call.set_vehicle(request.frame().vehicle_id());
  auto run = [&]() -> absl::Status {
    TOPOMAP_RETURN_IF_ERROR(call.Begin());
    TOPOMAP_ASSIGN_OR_RETURN(
        engine::FrameInput frame,
        FrameFromProto(request.map_id(), request.frame(), ctx_.limits));
    if (!ctx_.ingest_limiter->TryAcquire()) {
      return absl::ResourceExhaustedError(
          "too many frames in flight; retry later");
    }
    struct Release {
      InflightLimiter* l;
      ~Release() { l->Release(); }
    } release{ctx_.ingest_limiter};
    // Checked as late as possible: past this point the frame commits.
    TOPOMAP_RETURN_IF_ERROR(call.Live());
    engine::FrameChanges changes;
    TOPOMAP_ASSIGN_OR_RETURN(engine::IngestResult result,
                             ctx_.engine->Ingest(frame, &changes));
    if (!ctx_.engine_publishes && !result.duplicate &&
        ctx_.hub->HasWatchers(frame.map)) {
      ctx_.hub->Publish(
          frame.map, ChangeToProto(frame.map, frame.vehicle, result, changes));
    }
    IngestResultToProto(result, out);
    return absl::OkStatus();
  };
  absl::Status status = run();
  call.Finish(status);
  return status;
}

grpc::Status MappingService::IngestFrame(grpc::ServerContext* context,
                                         const v1::IngestFrameRequest* request,
                                         v1::IngestFrameResponse* response) {
  // IngestOne logs the call; this only converts.
  absl::Status s =
      IngestOne(context, "IngestFrame", *request, response->mutable_result());
  return ToGrpcStatus(s);
}

grpc::Status MappingService::IngestStream(
    grpc::ServerContext* context,
    grpc::ServerReaderWriter<v1::IngestAck, v1::IngestFrameRequest>* stream) {
  // The vehicle resends what was not acknowledged once the server is back.
  const grpc::Status stopping(
      grpc::StatusCode::UNAVAILABLE,
      "server shutting down; resend unacknowledged frames when it is back");
  std::unique_ptr<OpenStreams::Handle> open;
  if (ctx_.streams != nullptr) {
    open = ctx_.streams->Open(context);
    if (open == nullptr) return stopping;
  }
  v1::IngestFrameRequest request;
  while (stream->Read(&request)) {
    if (open != nullptr && !open->Busy()) return stopping;
    v1::IngestAck ack;
    ack.set_sequence(request.frame().sequence());
    absl::Status s =
        IngestOne(context, "IngestStream", request, ack.mutable_result());
    // Whole-stream failures end the stream; a bad frame only gets its ack.
    if (s.code() == absl::StatusCode::kUnauthenticated ||
        s.code() == absl::StatusCode::kPermissionDenied ||
        s.code() == absl::StatusCode::kCancelled ||
        s.code() == absl::StatusCode::kDeadlineExceeded) {
      return ToGrpcStatus(s);
    }
    if (!s.ok()) {
      ack.clear_result();
      ack.set_code(static_cast<int>(s.code()));
      ack.set_message(std::string(s.message()));
    }
    if (!stream->Write(ack)) {
      return grpc::Status(grpc::StatusCode::CANCELLED, "client went away");
    }
    if (open != nullptr && !open->Idle()) return stopping;
  }
  // Read() also ends when shutdown cancelled this idle stream; the client
  // then sees CANCELLED.
  return grpc::Status::OK;
}

}  // namespace topomap::server
