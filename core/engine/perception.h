#ifndef TOPOMAP_CORE_ENGINE_PERCEPTION_H_
#define TOPOMAP_CORE_ENGINE_PERCEPTION_H_

#include <memory>
#include <optional>

#include "absl/status/statusor.h"
#include "core/common/memory_budget.h"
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

// Bytes one encoded frame may take while it is decoded and run through the
// front end, per pixel its header declares: the 8-bit frame, its CLAHE and
// undistorted copies, and SIFT's float scale space (OpenCV 4.6 doubles the
// image first, then keeps 6 Gaussian and 5 difference-of-Gaussian images
// per octave: 11 x 4 B x 4 x 4/3 = 235 B/px). Measured peaks were 234-240
// B/px for 512^2 to 2048^2 frames (bench/perception_memory_bench, VmHWM;
// docs/SECURITY.md), so this leaves about 15% to spare.
inline constexpr int64_t kPerceptionBytesPerPixel = 274;

// Turns one sensor's raw observations into Perceptions: the image gate, the
// pre-processing of the first paper's Figure 1 and SIFT for encoded frames;
// validation (dimension, count, finiteness) for ready-made descriptors.
//
// Created once per sensor (the undistortion remap is computed then).
// Perceive() is const and thread-safe: the server calls it for several
// vehicles at once, outside any map lock.
class SensorPipeline {
 public:
  // InvalidArgument for a bad config, or a camera whose size is outside
  // the gate's [min, max] (no frame of it could pass).
  static absl::StatusOr<std::shared_ptr<const SensorPipeline>> Create(
      const SensorConfig& config, const features::ImageGateOptions& gate,
      int max_descriptors);

  // InvalidArgument with a readable reason for any bad input: a rejected
  // image (the gate, or a header whose size is not the camera's: both are
  // checked before anything is decoded), descriptors of the wrong
  // dimension, NaN/Inf, more than the per-frame limit, keypoints not
  // matching descriptors, an image for a sensor that takes descriptors, or
  // nothing at all.
  //
  // An image reserves kPerceptionBytesPerPixel x its declared pixels from
  // `budget` (when not null) before it is decoded, and gives them back
  // before returning; ResourceExhausted, with the numbers, when they do not
  // fit.
  absl::StatusOr<Perception> Perceive(const SensorObservation& obs,
                                      MemoryBudget* budget = nullptr) const;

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
