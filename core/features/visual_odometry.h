#ifndef TOPOMAP_CORE_FEATURES_VISUAL_ODOMETRY_H_
#define TOPOMAP_CORE_FEATURES_VISUAL_ODOMETRY_H_

#include <optional>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/common/camera_model.h"
#include "core/common/pose2d.h"
#include "core/features/feature_matcher.h"
#include "core/features/frame_features.h"
#include "core/features/homography_motion.h"

namespace topomap::features {

struct VisualOdometryOptions {
  MatcherOptions matcher;
  MotionOptions motion;
  // Without an altimeter reading, the ground scale (metres per pixel) is
  // tracked from the images: each step multiplies it by the motion's scale
  // change, and pulls it back toward the camera model's by this fraction,
  // which bounds the random walk of chained scale errors (a stationary
  // spread of about sigma_step / sqrt(2 * reversion)) while a swell of a
  // few hundred frames' period is followed to within about 10%. In [0, 1].
  double altitude_reversion = 0.01;

  absl::Status Validate() const;
};

struct OdometryStep {
  Pose2d pose;          // world pose after this frame
  PlanarMotion motion;  // relative to the previous frame (zero on the first)
  bool first_frame = false;
  int matches = 0;
  int inliers = 0;
  double metres_per_pixel = 0.0;  // this frame's ground scale
  // The key points did not give the motion and the frames' dense textures
  // did (RegisterDense); `motion.inliers` is then 0.
  bool dense = false;
  double dense_correlation = 0.0;  // ECC's coefficient when `dense`
};

// Frame-to-frame visual odometry for one vehicle: each frame is matched to
// the previous one (MatchFeatures, query = current), the relative motion is
// estimated (EstimatePlanarMotion: a similarity by default) and chained with
// Compose(pose, delta), the translation measured at the previous frame's
// ground scale. Each frame's ground scale is its altimeter reading over the
// focal length when it has one (`altitude_m`), otherwise the previous
// frame's times the motion's scale change (the camera rose by that factor),
// pulled toward the camera model's by `altitude_reversion`.
//
// When the key points give no motion, or one on fewer than 30 inliers
// (sand, silt, murky water), and both frames carry a dense texture, the
// frames are registered densely (RegisterDense: rotation, translation and
// the scale change);
// when that succeeds it is the step's motion, and the step says so
// (`dense`).
//
// The first frame sets the reference; its step has first_frame = true and
// the start pose. When a later frame's motion cannot be estimated, AddFrame
// returns that status, the pose does NOT move, and the new frame becomes the
// reference anyway so that the chain continues from what the camera sees
// now (one lost step costs one step of motion, not every later one).
// failures() counts such frames. A frame whose image size differs from the
// camera's is rejected with InvalidArgument and is not used as reference.
//
// Not thread-safe: one instance per vehicle, driven by one thread (or
// externally serialised).
class VisualOdometry {
 public:
  VisualOdometry(const CameraModel& camera,
                 const VisualOdometryOptions& options,
                 const Pose2d& start = {});

  absl::StatusOr<OdometryStep> AddFrame(
      FrameFeatures frame, std::optional<double> altitude_m = std::nullopt);

  const Pose2d& pose() const { return pose_; }
  // Moves the chained pose (e.g. after a map correction); the reference
  // frame is kept, so the next step is relative to the corrected pose.
  void ResetPose(const Pose2d& pose) { pose_ = pose; }

  // The ground scale of the last frame (the reference), metres per pixel.
  double metres_per_pixel() const { return metres_per_pixel_; }
  // Its ratio to the camera model's: the tracked altitude over the model's.
  double altitude_ratio() const {
    return metres_per_pixel_ / camera_.MetresPerPixel();
  }

  // Multiplies the ground scale by `factor` (> 0): the map measured it
  // (a localisation's scale, MapState::Apply).
  void RescaleGround(double factor) {
    if (factor > 0.0) metres_per_pixel_ *= factor;
  }

  int frames() const { return static_cast<int>(inlier_history_.size()); }
  int failures() const { return failures_; }

  // Persistence: the frame the next one is matched against, and a way to
  // rebuild an odometry exactly as it was (pose, reference, history).
  const std::optional<FrameFeatures>& reference() const { return reference_; }
  void Restore(const Pose2d& pose, std::optional<FrameFeatures> reference,
               std::vector<int> inlier_history, int failures,
               double metres_per_pixel) {
    pose_ = pose;
    reference_ = std::move(reference);
    inlier_history_ = std::move(inlier_history);
    failures_ = failures;
    if (metres_per_pixel > 0.0) metres_per_pixel_ = metres_per_pixel;
  }
  // Inlier count of every accepted frame so far, 0 for the first frame and
  // for failed steps.
  const std::vector<int>& inlier_history() const { return inlier_history_; }

 private:
  CameraModel camera_;
  VisualOdometryOptions options_;
  Pose2d pose_;
  std::optional<FrameFeatures> reference_;
  std::vector<int> inlier_history_;
  int failures_ = 0;
  double metres_per_pixel_;  // of the reference frame
};

}  // namespace topomap::features

#endif  // TOPOMAP_CORE_FEATURES_VISUAL_ODOMETRY_H_
