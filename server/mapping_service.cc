#include "server/mapping_service.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <thread>

#include "core/common/status_macros.h"
#include "server/call_scope.h"
#include "server/status_conversion.h"
#include "server/timed_store.h"

namespace topomap::server {
namespace {

// Frames read ahead of the one being applied, per stream: one is enough to
// keep a second core on SIFT, and bounds a stream's memory.
constexpr int kReadAhead = 1;

// Statuses that end the whole stream rather than one frame's ack.
bool EndsStream(const absl::Status& s) {
  return s.code() == absl::StatusCode::kUnauthenticated ||
         s.code() == absl::StatusCode::kPermissionDenied ||
         s.code() == absl::StatusCode::kCancelled ||
         s.code() == absl::StatusCode::kDeadlineExceeded;
}

double SecondsSince(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t)
      .count();
}

absl::Status Busy() {
  return absl::ResourceExhaustedError("too many frames in flight; retry later");
}

}  // namespace

std::unique_ptr<PendingFrame> MappingService::Prepare(
    grpc::ServerContext* context, const char* method,
    const v1::IngestFrameRequest& request,
    const std::function<bool()>& enter) const {
  auto frame = std::make_unique<PendingFrame>();
  frame->call =
      std::make_unique<CallScope>(ctx_, context, method, Access::kWrite);
  frame->call->set_map(request.map_id());
  frame->call->set_vehicle(request.frame().vehicle_id());
  frame->call->set_quiet_success();
  frame->sequence = request.frame().sequence();
  frame->status = [&]() -> absl::Status {
    TOPOMAP_RETURN_IF_ERROR(frame->call->Begin());
    // The frame's own checks answer first, then an unknown map (NotFound),
    // as when only the engine looked the map up.
    const absl::StatusOr<engine::ApiFrame> world =
        FrameOf(ctx_, MapId(request.map_id()));
    frame->world = world.value_or(engine::ApiFrame::kImage);
    TOPOMAP_ASSIGN_OR_RETURN(engine::FrameInput input,
                             FrameFromProto(request.map_id(), request.frame(),
                                            frame->world, ctx_.limits));
    TOPOMAP_RETURN_IF_ERROR(world.status());
    if (!enter()) return Busy();
    frame->entered = true;
    const auto start = std::chrono::steady_clock::now();
    TOPOMAP_ASSIGN_OR_RETURN(engine::MapEngine::PreparedFrame prepared,
                             ctx_.engine->Prepare(std::move(input)));
    if (ctx_.metrics != nullptr) {
      ctx_.metrics->ObserveStage(MapId(request.map_id()), "perception",
                                 SecondsSince(start));
    }
    frame->prepared.emplace(std::move(prepared));
    return absl::OkStatus();
  }();
  return frame;
}

absl::Status MappingService::Commit(PendingFrame& frame,
                                    v1::IngestResult* out) const {
  CallScope& call = *frame.call;
  auto run = [&]() -> absl::Status {
    TOPOMAP_RETURN_IF_ERROR(frame.status);
    TOPOMAP_RETURN_IF_ERROR(call.Live());
    // Asked again under the map's lock: a frame that waited there past its
    // deadline is not applied. Watchers hear of the change from the
    // engine's listener (TopomapServer).
    const MapId map = frame.prepared->frame().map;
    TimedStore::TakeThreadCommitSeconds();  // this frame's only
    const auto start = std::chrono::steady_clock::now();
    TOPOMAP_ASSIGN_OR_RETURN(
        engine::IngestResult result,
        ctx_.engine->Commit(*std::move(frame.prepared), nullptr,
                            [&call] { return call.Live(); }));
    if (ctx_.metrics != nullptr && !result.duplicate) {
      const double total = SecondsSince(start);
      const double store = TimedStore::TakeThreadCommitSeconds();
      ctx_.metrics->ObserveStage(map, "apply", std::max(0.0, total - store));
      ctx_.metrics->ObserveStage(map, "store", store);
    }
    IngestResultToProto(result, frame.world, out);
    return absl::OkStatus();
  };
  // A frame of a map that moved to another replica is acknowledged
  // Unavailable (resend it), in the stream too.
  absl::Status status = call.Explain(run());
  call.Finish(status);
  return status;
}

