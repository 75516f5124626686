#include "server/map_service.h"

#include "core/common/status_macros.h"
#include "server/call_scope.h"

namespace topomap::server {
namespace {

absl::Status CheckMapId(const std::string& id) {
  if (id.empty()) return absl::InvalidArgumentError("map_id: is empty");
  return absl::OkStatus();
}

}  // namespace

grpc::Status MapService::CreateMap(grpc::ServerContext* context,
                                   const v1::CreateMapRequest* request,
                                   v1::CreateMapResponse* response) {
  CallScope call(ctx_, context, "CreateMap", Access::kWrite);
  call.set_map(request->map_id());
  auto run = [&]() -> absl::Status {
    TOPOMAP_RETURN_IF_ERROR(call.Begin());
    TOPOMAP_RETURN_IF_ERROR(CheckMapId(request->map_id()));
    TOPOMAP_ASSIGN_OR_RETURN(
        engine::MapOptions options,
        MapOptionsFromProto(request->options(), ctx_.limits));
    // Every sensor is checked before the map exists, so a bad one creates
    // nothing.
    std::vector<engine::SensorConfig> sensors;
    for (const v1::SensorSpec& s : request->sensors()) {
      TOPOMAP_ASSIGN_OR_RETURN(engine::SensorConfig c, SensorFromProto(s));
      for (const auto& other : sensors) {
        if (other.id == c.id) {
          return absl::InvalidArgumentError("sensors: duplicate sensor_id");
        }
      }
      sensors.push_back(std::move(c));
    }
    const MapId id(request->map_id());
    TOPOMAP_RETURN_IF_ERROR(call.Live());
    TOPOMAP_RETURN_IF_ERROR(ctx_.engine->CreateMap(id, options));
    for (const auto& c : sensors) {
      if (absl::Status s = ctx_.engine->AddSensor(id, c); !s.ok()) {
        // Leave no half-made map behind.
        ctx_.engine->DeleteMap(id).IgnoreError();
        return s;
      }
    }
    TOPOMAP_ASSIGN_OR_RETURN(engine::MapInfo info, ctx_.engine->Describe(id));
    MapInfoToProto(info, response->mutable_map());
    return absl::OkStatus();
  };
  return call.Finish(run());
}

grpc::Status MapService::ListMaps(grpc::ServerContext* context,
                                  const v1::ListMapsRequest* request,
                                  v1::ListMapsResponse* response) {
  CallScope call(ctx_, context, "ListMaps", Access::kRead);
  auto run = [&]() -> absl::Status {
    TOPOMAP_RETURN_IF_ERROR(call.Begin());
    for (const MapId& id : ctx_.engine->ListMaps()) {
      response->add_map_ids(id.value());
    }
    return absl::OkStatus();
  };
  return call.Finish(run());
}

grpc::Status MapService::DescribeMap(grpc::ServerContext* context,
                                     const v1::DescribeMapRequest* request,
                                     v1::MapDescription* response) {
  CallScope call(ctx_, context, "DescribeMap", Access::kRead);
  call.set_map(request->map_id());
  auto run = [&]() -> absl::Status {
    TOPOMAP_RETURN_IF_ERROR(call.Begin());
    TOPOMAP_RETURN_IF_ERROR(CheckMapId(request->map_id()));
    TOPOMAP_ASSIGN_OR_RETURN(engine::MapInfo info,
                             ctx_.engine->Describe(MapId(request->map_id())));
    MapInfoToProto(info, response);
    return absl::OkStatus();
  };
  return call.Finish(run());
}

grpc::Status MapService::DeleteMap(grpc::ServerContext* context,
                                   const v1::DeleteMapRequest* request,
                                   v1::DeleteMapResponse* response) {
  CallScope call(ctx_, context, "DeleteMap", Access::kWrite);
  call.set_map(request->map_id());
  auto run = [&]() -> absl::Status {
    TOPOMAP_RETURN_IF_ERROR(call.Begin());
    TOPOMAP_RETURN_IF_ERROR(CheckMapId(request->map_id()));
    const MapId id(request->map_id());
    TOPOMAP_RETURN_IF_ERROR(ctx_.engine->DeleteMap(id));
    ctx_.hub->CloseMap(id);
    return absl::OkStatus();
  };
  return call.Finish(run());
}

grpc::Status MapService::AddSensor(grpc::ServerContext* context,
                                   const v1::AddSensorRequest* request,
                                   v1::AddSensorResponse* response) {
  CallScope call(ctx_, context, "AddSensor", Access::kWrite);
  call.set_map(request->map_id());
  auto run = [&]() -> absl::Status {
    TOPOMAP_RETURN_IF_ERROR(call.Begin());
    TOPOMAP_RETURN_IF_ERROR(CheckMapId(request->map_id()));
    TOPOMAP_ASSIGN_OR_RETURN(engine::SensorConfig c,
                             SensorFromProto(request->sensor()));
    TOPOMAP_RETURN_IF_ERROR(call.Live());
    return ctx_.engine->AddSensor(MapId(request->map_id()), c);
  };
  return call.Finish(run());
}

}  // namespace topomap::server
