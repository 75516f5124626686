// server/proto_conversion over every request that carries data into the
// engine: the first byte picks the message, the rest is parsed as it (what
// arrives off the wire after gRPC's own parse). Conversion gives a status,
// never crashes; what it accepts also passes the engine's own validation or
// is refused with a status (CreateMap, AddSensor on an in-memory engine,
// whose perception of frames and localisations runs with a small budget),
// and what the engine answers converts back to the response message. The
// requests that carry only a map id (DescribeMap, DeleteMap, GetMapGraph,
// WatchMap, BackupMap, DownloadBackup: CallScope checks the id with
// CheckId before anything else) are case 5, DescribeMap standing for them;
// IngestStream's messages are IngestFrame's (case 2).
#include <cstddef>
#include <cstdint>

#include "core/engine/map_engine.h"
#include "server/proto_conversion.h"

namespace {

using namespace topomap;
namespace v1 = ::topomap::v1;

server::RequestLimits Limits() {
  server::RequestLimits limits;
  limits.image_gate.min_width = limits.image_gate.min_height = 1;
  limits.image_gate.max_width = limits.image_gate.max_height = 128;
  limits.max_descriptors_per_frame = 256;
  return limits;
}

engine::MapEngine& Engine() {
  static engine::MapEngine* e = [] {
    engine::EngineOptions o;
    o.perception_memory_bytes = 64 << 20;
    auto* engine = new engine::MapEngine(nullptr, o);
    engine::MapOptions m;
    m.image_gate = Limits().image_gate;
    (void)engine->CreateMap(
        MapId("m"), m,
        {engine::SensorConfig::Camera(
             SensorId("cam"), CameraModel::FromMetresPerPixel(64, 48, 0.01)),
         engine::SensorConfig::Descriptors(SensorId("sonar"), 16, 0.5)});
    return engine;
  }();
  return *e;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const server::RequestLimits limits = Limits();
  const std::string bytes(reinterpret_cast<const char*>(data + 1), size - 1);
  // Both API frames: the selector's next bit picks one.
  const engine::ApiFrame world = (data[0] / 6) % 2 == 0
                                     ? engine::ApiFrame::kImage
                                     : engine::ApiFrame::kEnu;
  switch (data[0] % 6) {
    case 0: {  // CreateMap: options and sensors, then a real (empty) map
      v1::CreateMapRequest r;
      if (!r.ParseFromString(bytes)) return 0;
      auto options = server::MapOptionsFromProto(r.options(), limits);
      if (!options.ok()) return 0;
      std::vector<engine::SensorConfig> sensors;
      for (const v1::SensorSpec& s : r.sensors()) {
        auto c = server::SensorFromProto(s);
        if (!c.ok()) return 0;
        sensors.push_back(*std::move(c));
      }
      // The options' gate stays within `limits` (128 px), so no camera
      // larger than that gets a front end.
      engine::MapEngine engine;
      if (engine.CreateMap(MapId("fuzz"), *options, sensors).ok()) {
        (void)engine.Describe(MapId("fuzz"));
      }
      return 0;
    }
    case 1: {  // AddSensor
      v1::AddSensorRequest r;
      if (!r.ParseFromString(bytes)) return 0;
      auto c = server::SensorFromProto(r.sensor());
      if (!c.ok()) return 0;
      v1::SensorSpec back;
      server::SensorToProto(*c, &back);
      engine::MapEngine engine;
      engine::MapOptions m;
      m.image_gate = limits.image_gate;
      if (engine.CreateMap(MapId("fuzz"), m).ok()) {
        (void)engine.AddSensor(MapId("fuzz"), *c);
      }
      return 0;
    }
    case 2: {  // IngestFrame, perceived but never committed
      v1::IngestFrameRequest r;
      if (!r.ParseFromString(bytes)) return 0;
      auto frame = server::FrameFromProto("m", r.frame(), world, limits);
      if (!frame.ok()) return 0;
      (void)Engine().Prepare(*std::move(frame));
      return 0;
    }
    case 3: {  // Localize
      v1::LocalizeRequest r;
      if (!r.ParseFromString(bytes)) return 0;
      r.set_map_id("m");
      auto request = server::LocalizeFromProto(r, world, limits);
      if (!request.ok()) return 0;
      auto result = Engine().Localize(*request);
      if (result.ok()) {
        v1::LocalizeResponse response;
        server::LocalizeResultToProto(*result, world, &response);
      }
      return 0;
    }
    case 4: {  // PlanPath
      v1::PlanPathRequest r;
      if (!r.ParseFromString(bytes)) return 0;
      r.set_map_id("m");
      auto request = server::PlanFromProto(r, world, limits);
      if (!request.ok()) return 0;
      auto path = Engine().Plan(*request);
      if (path.ok()) {
        v1::PlanPathResponse response;
        server::PathToProto(*path, world, &response);
      }
      return 0;
    }
    case 5: {  // a request with only a map id, then the map's description
      v1::DescribeMapRequest r;
      if (!r.ParseFromString(bytes)) return 0;
      if (!server::CheckId("map_id", r.map_id()).ok()) return 0;
      auto info = Engine().Describe(MapId(r.map_id()));
      if (info.ok()) {
        v1::MapDescription response;
        server::MapInfoToProto(*info, &response);
      }
      return 0;
    }
  }
  return 0;
}