grpc::Status MappingService::IngestFrame(grpc::ServerContext* context,
                                         const v1::IngestFrameRequest* request,
                                         v1::IngestFrameResponse* response) {
  InflightLimiter* limiter = ctx_.ingest_limiter;
  std::unique_ptr<PendingFrame> frame =
      Prepare(context, "IngestFrame", *request,
              [limiter] { return limiter->TryAcquire(); });
  absl::Status s = Commit(*frame, response->mutable_result());
  if (frame->entered) limiter->Release();
  return ToGrpcStatus(s);
}

grpc::Status MappingService::IngestStream(
    grpc::ServerContext* context,
    grpc::ServerReaderWriter<v1::IngestAck, v1::IngestFrameRequest>* stream) {
  // The token is checked before the first Read, and the stream counted
  // against the caps: a client without a token, or one over its share,
  // never holds an rpc thread waiting for frames (issue 14 item 1). Each
  // frame is still checked on its own (its map and vehicle ids, the
  // token's access).
  CallScope open(ctx_, context, "IngestStream", Access::kWrite);
  std::unique_ptr<StreamLimiter::Slot> slot;
  if (absl::Status s = open.Begin(); !s.ok()) return open.Finish(s);
  if (absl::Status s = open.OpenStream(&slot); !s.ok()) return open.Finish(s);
  const grpc::Status done = RunStream(context, stream);
  open.Finish(absl::Status(static_cast<absl::StatusCode>(done.error_code()),
                           done.error_message()));
  return done;
}

grpc::Status MappingService::RunStream(
    grpc::ServerContext* context,
    grpc::ServerReaderWriter<v1::IngestAck, v1::IngestFrameRequest>* stream) {
  // The vehicle resends what was not acknowledged once the server is back.
  const absl::Status stopping = absl::UnavailableError(
      "server shutting down; resend unacknowledged frames when it is back");
  std::unique_ptr<OpenStreams::Handle> open;
  if (ctx_.streams != nullptr) {
    open = ctx_.streams->Open(context);
    if (open == nullptr) return ToGrpcStatus(stopping);
  }
  IngestQueue queue(ctx_.ingest_limiter, kReadAhead);

  // Reads and prepares; stops at the end of the stream, at shutdown, or
  // after a frame whose status ends the stream (that frame is still queued,
  // so the frames before it are acknowledged first).
  std::atomic<bool> reader_stopped{false};
  std::thread reader([&] {
    v1::IngestFrameRequest request;
    while (stream->Read(&request)) {
      if (open != nullptr && !open->Busy()) {
        reader_stopped = true;
        break;
      }
      std::unique_ptr<PendingFrame> frame = Prepare(
          context, "IngestStream", request, [&queue] { return queue.Enter(); });
      const bool last = EndsStream(frame->status);
      if (!queue.Push(frame, last)) {
        // The writer gave up on the stream: this frame is not applied.
        frame->call->Finish(absl::AbortedError(
            "the stream ended before this frame was applied; resend it"));
        break;
      }
      if (last) return;  // Push marked the queue done
    }
    queue.Done();
  });

  absl::Status end;
  bool stopped = false;
  while (std::unique_ptr<PendingFrame> frame = queue.Pop()) {
    v1::IngestAck ack;
    ack.set_sequence(frame->sequence);
    absl::Status s = Commit(*frame, ack.mutable_result());
    if (frame->entered) queue.Leave();
    if (EndsStream(s)) {
      end = s;
      break;
    }
    if (!s.ok()) {
      // A bad frame only gets its ack.
      ack.clear_result();
      ack.set_code(static_cast<int>(s.code()));
      ack.set_message(std::string(s.message()));
    }
    if (!stream->Write(ack)) {
      end = absl::CancelledError("client went away");
      break;
    }
    if (open != nullptr && !open->Idle()) {
      stopped = true;
      break;
    }
  }
  if (reader_stopped) stopped = true;  // the reader met the shutdown
  // Frames read ahead but not applied end unacknowledged; the vehicle
  // resends them.
  for (std::unique_ptr<PendingFrame>& left : queue.Abandon()) {
    left->call->Finish(end.ok() ? stopping : end);
    if (open != nullptr) open->Idle();
  }
  // Otherwise the reader may be blocked in Read() for a frame that will
  // never come (the client then sees CANCELLED).
  if (!reader_stopped && !queue.reader_done()) {
    context->TryCancel();
  }
  reader.join();
  if (!end.ok()) return ToGrpcStatus(end);
  if (stopped) return ToGrpcStatus(stopping);
  // Read() also ends when shutdown cancelled this idle stream; the client
  // then sees CANCELLED.
  return grpc::Status::OK;
}

}  // namespace topomap::server
