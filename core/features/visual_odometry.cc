#include "core/features/visual_odometry.h"

#include "absl/strings/str_cat.h"

namespace topomap::features {

absl::Status VisualOdometryOptions::Validate() const {
  if (absl::Status s = matcher.Validate(); !s.ok()) return s;
  return motion.Validate();
}

VisualOdometry::VisualOdometry(const CameraModel& camera,
                               const VisualOdometryOptions& options,
                               const Pose2d& start)
    : camera_(camera), options_(options), pose_(start) {}

absl::StatusOr<OdometryStep> VisualOdometry::AddFrame(FrameFeatures frame) {
  if (frame.image_width != camera_.width ||
      frame.image_height != camera_.height) {
    return absl::InvalidArgumentError(absl::StrCat(
        "odometry frame is ", frame.image_width, " x ", frame.image_height,
        ", the camera is ", camera_.width, " x ", camera_.height));
  }
  OdometryStep step;
  if (!reference_.has_value()) {
    reference_ = std::move(frame);
    inlier_history_.push_back(0);
    step.pose = pose_;
    step.first_frame = true;
    step.motion.delta = {};
    return step;
  }
  const std::vector<FeatureMatch> matches = MatchFeatures(
      frame.descriptors, reference_->descriptors, options_.matcher);
  absl::StatusOr<PlanarMotion> motion =
      EstimatePlanarMotion(reference_->keypoints, frame.keypoints, matches,
                           camera_, options_.motion);
  reference_ = std::move(frame);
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
  return step;
}

}  // namespace topomap::features
