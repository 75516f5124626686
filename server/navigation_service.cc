#include "server/navigation_service.h"

#include "core/common/status_macros.h"
#include "server/call_scope.h"

namespace topomap::server {

grpc::Status NavigationService::Localize(grpc::ServerContext* context,
                                         const v1::LocalizeRequest* request,
                                         v1::LocalizeResponse* response) {
  CallScope call(ctx_, context, "Localize", Access::kRead);
  call.set_map(request->map_id());
  auto run = [&]() -> absl::Status {
    TOPOMAP_RETURN_IF_ERROR(call.Begin());
    // The request's own checks answer before an unknown map (NotFound).
    const absl::StatusOr<engine::ApiFrame> world =
        FrameOf(ctx_, MapId(request->map_id()));
    const engine::ApiFrame frame = world.value_or(engine::ApiFrame::kImage);
    TOPOMAP_ASSIGN_OR_RETURN(engine::LocalizeRequest in,
                             LocalizeFromProto(*request, frame, ctx_.limits));
    TOPOMAP_RETURN_IF_ERROR(world.status());
    TOPOMAP_ASSIGN_OR_RETURN(engine::LocalizeResult r,
                             ctx_.engine->Localize(in));
    LocalizeResultToProto(r, frame, response);
    return absl::OkStatus();
  };
  return call.Finish(run());
}

grpc::Status NavigationService::PlanPath(grpc::ServerContext* context,
                                         const v1::PlanPathRequest* request,
                                         v1::PlanPathResponse* response) {
  CallScope call(ctx_, context, "PlanPath", Access::kRead);
  call.set_map(request->map_id());
  if (request->from().has_vehicle_id()) {
    call.set_vehicle(request->from().vehicle_id());
  }
  auto run = [&]() -> absl::Status {
    TOPOMAP_RETURN_IF_ERROR(call.Begin());
    // The request's own checks answer before an unknown map (NotFound).
    const absl::StatusOr<engine::ApiFrame> world =
        FrameOf(ctx_, MapId(request->map_id()));
    const engine::ApiFrame frame = world.value_or(engine::ApiFrame::kImage);
    TOPOMAP_ASSIGN_OR_RETURN(engine::PlanRequest in,
                             PlanFromProto(*request, frame, ctx_.limits));
    TOPOMAP_RETURN_IF_ERROR(world.status());
    TOPOMAP_ASSIGN_OR_RETURN(planning::PathResult path, ctx_.engine->Plan(in));
    PathToProto(path, frame, response);
    return absl::OkStatus();
  };
  return call.Finish(run());
}

}  // namespace topomap::server
