#include "server/map_service.h"

#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"
#include "server/call_scope.h"
#include "server/map_ownership.h"

namespace topomap::server {
grpc::Status MapService::CreateMap(grpc::ServerContext* context,
                                   const v1::CreateMapRequest* request,
                                   v1::CreateMapResponse* response) {
  CallScope call(ctx_, context, "CreateMap", Access::kWrite);
  call.set_map(request->map_id());
  call.set_creates_map();
  auto run = [&]() -> absl::Status {
    TOPOMAP_RETURN_IF_ERROR(call.Begin());
    TOPOMAP_ASSIGN_OR_RETURN(
        engine::MapOptions options,
        MapOptionsFromProto(request->options(), ctx_.limits));
    // Bounded before anything is converted.
    const int max_sensors = ctx_.engine->options().max_sensors_per_map;
    if (request->sensors_size() > max_sensors) {
      return absl::InvalidArgumentError(
          absl::StrCat("sensors: ", request->sensors_size(),
                       " given; a map has at most ", max_sensors));
    }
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
    // One transaction: a crash leaves all of the map or nothing.
    auto create = [&] { return ctx_.engine->CreateMap(id, options, sensors); };
    // A replica creates the map under its lease (map_ownership.h).
    TOPOMAP_RETURN_IF_ERROR(ctx_.ownership != nullptr
                                ? ctx_.ownership->Create(id, create)
                                : create());
    // Replaces what a map of this id deleted meanwhile may have left.
    if (ctx_.frames != nullptr) ctx_.frames->Put(id, options.api_frame);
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
    // A replica lists the shared catalog, not only the maps it serves.
    std::vector<MapId> ids;
    if (ctx_.ownership != nullptr) {
      TOPOMAP_ASSIGN_OR_RETURN(ids, ctx_.ownership->Catalog());
    } else {
      ids = ctx_.engine->ListMaps();
    }
    for (const MapId& id : ids) response->add_map_ids(id.value());
    for (const auto& [id, why] : ctx_.engine->UnavailableMaps()) {
      v1::UnavailableMap* u = response->add_unavailable_maps();
      u->set_map_id(id.value());
      u->set_reason(absl::StrCat(absl::StatusCodeToString(why.code()), ": ",
                                 why.message()));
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
    const MapId id(request->map_id());
    TOPOMAP_RETURN_IF_ERROR(ctx_.engine->DeleteMap(id));
    if (ctx_.frames != nullptr) ctx_.frames->Forget(id);
    if (ctx_.ownership != nullptr) ctx_.ownership->Deleted(id);
    ctx_.hub->CloseMap(id);
    if (ctx_.on_maps_changed) ctx_.on_maps_changed();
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
    TOPOMAP_ASSIGN_OR_RETURN(engine::SensorConfig c,
                             SensorFromProto(request->sensor()));
    TOPOMAP_RETURN_IF_ERROR(call.Live());
    return ctx_.engine->AddSensor(MapId(request->map_id()), c);
  };
  return call.Finish(run());
}

}  // namespace topomap::server
