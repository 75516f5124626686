#ifndef TOPOMAP_SERVER_CALL_SCOPE_H_
#define TOPOMAP_SERVER_CALL_SCOPE_H_

#include <grpcpp/server_context.h>

#include <chrono>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "server/service_context.h"
#include "server/token_authorizer.h"

namespace topomap::server {

// The common frame of one rpc: authorisation, the deadline check before the
// engine is called, the status conversion and the one log line (method,
// map, vehicle, status, duration; never payloads).
//
//   CallScope call(ctx_, context, "IngestFrame", Access::kWrite);
//   call.set_map(request->map_id());
//   if (auto s = call.Begin(); !s.ok()) return call.Finish(s);
//   ...
//   return call.Finish(status);
//
// One per call, used by the handler's thread only.
class CallScope {
 public:
  CallScope(const ServiceContext& ctx, grpc::ServerContext* context,
            std::string_view method, Access access);
  // Logs the call (with UNKNOWN if Finish was never called).
  ~CallScope();

  // The ids the call names, checked by Begin() (CheckId) and logged
  // escaped and cut (LogSafe).
  void set_map(std::string_view map);
  void set_vehicle(std::string_view vehicle);

  // The call creates the map given to set_map: Begin() does not ask a
  // replica's MapOwnership to serve it (MapService::CreateMap does).
  void set_creates_map() { creates_map_ = true; }

  // The token check, then the ids given to set_map and set_vehicle
  // (InvalidArgument), then Live(), then, on a replica, MapOwnership::Serve
  // of the map (Unavailable while another replica holds it).
  absl::Status Begin();
  // For a long-lived call, after Begin(): a slot of ServiceContext's
  // stream_limiter for this peer and token, kept in *slot for the call's
  // life; ResourceExhausted when a cap is reached. OK without a limiter.
  absl::Status OpenStream(std::unique_ptr<StreamLimiter::Slot>* slot);
  // Cancelled or DeadlineExceeded once the client gave up or the deadline
  // passed: the handler must then not call into the engine.
  absl::Status Live() const;
  // A call that succeeds is logged at debug, not info (one frame of an
  // ingest: IngestSummary says how ingest goes at info).
  void set_quiet_success() { quiet_success_ = true; }
  // On a replica, MapOwnership::Explain of the call's map: a call on a map
  // that moved away is Unavailable (retry). Otherwise `status`.
  absl::Status Explain(absl::Status status) const;
  // Records Explain(status) for the log line and converts it for gRPC.
  grpc::Status Finish(const absl::Status& status);

 private:
  const ServiceContext& ctx_;
  grpc::ServerContext* const context_;
  const std::string_view method_;
  const Access access_;
  const std::chrono::steady_clock::time_point start_;
  std::string map_, vehicle_;  // LogSafe'd
  std::string map_id_;         // as given, for MapOwnership
  bool creates_map_ = false;
  absl::Status ids_;  // the first bad id, if any
  absl::Status status_ = absl::UnknownError("handler did not finish");
  bool quiet_success_ = false;
};

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_CALL_SCOPE_H_
