#ifndef TOPOMAP_SERVER_PROTO_CONVERSION_H_
#define TOPOMAP_SERVER_PROTO_CONVERSION_H_

#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "core/engine/engine_types.h"
#include "core/features/image_gate.h"
#include "topomap/v1/topomap.pb.h"

namespace topomap::server {

namespace v1 = ::topomap::v1;

// Every descriptor value must lie in [-kMaxDescriptorMagnitude,
// kMaxDescriptorMagnitude], for every sensor kind (uint8 values always do;
// SIFT's are 0..255). Beyond it a squared distance could leave float's
// range and poison a map (issue 14 item 2).
inline constexpr float kMaxDescriptorMagnitude = 1e6f;

// Map, sensor and vehicle ids: 1 to kMaxIdBytes bytes, each printable
// ASCII other than space (0x21-0x7e). Checked before anything else of a
// call is looked at, so an id never reaches the engine, the database or
// the log unchecked (issue 14 item 5).
inline constexpr size_t kMaxIdBytes = 128;
// OK, or InvalidArgument "FIELD: ..." saying what is wrong (never echoing
// the id itself).
absl::Status CheckId(absl::string_view field, absl::string_view id);

// Server-wide limits on what one request may carry, from ServerOptions.
// Every map's own limits are clamped to these.
struct RequestLimits {
  // Encoded images: size and byte limits checked from the header before
  // anything decodes (features::InspectImage).
  features::ImageGateOptions image_gate;
  // Most descriptors (keypoints) in one observation.
  int max_descriptors_per_frame = 4096;
  // Most observations in one frame or localisation.
  int max_observations = 16;
};

// Conversions between the API's messages and the engine's types. Every
// *FromProto validates what the engine does not (encodings, lengths, ids,
// server limits) and returns InvalidArgument naming the field; the engine
// validates the rest. Thread-safe (pure functions).

// Every function that takes or gives a pose or position of a map takes the
// map's API frame (MapOptions.world_frame): inbound values are converted
// into the engine's frame, outbound ones out of it (server/world_frame.h).
Pose2d PoseFromProto(const v1::Pose2d& p, engine::ApiFrame frame);
void PoseToProto(const Pose2d& pose, engine::ApiFrame frame, v1::Pose2d* out);
void PointToProto(const Eigen::Vector2d& p, engine::ApiFrame frame,
                  v1::Point2d* out);

// The set fields of `s.gcs` override the kind's defaults
// (SensorConfig::Camera / ::Descriptors); a bad value is InvalidArgument
// "sensor 'ID': gcs.FIELD = V: must be ...". SensorToProto fills every
// GcsSpec field with the value in force.
absl::StatusOr<engine::SensorConfig> SensorFromProto(const v1::SensorSpec& s);
void SensorToProto(const engine::SensorConfig& config, v1::SensorSpec* out);

// Unset fields take the engine's defaults, clamped to `limits`.
absl::StatusOr<engine::MapOptions> MapOptionsFromProto(
    const v1::MapOptions& options, const RequestLimits& limits);
// Every field of v1::MapOptions set to the value in force.
void MapOptionsToProto(const engine::MapOptions& options, v1::MapOptions* out);

// Descriptors are unpacked (uint8 or float32 little-endian) into the
// engine's float matrix; an image is passed through the server's gate.
absl::StatusOr<engine::SensorObservation> ObservationFromProto(
    const v1::Observation& obs, const RequestLimits& limits);
absl::StatusOr<std::vector<engine::SensorObservation>> ObservationsFromProto(
    const google::protobuf::RepeatedPtrField<v1::Observation>& obs,
    const RequestLimits& limits);

absl::StatusOr<engine::FrameInput> FrameFromProto(const std::string& map_id,
                                                  const v1::Frame& frame,
                                                  engine::ApiFrame world,
                                                  const RequestLimits& limits);

// The engine's tracking state in the API.
v1::TrackingState TrackingStateToProto(engine::TrackingState state);
void IngestResultToProto(const engine::IngestResult& r, engine::ApiFrame frame,
                         v1::IngestResult* out);
// In the frame of info.options.api_frame, which it reports in
// out->options().world_frame.
void MapInfoToProto(const engine::MapInfo& info, v1::MapDescription* out);
void VehicleToProto(const engine::VehicleInfo& v, engine::ApiFrame frame,
                    v1::VehicleDescription* out);

absl::StatusOr<engine::LocalizeRequest> LocalizeFromProto(
    const v1::LocalizeRequest& request, engine::ApiFrame frame,
    const RequestLimits& limits);
void LocalizeResultToProto(const engine::LocalizeResult& r,
                           engine::ApiFrame frame, v1::LocalizeResponse* out);

absl::StatusOr<engine::PlanRequest> PlanFromProto(
    const v1::PlanPathRequest& request, engine::ApiFrame frame,
    const RequestLimits& limits);
void PathToProto(const planning::PathResult& path, engine::ApiFrame frame,
                 v1::PlanPathResponse* out);

void PlaceToProto(const map::Place& place, engine::ApiFrame frame,
                  v1::PlaceMsg* out);
void EdgeToProto(const map::PlaceEdge& edge, v1::PlaceEdgeMsg* out);

// The watch event of one committed frame.
v1::MapChange ChangeToProto(const MapId& map, engine::ApiFrame frame,
                            const VehicleId& vehicle,
                            const engine::IngestResult& result,
                            const engine::FrameChanges& changes);

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_PROTO_CONVERSION_H_
