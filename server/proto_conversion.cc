#include "server/proto_conversion.h"

#include <bit>
#include <cmath>
#include <cstring>

#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "core/common/status_macros.h"
#include "server/world_frame.h"

namespace topomap::server {
namespace {

// The wire format is little-endian float32; unpacking by memcpy is only
// right on a little-endian host.
static_assert(std::endian::native == std::endian::little,
              "float32 unpacking assumes a little-endian host");

absl::Status Invalid(absl::string_view field, absl::string_view why) {
  return absl::InvalidArgumentError(absl::StrCat(field, ": ", why));
}

absl::Status DescriptorsFromProto(const v1::PackedDescriptors& d,
                                  const RequestLimits& limits,
                                  engine::SensorObservation* out) {
  if (d.dimension() < 1 || d.dimension() > 4096) {
    return Invalid("descriptors.dimension",
                   absl::StrCat("must be in [1, 4096], got ", d.dimension()));
  }
  size_t value_bytes = 0;
  switch (d.encoding()) {
    case v1::PackedDescriptors::ENCODING_UINT8:
      value_bytes = 1;
      break;
    case v1::PackedDescriptors::ENCODING_FLOAT32:
      value_bytes = 4;
      break;
    default:
      return Invalid("descriptors.encoding", "must be UINT8 or FLOAT32");
  }
  const size_t row_bytes = value_bytes * d.dimension();
  if (d.data().empty()) return Invalid("descriptors.data", "is empty");
  if (d.data().size() % row_bytes != 0) {
    return Invalid(
        "descriptors.data",
        absl::StrCat(d.data().size(), " bytes is not a multiple of dimension ",
                     d.dimension(), " x ", value_bytes, " bytes"));
  }
  const size_t rows = d.data().size() / row_bytes;
  if (rows > static_cast<size_t>(limits.max_descriptors_per_frame)) {
    return Invalid("descriptors.data",
                   absl::StrCat(rows, " descriptors exceed the limit of ",
                                limits.max_descriptors_per_frame));
  }
  out->descriptors.resize(rows, d.dimension());
  const auto* bytes = reinterpret_cast<const uint8_t*>(d.data().data());
  float* dst = out->descriptors.data();  // row-major, like the wire
  if (value_bytes == 1) {
    for (size_t i = 0; i < rows * d.dimension(); ++i) dst[i] = bytes[i];
  } else {
    std::memcpy(dst, bytes, d.data().size());
    for (size_t i = 0; i < rows * d.dimension(); ++i) {
      if (!std::isfinite(dst[i])) {
        return Invalid("descriptors.data",
                       absl::StrCat("value ", i, " is not finite"));
      }
      // Squared distances of such values stay far from float's range in
      // every GCS and matcher sum (4096 x (2e6)^2 = 1.6e16).
      if (std::abs(dst[i]) > kMaxDescriptorMagnitude) {
        return Invalid("descriptors.data",
                       absl::StrCat("value ", i, " is ", dst[i],
                                    ", outside the accepted range [-",
                                    kMaxDescriptorMagnitude, ", ",
                                    kMaxDescriptorMagnitude, "]"));
      }
    }
  }
  if (!d.keypoints().empty()) {
    if (d.keypoints().size() != rows * 8) {
      return Invalid(
          "descriptors.keypoints",
          absl::StrCat("needs ", rows * 8, " bytes (", rows,
                       " float32 pairs), got ", d.keypoints().size()));
    }
    out->keypoints.resize(rows, 2);
    std::memcpy(out->keypoints.data(), d.keypoints().data(), rows * 8);
    for (size_t i = 0; i < rows * 2; ++i) {
      if (!std::isfinite(out->keypoints.data()[i])) {
        return Invalid("descriptors.keypoints", "a value is not finite");
      }
    }
  }
  return absl::OkStatus();
}

// Applies the set fields of `spec` over `gcs` (the sensor kind's defaults)
// and validates the result with GcsOptions::Validate, so the rules live in
// one place. Its "GcsOptions.<field>" is renamed to the API's "gcs.<field>"
// (the GcsSpec fields carry the same names).
absl::Status ApplyGcs(const v1::GcsSpec& spec, const SensorId& sensor,
                      gcs::GcsOptions* gcs) {
  if (spec.has_eps_b()) gcs->eps_b = spec.eps_b();
  if (spec.has_eps_n()) gcs->eps_n = spec.eps_n();
  if (spec.has_lambda()) gcs->lambda = spec.lambda();
  if (spec.has_insertion_distance()) {
    gcs->insertion_distance = spec.insertion_distance();
  }
  if (spec.has_alpha()) gcs->alpha = spec.alpha();
  if (spec.has_beta()) gcs->beta = spec.beta();
  if (spec.has_deletion_interval()) {
    gcs->deletion_interval = spec.deletion_interval();
  }
  if (spec.has_max_nodes()) gcs->max_nodes = spec.max_nodes();
  const absl::Status valid = gcs->Validate();
  if (valid.ok()) return valid;
  absl::string_view why = valid.message();
  const bool renamed = absl::ConsumePrefix(&why, "GcsOptions.");
  return absl::InvalidArgumentError(absl::StrCat(
      "sensor '", sensor.value(), "': gcs", renamed ? "." : ": ", why));
}

void GcsToProto(const gcs::GcsOptions& gcs, v1::GcsSpec* out) {
  out->set_eps_b(gcs.eps_b);
  out->set_eps_n(gcs.eps_n);
  out->set_lambda(gcs.lambda);
  out->set_insertion_distance(gcs.insertion_distance);
  out->set_alpha(gcs.alpha);
  out->set_beta(gcs.beta);
  out->set_deletion_interval(gcs.deletion_interval);
  out->set_max_nodes(gcs.max_nodes);
}

}  // namespace

absl::Status CheckId(absl::string_view field, absl::string_view id) {
  if (id.empty()) return Invalid(field, "is empty");
  if (id.size() > kMaxIdBytes) {
    return Invalid(field, absl::StrCat("is ", id.size(), " bytes; at most ",
                                       kMaxIdBytes, " are allowed"));
  }
  for (size_t i = 0; i < id.size(); ++i) {
    const auto b = static_cast<unsigned char>(id[i]);
    if (b < 0x21 || b > 0x7e) {
      return Invalid(
          field,
          absl::StrCat("byte ", i, " is 0x", absl::Hex(b, absl::kZeroPad2),
                       "; ids are printable ASCII without spaces "
                       "(0x21-0x7e)"));
    }
  }
  return absl::OkStatus();
}

Pose2d PoseFromProto(const v1::Pose2d& p, engine::ApiFrame frame) {
  return FromWorld(frame, Pose2d{p.x(), p.y(), p.heading()});
}

void PoseToProto(const Pose2d& pose, engine::ApiFrame frame, v1::Pose2d* out) {
  const Pose2d w = ToWorld(frame, pose);
  out->set_x(w.x);
  out->set_y(w.y);
  out->set_heading(w.heading);
}

void PointToProto(const Eigen::Vector2d& p, engine::ApiFrame frame,
                  v1::Point2d* out) {
  const Eigen::Vector2d w = ToWorld(frame, p);
  out->set_x(w.x());
  out->set_y(w.y());
}

absl::StatusOr<engine::SensorConfig> SensorFromProto(const v1::SensorSpec& s) {
  TOPOMAP_RETURN_IF_ERROR(CheckId("sensor_id", s.sensor_id()));
  CameraModel camera;
  if (s.has_camera()) {
    const v1::CameraModel& c = s.camera();
    camera.width = c.width();
    camera.height = c.height();
    camera.fx = c.fx();
    camera.fy = c.fy();
    camera.cx = c.cx();
    camera.cy = c.cy();
    if (c.distortion_size() > 5) {
      return Invalid("camera.distortion", "at most 5 coefficients");
    }
    for (int i = 0; i < c.distortion_size(); ++i) {
      camera.distortion[i] = c.distortion(i);
    }
    camera.altitude_m = c.altitude_m();
    camera.metres_per_pixel = c.metres_per_pixel();
  }
  engine::SensorConfig config;
  switch (s.kind()) {
    case v1::SENSOR_KIND_CAMERA:
      if (!s.has_camera()) return Invalid("camera", "a camera needs a model");
      if (s.descriptor_dimension() != 0 && s.descriptor_dimension() != 128) {
        return Invalid("descriptor_dimension", "a camera carries 128-D SIFT");
      }
      config = engine::SensorConfig::Camera(SensorId(s.sensor_id()), camera);
      if (s.trust() != 0.0) config.trust = s.trust();
      switch (s.contrast()) {
        case v1::CONTRAST_MODE_AUTO:
          config.preprocess.contrast = features::ContrastMode::kAuto;
          break;
        case v1::CONTRAST_MODE_ON:
          config.preprocess.contrast = features::ContrastMode::kOn;
          break;
        case v1::CONTRAST_MODE_OFF:
          config.preprocess.contrast = features::ContrastMode::kOff;
          break;
        default:
          return Invalid("contrast", "must be AUTO, ON or OFF");
      }
      if (s.equalize_contrast()) {
        if (s.contrast() == v1::CONTRAST_MODE_OFF) {
          return Invalid("equalize_contrast",
                         "contradicts contrast = CONTRAST_MODE_OFF");
        }
        config.preprocess.contrast = features::ContrastMode::kOn;
      }
      break;
    case v1::SENSOR_KIND_DESCRIPTORS:
      if (s.equalize_contrast() || s.contrast() != v1::CONTRAST_MODE_AUTO) {
        return Invalid(s.equalize_contrast() ? "equalize_contrast" : "contrast",
                       "applies to camera images only");
      }
      config = engine::SensorConfig::Descriptors(
          SensorId(s.sensor_id()), s.descriptor_dimension(),
          s.trust() == 0.0 ? 1.0 : s.trust());
      if (s.has_camera()) config.camera = camera;
      break;
    default:
      return Invalid("kind", "must be CAMERA or DESCRIPTORS");
  }
  if (s.has_gcs()) {
    TOPOMAP_RETURN_IF_ERROR(ApplyGcs(s.gcs(), config.id, &config.gcs));
  }
  TOPOMAP_RETURN_IF_ERROR(config.Validate());
  return config;
}

void SensorToProto(const engine::SensorConfig& config, v1::SensorSpec* out) {
  out->set_sensor_id(config.id.value());
  out->set_kind(config.kind == engine::SensorKind::kCamera
                    ? v1::SENSOR_KIND_CAMERA
                    : v1::SENSOR_KIND_DESCRIPTORS);
  out->set_descriptor_dimension(config.descriptor_dimension);
  out->set_trust(config.trust);
  out->set_equalize_contrast(config.preprocess.contrast ==
                             features::ContrastMode::kOn);
  switch (config.preprocess.contrast) {
    case features::ContrastMode::kAuto:
      out->set_contrast(v1::CONTRAST_MODE_AUTO);
      break;
    case features::ContrastMode::kOn:
      out->set_contrast(v1::CONTRAST_MODE_ON);
      break;
    case features::ContrastMode::kOff:
      out->set_contrast(v1::CONTRAST_MODE_OFF);
      break;
  }
  v1::CameraModel* c = out->mutable_camera();
  c->set_width(config.camera.width);
  c->set_height(config.camera.height);
  c->set_fx(config.camera.fx);
  c->set_fy(config.camera.fy);
  c->set_cx(config.camera.cx);
  c->set_cy(config.camera.cy);
  for (double d : config.camera.distortion) c->add_distortion(d);
  c->set_altitude_m(config.camera.altitude_m);
  c->set_metres_per_pixel(config.camera.metres_per_pixel);
  GcsToProto(config.gcs, out->mutable_gcs());
}

absl::StatusOr<engine::MapOptions> MapOptionsFromProto(
    const v1::MapOptions& o, const RequestLimits& limits) {
  engine::MapOptions m;
  m.image_gate.min_width =
      std::max(m.image_gate.min_width, limits.image_gate.min_width);
  m.image_gate.min_height =
      std::max(m.image_gate.min_height, limits.image_gate.min_height);
  m.image_gate.max_width =
      std::min(m.image_gate.max_width, limits.image_gate.max_width);
  m.image_gate.max_height =
      std::min(m.image_gate.max_height, limits.image_gate.max_height);
  m.image_gate.max_bytes =
      std::min(m.image_gate.max_bytes, limits.image_gate.max_bytes);
  m.max_descriptors_per_frame =
      std::min(m.max_descriptors_per_frame, limits.max_descriptors_per_frame);
  if (o.has_place_distance_m()) m.place_distance_m = o.place_distance_m();
  if (o.has_place_angle_rad()) m.place_angle_rad = o.place_angle_rad();
  if (o.has_min_localization_confidence()) {
    m.min_localization_confidence = o.min_localization_confidence();
  }
  if (o.has_localize_max_map_sigma_m()) {
    m.localize_max_map_sigma_m = o.localize_max_map_sigma_m();
  }
  if (o.has_loop_closure()) m.loop_closure.enabled = o.loop_closure();
  if (o.has_max_correction_m()) m.max_correction_m = o.max_correction_m();
  if (o.has_revisit_radius_m()) m.revisit_radius_m = o.revisit_radius_m();
  if (o.has_pose_prior_sigma_m()) m.pose_prior_sigma_m = o.pose_prior_sigma_m();
  if (o.has_max_descriptors_per_frame()) {
    if (o.max_descriptors_per_frame() > limits.max_descriptors_per_frame) {
      return Invalid("options.max_descriptors_per_frame",
                     absl::StrCat("above the server's limit of ",
                                  limits.max_descriptors_per_frame));
    }
    m.max_descriptors_per_frame = o.max_descriptors_per_frame();
  }
  auto set_dim = [](bool has, int value, int server_max, const char* name,
                    int* field) -> absl::Status {
    if (!has) return absl::OkStatus();
    if (value > server_max) {
      return Invalid(name, absl::StrCat(value, " is above the server's limit ",
                                        server_max));
    }
    *field = value;
    return absl::OkStatus();
  };
  const auto& g = limits.image_gate;
  TOPOMAP_RETURN_IF_ERROR(set_dim(o.has_min_image_width(), o.min_image_width(),
                                  g.max_width, "options.min_image_width",
                                  &m.image_gate.min_width));
  TOPOMAP_RETURN_IF_ERROR(
      set_dim(o.has_min_image_height(), o.min_image_height(), g.max_height,
              "options.min_image_height", &m.image_gate.min_height));
  TOPOMAP_RETURN_IF_ERROR(set_dim(o.has_max_image_width(), o.max_image_width(),
                                  g.max_width, "options.max_image_width",
                                  &m.image_gate.max_width));
  TOPOMAP_RETURN_IF_ERROR(
      set_dim(o.has_max_image_height(), o.max_image_height(), g.max_height,
              "options.max_image_height", &m.image_gate.max_height));
  TOPOMAP_ASSIGN_OR_RETURN(m.api_frame, ApiFrameFromProto(o.world_frame()));
  TOPOMAP_RETURN_IF_ERROR(m.Validate());
  return m;
}

void MapOptionsToProto(const engine::MapOptions& m, v1::MapOptions* out) {
  out->set_place_distance_m(m.place_distance_m);
  out->set_place_angle_rad(m.place_angle_rad);
  out->set_min_localization_confidence(m.min_localization_confidence);
  out->set_max_correction_m(m.max_correction_m);
  out->set_revisit_radius_m(m.revisit_radius_m);
  out->set_pose_prior_sigma_m(m.pose_prior_sigma_m);
  out->set_max_descriptors_per_frame(m.max_descriptors_per_frame);
  out->set_min_image_width(m.image_gate.min_width);
  out->set_min_image_height(m.image_gate.min_height);
  out->set_max_image_width(m.image_gate.max_width);
  out->set_max_image_height(m.image_gate.max_height);
  out->set_localize_max_map_sigma_m(m.localize_max_map_sigma_m);
  out->set_loop_closure(m.loop_closure.enabled);
  out->set_world_frame(ApiFrameToProto(m.api_frame));
}

absl::StatusOr<engine::SensorObservation> ObservationFromProto(
    const v1::Observation& obs, const RequestLimits& limits) {
  TOPOMAP_RETURN_IF_ERROR(CheckId("observation.sensor_id", obs.sensor_id()));
  engine::SensorObservation out;
  out.sensor = SensorId(obs.sensor_id());
  if (obs.has_altitude_m()) {
    if (!(obs.altitude_m() > 0.0) || !std::isfinite(obs.altitude_m())) {
      return Invalid("observation.altitude_m", "must be finite and > 0");
    }
    out.altitude_m = obs.altitude_m();
  }
  switch (obs.data_case()) {
    case v1::Observation::kImage: {
      // The server-wide gate first: a hostile header costs a few hundred
      // bytes of parsing here, whatever the map's own limits are.
      const auto* p = reinterpret_cast<const uint8_t*>(obs.image().data());
      absl::StatusOr<features::ImageInfo> info = features::InspectImage(
          absl::MakeConstSpan(p, obs.image().size()), limits.image_gate);
      if (!info.ok()) return info.status();
      out.image.assign(p, p + obs.image().size());
      break;
    }
    case v1::Observation::kDescriptors:
      TOPOMAP_RETURN_IF_ERROR(
          DescriptorsFromProto(obs.descriptors(), limits, &out));
      break;
    default:
      return Invalid("observation", "carries neither an image nor descriptors");
  }
  return out;
}

absl::StatusOr<std::vector<engine::SensorObservation>> ObservationsFromProto(
    const google::protobuf::RepeatedPtrField<v1::Observation>& obs,
    const RequestLimits& limits) {
  if (obs.empty()) return Invalid("observations", "at least one is needed");
  if (obs.size() > limits.max_observations) {
    return Invalid("observations",
                   absl::StrCat("more than ", limits.max_observations));
  }
  std::vector<engine::SensorObservation> out;
  out.reserve(obs.size());
  for (const v1::Observation& o : obs) {
    TOPOMAP_ASSIGN_OR_RETURN(engine::SensorObservation e,
                             ObservationFromProto(o, limits));
    out.push_back(std::move(e));
  }
  return out;
}

absl::StatusOr<engine::FrameInput> FrameFromProto(const std::string& map_id,
                                                  const v1::Frame& frame,
                                                  engine::ApiFrame world,
                                                  const RequestLimits& limits) {
  TOPOMAP_RETURN_IF_ERROR(CheckId("map_id", map_id));
  TOPOMAP_RETURN_IF_ERROR(CheckId("frame.vehicle_id", frame.vehicle_id()));
  if (frame.sequence() < 0) return Invalid("frame.sequence", "must be >= 0");
  if (frame.run() < 0) return Invalid("frame.run", "must be >= 0");
  engine::FrameInput in;
  in.map = MapId(map_id);
  in.vehicle = VehicleId(frame.vehicle_id());
  in.run = frame.run();
  in.sequence = frame.sequence();
  in.timestamp_us = frame.timestamp_us();
  if (frame.has_pose_prior()) {
    const v1::Pose2d& p = frame.pose_prior();
    if (!std::isfinite(p.x()) || !std::isfinite(p.y()) ||
        !std::isfinite(p.heading())) {
      return Invalid("frame.pose_prior", "must be finite");
    }
    const Pose2d q = PoseFromProto(p, world);
    in.pose_prior = Pose2d{q.x, q.y, WrapAngle(q.heading)};
  }
  TOPOMAP_ASSIGN_OR_RETURN(in.observations,
                           ObservationsFromProto(frame.observations(), limits));
  return in;
}

v1::TrackingState TrackingStateToProto(engine::TrackingState state) {
  switch (state) {
    case engine::TrackingState::kTracking:
      return v1::TRACKING_STATE_TRACKING;
    case engine::TrackingState::kCoasting:
      return v1::TRACKING_STATE_COASTING;
    case engine::TrackingState::kLost:
      return v1::TRACKING_STATE_LOST;
    case engine::TrackingState::kRelocalized:
      return v1::TRACKING_STATE_RELOCALIZED;
  }
  return v1::TRACKING_STATE_TRACKING;
}

void IngestResultToProto(const engine::IngestResult& r, engine::ApiFrame frame,
                         v1::IngestResult* out) {
  out->set_sequence(r.sequence);
  out->set_run(r.run);
  out->set_duplicate(r.duplicate);
  out->set_placed(r.placed);
  PoseToProto(r.odometry_pose, frame, out->mutable_odometry_pose());
  PoseToProto(r.corrected_pose, frame, out->mutable_corrected_pose());
  out->set_odometry_ok(r.odometry_ok);
  out->set_keypoints(r.keypoints);
  out->set_odometry_matches(r.odometry_matches);
  out->set_odometry_inliers(r.odometry_inliers);
  out->set_localized(r.localized);
  out->set_localization_matches(r.localization_matches);
  out->set_localization_support(r.localization_support);
  out->set_localization_confidence(r.localization_confidence);
  out->set_nodes_added(r.nodes_added);
  out->set_nodes_removed(r.nodes_removed);
  out->set_node_count(r.node_count);
  out->set_place_id(r.place ? r.place->value() : 0);
  out->set_revisit(r.revisit);
  out->set_tracking_state(TrackingStateToProto(r.tracking));
  out->set_map_optimized(r.map_optimized);
}

void VehicleToProto(const engine::VehicleInfo& v, engine::ApiFrame frame,
                    v1::VehicleDescription* out) {
  out->set_vehicle_id(v.id.value());
  out->set_placed(v.placed);
  PoseToProto(v.pose, frame, out->mutable_pose());
  out->set_last_sequence(v.last_sequence);
  out->set_last_run(v.last_run);
  out->set_last_place_id(v.last_place ? v.last_place->value() : 0);
  out->set_frames(v.frames);
  out->set_tracking_state(TrackingStateToProto(v.tracking));
  out->set_position_sigma_m(v.position_sigma_m);
}

void MapInfoToProto(const engine::MapInfo& info, v1::MapDescription* out) {
  out->set_map_id(info.id.value());
  for (const engine::SensorInfo& s : info.sensors) {
    v1::SensorDescription* d = out->add_sensors();
    SensorToProto(s.config, d->mutable_spec());
    d->set_nodes(s.nodes);
  }
  out->set_nodes(info.nodes);
  out->set_places(info.places);
  out->set_place_edges(info.place_edges);
  const engine::ApiFrame frame = info.options.api_frame;
  for (const engine::VehicleInfo& v : info.vehicles) {
    VehicleToProto(v, frame, out->add_vehicles());
  }
  MapOptionsToProto(info.options, out->mutable_options());
  out->set_frames(info.frames);
  const engine::LoopClosureStats& lc = info.loop_closure;
  v1::LoopClosureDescription* l = out->mutable_loop_closure();
  l->set_optimizations(lc.optimizations);
  l->set_loop_constraints(lc.loop_constraints);
  l->set_loops_accepted(lc.loops_accepted);
  l->set_loops_rejected(lc.loops_rejected);
  l->set_final_cost(lc.final_cost);
  l->set_places_optimized(lc.places_optimized);
  l->set_last_frame(lc.frame);
  l->set_solve_seconds(lc.solve_seconds);
}

absl::StatusOr<engine::LocalizeRequest> LocalizeFromProto(
    const v1::LocalizeRequest& request, engine::ApiFrame frame,
    const RequestLimits& limits) {
  TOPOMAP_RETURN_IF_ERROR(CheckId("map_id", request.map_id()));
  engine::LocalizeRequest out;
  out.map = MapId(request.map_id());
  TOPOMAP_ASSIGN_OR_RETURN(
      out.observations, ObservationsFromProto(request.observations(), limits));
  if (request.has_heading_prior()) {
    if (!std::isfinite(request.heading_prior())) {
      return Invalid("heading_prior", "must be finite");
    }
    out.heading_prior =
        HeadingFromWorld(frame, WrapAngle(request.heading_prior()));
  }
  return out;
}

void LocalizeResultToProto(const engine::LocalizeResult& r,
                           engine::ApiFrame frame, v1::LocalizeResponse* out) {
  PoseToProto(r.pose, frame, out->mutable_pose());
  out->set_supporting_matches(r.supporting_matches);
  out->set_candidate_matches(r.candidate_matches);
  out->set_confidence(r.confidence);
  for (const auto& [sensor, node] : r.support_nodes) {
    v1::NodeRef* n = out->add_support_nodes();
    n->set_sensor_id(sensor.value());
    n->set_node_id(node.value());
  }
  out->set_nearest_place_id(r.nearest_place ? r.nearest_place->value() : 0);
  out->set_map_position_sigma_m(r.map_position_sigma_m);
}

namespace {

absl::StatusOr<engine::PathEndpoint> EndpointFromProto(
    const v1::PathEndpoint& e, bool is_start, engine::ApiFrame frame,
    const RequestLimits& limits) {
  const char* name = is_start ? "from" : "to";
  switch (e.endpoint_case()) {
    case v1::PathEndpoint::kPlaceId:
      if (e.place_id() <= 0) return Invalid(name, "place_id must be > 0");
      return engine::PathEndpoint::AtPlace(PlaceId(e.place_id()));
    case v1::PathEndpoint::kPosition: {
      const Eigen::Vector2d p(e.position().x(), e.position().y());
      if (!p.allFinite()) return Invalid(name, "position must be finite");
      return engine::PathEndpoint::AtPosition(FromWorld(frame, p));
    }
    case v1::PathEndpoint::kVehicleId:
      TOPOMAP_RETURN_IF_ERROR(
          CheckId(absl::StrCat(name, ".vehicle_id"), e.vehicle_id()));
      return engine::PathEndpoint::AtVehicle(VehicleId(e.vehicle_id()));
    case v1::PathEndpoint::kVisual: {
      TOPOMAP_ASSIGN_OR_RETURN(
          auto look, ObservationsFromProto(e.visual().observations(), limits));
      return engine::PathEndpoint::AtView(std::move(look));
    }
    default:
      return Invalid(name, "no endpoint given");
  }
}

}  // namespace

absl::StatusOr<engine::PlanRequest> PlanFromProto(
    const v1::PlanPathRequest& request, engine::ApiFrame frame,
    const RequestLimits& limits) {
  TOPOMAP_RETURN_IF_ERROR(CheckId("map_id", request.map_id()));
  engine::PlanRequest out;
  out.map = MapId(request.map_id());
  TOPOMAP_ASSIGN_OR_RETURN(
      out.from, EndpointFromProto(request.from(), true, frame, limits));
  TOPOMAP_ASSIGN_OR_RETURN(
      out.to, EndpointFromProto(request.to(), false, frame, limits));
  switch (request.algorithm()) {
    case v1::PLAN_ALGORITHM_DIJKSTRA:
      out.options.algorithm = planning::Algorithm::kDijkstra;
      break;
    case v1::PLAN_ALGORITHM_UNSPECIFIED:
    case v1::PLAN_ALGORITHM_ASTAR:
      out.options.algorithm = planning::Algorithm::kAStar;
      break;
    default:
      return Invalid("algorithm", "unknown value");
  }
  if (request.max_expansions() < 0) {
    return Invalid("max_expansions", "must be >= 0");
  }
  out.options.max_expansions = request.max_expansions();
  return out;
}

void PathToProto(const planning::PathResult& path, engine::ApiFrame frame,
                 v1::PlanPathResponse* out) {
  for (PlaceId p : path.places) out->add_place_ids(p.value());
  for (const Eigen::Vector2d& p : path.positions) {
    PointToProto(p, frame, out->add_positions());
  }
  out->set_cost(path.cost);
  out->set_nodes_expanded(path.nodes_expanded);
  out->set_seconds(path.seconds);
  out->set_algorithm(path.algorithm == planning::Algorithm::kDijkstra
                         ? v1::PLAN_ALGORITHM_DIJKSTRA
                         : v1::PLAN_ALGORITHM_ASTAR);
}

void PlaceToProto(const map::Place& place, engine::ApiFrame frame,
                  v1::PlaceMsg* out) {
  out->set_place_id(place.id.value());
  PoseToProto(place.pose, frame, out->mutable_pose());
  out->set_vehicle_id(place.vehicle.value());
  out->set_timestamp_us(place.timestamp);
}

void EdgeToProto(const map::PlaceEdge& edge, v1::PlaceEdgeMsg* out) {
  out->set_a(edge.a.value());
  out->set_b(edge.b.value());
  out->set_weight(edge.weight);
  out->set_kind(edge.kind == map::EdgeKind::kRevisit ? v1::EDGE_KIND_REVISIT
                                                     : v1::EDGE_KIND_ODOMETRY);
}

v1::MapChange ChangeToProto(const MapId& map, engine::ApiFrame frame,
                            const VehicleId& vehicle,
                            const engine::IngestResult& result,
                            const engine::FrameChanges& changes) {
  v1::MapChange c;
  c.set_map_id(map.value());
  c.set_vehicle_id(vehicle.value());
  c.set_run(result.run);
  c.set_sequence(result.sequence);
  c.set_placed(result.placed);
  PoseToProto(result.corrected_pose, frame, c.mutable_vehicle_pose());
  c.set_tracking_state(TrackingStateToProto(result.tracking));
  c.set_map_optimized(changes.map_optimized);
  for (const auto& [sensor, node] : changes.nodes_added) {
    v1::NodeRef* n = c.add_nodes_added();
    n->set_sensor_id(sensor.value());
    n->set_node_id(node.value());
  }
  for (const auto& [sensor, node] : changes.nodes_removed) {
    v1::NodeRef* n = c.add_nodes_removed();
    n->set_sensor_id(sensor.value());
    n->set_node_id(node.value());
  }
  if (result.place) {
    // A place is created at the frame's corrected pose (MapState).
    v1::PlaceMsg* p = c.mutable_place_added();
    p->set_place_id(result.place->value());
    PoseToProto(result.corrected_pose, frame, p->mutable_pose());
    p->set_vehicle_id(vehicle.value());
  }
  for (const map::PlaceEdge& e : changes.edges_added) {
    EdgeToProto(e, c.add_edges_added());
  }
  return c;
}

}  // namespace topomap::server
