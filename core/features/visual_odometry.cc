#include "core/features/visual_odometry.h"

#include "absl/strings/str_cat.h"
#include "core/features/dense_registration.h"

namespace topomap::features {
namespace {

constexpr int kDenseBelowInliers = 30;

}  // namespace

absl::Status VisualOdometryOptions::Validate() const {
  if (absl::Status s = matcher.Validate(); !s.ok()) return s;
  if (!(altitude_reversion >= 0.0 && altitude_reversion <= 1.0)) {
    return absl::InvalidArgumentError("altitude_reversion must be in [0, 1]");
  }
  return motion.Validate();
}

VisualOdometry::VisualOdometry(const CameraModel& camera,
                               const VisualOdometryOptions& options,
                               const Pose2d& start)
    : camera_(camera),
      options_(options),
      pose_(start),
      metres_per_pixel_(camera.MetresPerPixel()) {}

absl::StatusOr<OdometryStep> VisualOdometry::AddFrame(
    FrameFeatures frame, std::optional<double> altitude_m) {
  if (frame.image_width != camera_.width ||
      frame.image_height != camera_.height) {
    return absl::InvalidArgumentError(absl::StrCat(
        "odometry frame is ", frame.image_width, " x ", frame.image_height,
        ", the camera is ", camera_.width, " x ", camera_.height));
  }
  const double model_mpp = camera_.MetresPerPixel();
  const std::optional<double> measured_mpp =
      altitude_m && *altitude_m > 0.0
          ? std::optional<double>(*altitude_m / camera_.fx)
          : std::nullopt;
  OdometryStep step;
  if (!reference_.has_value()) {
    reference_ = std::move(frame);
    inlier_history_.push_back(0);
    if (measured_mpp) metres_per_pixel_ = *measured_mpp;
    step.pose = pose_;
    step.first_frame = true;
    step.motion.delta = {};
    step.metres_per_pixel = metres_per_pixel_;
    return step;
  }
  const std::vector<FeatureMatch> matches = MatchFeatures(
      frame.descriptors, reference_->descriptors, options_.matcher);
  CameraModel at_reference = camera_;
  at_reference.metres_per_pixel = metres_per_pixel_;
  absl::StatusOr<PlanarMotion> motion =
      EstimatePlanarMotion(reference_->keypoints, frame.keypoints, matches,
                           at_reference, options_.motion);
  // Few inliers fit a motion loosely (over sand, 8-13 inliers were off by
  // up to 1.4 degrees and 1.3% in scale a step, where the textures register
  // to 0.05 degrees): below kDenseBelowInliers the textures are tried too,
  // and win when they register.
  const bool weak = !motion.ok() || motion->inliers < kDenseBelowInliers;
  if (weak && !reference_->texture.empty() && !frame.texture.empty()) {
    absl::StatusOr<DenseMotion> dense =
        RegisterDense(reference_->texture, frame.texture);
    if (dense.ok()) {
      const int match_count = static_cast<int>(matches.size());
      motion = MotionFromHomography(dense->homography, at_reference);
      motion->matches = match_count;
      step.dense = true;
      step.dense_correlation = dense->correlation;
    }
  }
  reference_ = std::move(frame);
  // This frame's ground scale: measured, or carried over (and scaled by the
  // motion when there is one), then pulled toward the model's.
  const double carried =
      motion.ok() ? metres_per_pixel_ * motion->scale : metres_per_pixel_;
  metres_per_pixel_ = measured_mpp ? *measured_mpp
                                   : carried + options_.altitude_reversion *
                                                   (model_mpp - carried);
  if (!motion.ok()) {
    ++failures_;
    inlier_history_.push_back(0);
    return motion.status();
  }
  pose_ = Compose(pose_, motion->delta);
  inlier_history_.push_back(motion->inliers);
  step.pose = pose_;
  step.motion = *motion;
  step.matches = motion->matches;
  step.inliers = motion->inliers;
  step.metres_per_pixel = metres_per_pixel_;
  return step;
}

}  // namespace topomap::features
