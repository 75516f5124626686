#ifndef TOPOMAP_CORE_ENGINE_PERCEPTION_H_
#define TOPOMAP_CORE_ENGINE_PERCEPTION_H_

#include <memory>
#include <optional>

#include "absl/status/statusor.h"
#include "core/engine/engine_types.h"
#include "core/features/frame_features.h"
#include "core/features/front_end.h"
#include "core/localization/localizer.h"

namespace topomap::engine {

// A perception ready for the maps: descriptors with keypoints (when the
// sensor has image coordinates) and their body-frame offsets in metres.
struct Perception {
  SensorId sensor;
  features::FrameFeatures features;    // keypoints may have 0 rows
  localization::OffsetMatrix offsets;  // one row per descriptor, metres
  bool has_keypoints = false;
  bool equalized = false;  // the front end ran SIFT on the CLAHE frame
  // The frame's own altitude (SensorObservation::altitude_m), when it had
  // one: `offsets` were computed from it. Without it they use the camera
  // model's altitude, and MapState rescales them by the vehicle's tracked
  // altitude.
  std::optional<double> altitude_m;
};

// Turns one sensor's raw observations into Perceptions: the image gate, the
// pre-processing of the first paper's Figure 1 and SIFT for encoded frames;
// validation (dimension, count, finiteness) for ready-made descriptors.
//
// Created once per sensor (the undistortion remap is computed then).
// Perceive() is const and thread-safe: the server calls it for several
// vehicles at once, outside any map lock.
class SensorPipeline {
 public:
  static absl::StatusOr<std::shared_ptr<const SensorPipeline>> Create(
      const SensorConfig& config, const features::ImageGateOptions& gate,
      int max_descriptors);

  // InvalidArgument with a readable reason for any bad input: a rejected
  // image, descriptors of the wrong dimension, NaN/Inf, more than the
  // per-frame limit, keypoints not matching descriptors, an image for a
  // sensor that takes descriptors, or nothing at all.
  absl::StatusOr<Perception> Perceive(const SensorObservation& obs) const;

  const SensorConfig& config() const { return config_; }

 private:
  SensorPipeline(const SensorConfig& config,
                 const features::ImageGateOptions& gate, int max_descriptors)
      : config_(config), gate_(gate), max_descriptors_(max_descriptors) {}

  SensorConfig config_;
  features::ImageGateOptions gate_;
  int max_descriptors_;
  std::optional<features::FrontEnd> front_end_;
};

}  // namespace topomap::engine

#endif  // TOPOMAP_CORE_ENGINE_PERCEPTION_H_
