#include "core/engine/perception.h"

#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"

namespace topomap::engine {

absl::StatusOr<std::shared_ptr<const SensorPipeline>> SensorPipeline::Create(
    const SensorConfig& config, const features::ImageGateOptions& gate,
    int max_descriptors) {
  TOPOMAP_RETURN_IF_ERROR(config.Validate());
  std::shared_ptr<SensorPipeline> p(
      new SensorPipeline(config, gate, max_descriptors));
  if (config.kind == SensorKind::kCamera) {
    // Frames must be the camera's size and pass the gate, so a camera
    // outside the gate could never see a frame; and its undistortion
    // tables (6 B/px, made now) would be as large as it claims.
    const CameraModel& c = config.camera;
    if (c.width < gate.min_width || c.width > gate.max_width ||
        c.height < gate.min_height || c.height > gate.max_height) {
      return absl::InvalidArgumentError(
          absl::StrCat("sensor '", config.id.value(), "': camera of ", c.width,
                       "x", c.height, " is outside the map's frame sizes [",
                       gate.min_width, "..", gate.max_width, "] x [",
                       gate.min_height, "..", gate.max_height, "]"));
    }
    features::SiftOptions sift = config.sift;
    sift.max_keypoints = std::min(sift.max_keypoints, max_descriptors);
    sift.min_keypoints = std::min(sift.min_keypoints, sift.max_keypoints);
    TOPOMAP_ASSIGN_OR_RETURN(
        features::FrontEnd front_end,
        features::FrontEnd::Create(config.camera, config.preprocess, sift));
    p->front_end_.emplace(std::move(front_end));
  }
  return std::shared_ptr<const SensorPipeline>(std::move(p));
}

absl::StatusOr<Perception> SensorPipeline::Perceive(
    const SensorObservation& obs, MemoryBudget* budget) const {
  const std::string who = absl::StrCat("sensor '", config_.id.value(), "': ");
  Perception out;
  out.sensor = config_.id;
  if (!obs.image.empty()) {
    if (!front_end_) {
      return absl::InvalidArgumentError(
          absl::StrCat(who, "takes descriptors, not images"));
    }
    if (obs.descriptors.size() > 0) {
      return absl::InvalidArgumentError(
          absl::StrCat(who, "send an image or descriptors, not both"));
    }
    // The header alone first: what decoding and SIFT would cost follows
    // from the size it declares, so a frame that is refused costs nothing.
    auto info = features::InspectImage(obs.image, gate_);
    if (!info.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat(who, info.status().message()));
    }
    if (info->width != config_.camera.width ||
        info->height != config_.camera.height) {
      return absl::InvalidArgumentError(
          absl::StrCat(who, "image is ", info->width, "x", info->height,
                       " but the camera is ", config_.camera.width, "x",
                       config_.camera.height));
    }
    MemoryBudget::Reservation reserved;
    if (budget != nullptr) {
      auto r = budget->TryReserve(
          kPerceptionBytesPerPixel * info->width * int64_t{info->height},
          absl::StrCat(who, "decoding and SIFT of a ", info->width, "x",
                       info->height, " frame (", kPerceptionBytesPerPixel,
                       " B/px)"));
      if (!r.ok()) return r.status();
      reserved = *std::move(r);
    }
    auto grey = features::DecodeGrayscale(obs.image, gate_);
    if (!grey.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat(who, grey.status().message()));
    }
    TOPOMAP_ASSIGN_OR_RETURN(features::FrontEndResult extracted,
                             front_end_->Extract(*grey));
    out.features = std::move(extracted.features);
    out.equalized = extracted.equalized;
    out.has_keypoints = true;
  } else {
    const DescriptorMatrix& d = obs.descriptors;
    if (d.rows() == 0) {
      return absl::InvalidArgumentError(
          absl::StrCat(who, "the observation has no image and no descriptors"));
    }
    if (d.cols() != config_.descriptor_dimension) {
      return absl::InvalidArgumentError(
          absl::StrCat(who, "descriptors have dimension ", d.cols(),
                       ", the sensor's is ", config_.descriptor_dimension));
    }
    if (d.rows() > max_descriptors_) {
      return absl::InvalidArgumentError(
          absl::StrCat(who, d.rows(), " descriptors exceed the limit of ",
                       max_descriptors_, " per frame"));
    }
    if (!d.allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrCat(who, "descriptors contain NaN or Inf"));
    }
    if (obs.keypoints.rows() != 0 && obs.keypoints.rows() != d.rows()) {
      return absl::InvalidArgumentError(absl::StrCat(who, obs.keypoints.rows(),
                                                     " keypoints for ",
                                                     d.rows(), " descriptors"));
    }
    if (!obs.keypoints.allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrCat(who, "keypoints contain NaN or Inf"));
    }
    out.features.descriptors = d;
    out.features.keypoints = obs.keypoints;
    out.features.texture = obs.texture;
    out.features.scales.assign(d.rows(), 0.0f);
    out.features.image_width = config_.camera.width;
    out.features.image_height = config_.camera.height;
    out.has_keypoints = obs.keypoints.rows() > 0;
  }

  // Body-frame offsets s * (p - c) (core/common/pose2d.h); zero without
  // image coordinates.
  const int n = out.features.descriptors.rows();
  out.offsets = localization::OffsetMatrix::Zero(n, 2);
  if (out.has_keypoints) {
    CameraModel camera = config_.camera;
    if (obs.altitude_m) {
      if (!(*obs.altitude_m > 0.0)) {
        return absl::InvalidArgumentError(
            absl::StrCat(who, "altitude must be > 0 metres"));
      }
      camera.altitude_m = *obs.altitude_m;
      camera.metres_per_pixel = 0.0;
      out.altitude_m = obs.altitude_m;
    }
    const double s = camera.MetresPerPixel();
    const Eigen::Vector2d c = camera.PrincipalPoint();
    for (int i = 0; i < n; ++i) {
      out.offsets.row(i) =
          (s * (out.features.keypoints.row(i).cast<double>().transpose() - c))
              .transpose();
    }
  }
  return out;
}

}  // namespace topomap::engine
