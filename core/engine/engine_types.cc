#include "core/engine/engine_types.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"

namespace topomap::engine {

SensorConfig SensorConfig::Camera(SensorId id, const CameraModel& camera) {
  SensorConfig c;
  c.id = std::move(id);
  c.kind = SensorKind::kCamera;
  c.descriptor_dimension = 128;
  c.camera = camera;
  // Place-specific cells: a SIFT descriptor farther than this from every
  // cell starts a new one (second paper's rule), so cells stand for
  // landmarks and carry usable world positions; Fritzke's periodic
  // insertion is off. Measured on the synthetic seabed: repeat observations
  // of one landmark lie within ~150 of each other, distinct ones mostly
  // beyond 250.
  c.gcs.dimension = 128;
  c.gcs.lambda = 0;
  c.gcs.insertion_distance = 200.0;
  c.gcs.eps_b = 0.05;
  c.gcs.eps_n = 0.0005;
  c.localizer.inlier_radius_m = 3.0 * camera.MetresPerPixel();
  return c;
}

SensorConfig SensorConfig::Descriptors(SensorId id, int dimension,
                                       double trust) {
  SensorConfig c;
  c.id = std::move(id);
  c.kind = SensorKind::kDescriptors;
  c.descriptor_dimension = dimension;
  c.trust = trust;
  c.gcs.dimension = dimension;
  return c;
}

absl::Status SensorConfig::Validate() const {
  const std::string who = absl::StrCat("sensor '", id.value(), "': ");
  if (id.value().empty()) {
    return absl::InvalidArgumentError("sensor id must not be empty");
  }
  if (descriptor_dimension < 1 || descriptor_dimension > 4096) {
    return absl::InvalidArgumentError(
        absl::StrCat(who, "descriptor_dimension must be in [1, 4096]"));
  }
  if (kind == SensorKind::kCamera && descriptor_dimension != 128) {
    return absl::InvalidArgumentError(
        absl::StrCat(who, "a camera sensor carries 128-D SIFT"));
  }
  if (!(trust > 0.0 && trust <= 1.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat(who, "trust must be in (0, 1], got ", trust));
  }
  if (gcs.dimension != descriptor_dimension) {
    return absl::InvalidArgumentError(absl::StrCat(
        who, "gcs.dimension ", gcs.dimension,
        " differs from descriptor_dimension ", descriptor_dimension));
  }
  auto prefixed = [&](absl::Status s) {
    return s.ok() ? s
                  : absl::InvalidArgumentError(absl::StrCat(who, s.message()));
  };
  TOPOMAP_RETURN_IF_ERROR(prefixed(camera.Validate()));
  TOPOMAP_RETURN_IF_ERROR(prefixed(sift.Validate()));
  TOPOMAP_RETURN_IF_ERROR(prefixed(gcs.Validate()));
  TOPOMAP_RETURN_IF_ERROR(prefixed(localizer.Validate()));
  return absl::OkStatus();
}

absl::Status MapOptions::Validate() const {
  TOPOMAP_RETURN_IF_ERROR(image_gate.Validate());
  TOPOMAP_RETURN_IF_ERROR(odometry.Validate());
  TOPOMAP_RETURN_IF_ERROR(place_graph.Validate());
  if (!(place_distance_m > 0.0) || !(place_angle_rad > 0.0)) {
    return absl::InvalidArgumentError(
        "place_distance_m and place_angle_rad must be > 0");
  }
  if (!(min_localization_confidence >= 0.0 &&
        min_localization_confidence <= 1.0)) {
    return absl::InvalidArgumentError(
        "min_localization_confidence must be in [0, 1]");
  }
  if (!(localize_max_map_sigma_m > 0.0)) {
    return absl::InvalidArgumentError(
        "localize_max_map_sigma_m must be > 0 (infinity: no bound)");
  }
  if (!(max_correction_m >= 0.0) || !(revisit_radius_m >= 0.0)) {
    return absl::InvalidArgumentError(
        "max_correction_m and revisit_radius_m must be >= 0");
  }
  for (double sigma :
       {odometry_sigma_m, odometry_sigma_fraction, odometry_sigma_rad,
        lost_step_sigma_m, lost_step_sigma_rad, pose_prior_sigma_m}) {
    if (!(sigma >= 0.0) || !std::isfinite(sigma)) {
      return absl::InvalidArgumentError(
          "odometry, lost-step and prior sigmas must be finite and >= 0");
    }
  }
  if (!(localization_sigma_floor_m > 0.0) ||
      !(localization_sigma_floor_rad > 0.0)) {
    return absl::InvalidArgumentError("localization sigma floors must be > 0");
  }
  if (!(correction_gate_footprints > 0.0) || !(lost_sigma_footprints > 0.0) ||
      !(untrusted_position_sigma_m > 0.0) || !(trail_footprints >= 0.0) ||
      !std::isfinite(correction_gate_footprints + lost_sigma_footprints +
                     untrusted_position_sigma_m + trail_footprints)) {
    return absl::InvalidArgumentError(
        "correction_gate_footprints, lost_sigma_footprints and "
        "untrusted_position_sigma_m must be finite and > 0, "
        "trail_footprints finite and >= 0");
  }
  if (strong_fix_support < 2 || max_coast_frames < 0 ||
      max_rejected_fixes < 1) {
    return absl::InvalidArgumentError(
        "strong_fix_support must be >= 2, max_coast_frames >= 0 and "
        "max_rejected_fixes >= 1");
  }
  if (!(strong_fix_confidence >= 0.0 && strong_fix_confidence <= 1.0)) {
    return absl::InvalidArgumentError(
        "strong_fix_confidence must be in [0, 1]");
  }
  if (revisit_skip_recent < 1) {
    return absl::InvalidArgumentError("revisit_skip_recent must be >= 1");
  }
  if (max_descriptors_per_frame < 1) {
    return absl::InvalidArgumentError("max_descriptors_per_frame must be >= 1");
  }
  return loop_closure.Validate();
}

absl::Status LoopClosureOptions::Validate() const {
  if (!(trigger_chi2 >= 0.0) || !std::isfinite(trigger_chi2)) {
    return absl::InvalidArgumentError(
        "loop_closure.trigger_chi2 must be finite and >= 0");
  }
  if (!(min_new_place_fraction >= 0.0 && min_new_place_fraction <= 1.0)) {
    return absl::InvalidArgumentError(
        "loop_closure.min_new_place_fraction must be in [0, 1]");
  }
  return absl::OkStatus();
}

}  // namespace topomap::engine
