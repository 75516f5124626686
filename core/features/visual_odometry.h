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
  // tracked from the images, measured against a keyframe (see
  // VisualOdometry). Each new keyframe's scale is pulled back toward the
  // camera model's by this fraction, which bounds the random walk of
  // chained keyframe scales while a swell of a few hundred frames' period
  // is followed. In [0, 1].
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
// focal length when it has one (`altitude_m`). Otherwise it is measured
// against a keyframe: the keyframe's scale times the scale change of the
// similarity between the keyframe and this frame (the camera rose by that
// factor), as long as that similarity holds on at least 30 key points. Chaining
// every step's scale change adds the noise of every step (0.13-0.19% a step on
// the evaluation's scenes, with a bias of a few hundredths of a percent a step
// that no reversion can remove); measured against one keyframe, the noise of a
// whole stretch is that of one fit. When the keyframe no longer fits, this
// frame becomes the keyframe, its scale chained from the previous frame's
// and pulled toward the camera model's by `altitude_reversion` (once per
// keyframe, not per frame).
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
  // (a localisation's scale, MapState::Apply). The keyframe's is scaled
  // with it, so later frames keep the correction.
  void RescaleGround(double factor) {
    if (factor > 0.0) {
      metres_per_pixel_ *= factor;
      keyframe_metres_per_pixel_ *= factor;
    }
  }

  int frames() const { return static_cast<int>(inlier_history_.size()); }
  int failures() const { return failures_; }

  // Persistence: the frame the next one is matched against, the keyframe
  // when it is not that frame, and a way to rebuild an odometry exactly as
  // it was (pose, frames, history, scales).
  const std::optional<FrameFeatures>& reference() const { return reference_; }
  // Empty when the reference is the keyframe.
  const std::optional<FrameFeatures>& keyframe() const { return keyframe_; }
  double keyframe_metres_per_pixel() const {
    return keyframe_metres_per_pixel_;
  }
  // A `keyframe_metres_per_pixel` of 0 (a map stored before keyframes)
  // makes the reference the keyframe at the reference's scale.
  void Restore(const Pose2d& pose, std::optional<FrameFeatures> reference,
               std::optional<FrameFeatures> keyframe,
               std::vector<int> inlier_history, int failures,
               double metres_per_pixel, double keyframe_metres_per_pixel);
  // Inlier count of every accepted frame so far, 0 for the first frame and
  // for failed steps.
  const std::vector<int>& inlier_history() const { return inlier_history_; }

 private:
  // The ground scale of `frame` measured against the keyframe, given the
  // step's motion from the reference (`dense` when the textures gave it);
  // nullopt when the keyframe no longer fits.
  std::optional<double> ScaleFromKeyframe(
      const FrameFeatures& frame, const absl::StatusOr<PlanarMotion>& motion,
      bool dense) const;

  CameraModel camera_;
  VisualOdometryOptions options_;
  Pose2d pose_;
  std::optional<FrameFeatures> reference_;
  std::optional<FrameFeatures> keyframe_;  // empty: the reference is it
  std::vector<int> inlier_history_;
  int failures_ = 0;
  double metres_per_pixel_;           // of the reference frame
  double keyframe_metres_per_pixel_;  // of the keyframe
};

}  // namespace topomap::features

#endif  // TOPOMAP_CORE_FEATURES_VISUAL_ODOMETRY_H_
