#include "core/features/visual_odometry.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/features/dense_registration.h"

namespace topomap::features {
namespace {

constexpr int kDenseBelowInliers = 30;
// A frame's scale is measured against the keyframe while their similarity
// holds on this many key points, and on this share of the step's own: a fit
// to the thin strip that a far keyframe still shares is poorly conditioned
// in scale (a 9-frame-old keyframe gave 4% off on 30-odd inliers, where a
// step's fit is within 0.2%).
constexpr int kKeyframeMinInliers = 30;
constexpr double kKeyframeMinInlierShare = 1.0 / 3.0;
// ... and while the keyframe's scale agrees with the one chained from the
// reference this closely (the chain drifts by a few tenths of a percent
// over a keyframe's life; a wrong fit is off by percents).
constexpr double kKeyframeMaxDisagreement = 0.02;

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
      metres_per_pixel_(camera.MetresPerPixel()),
      keyframe_metres_per_pixel_(camera.MetresPerPixel()) {}

void VisualOdometry::Restore(const Pose2d& pose,
                             std::optional<FrameFeatures> reference,
                             std::optional<FrameFeatures> keyframe,
                             std::vector<int> inlier_history, int failures,
                             double metres_per_pixel,
                             double keyframe_metres_per_pixel) {
  pose_ = pose;
  reference_ = std::move(reference);
  inlier_history_ = std::move(inlier_history);
  failures_ = failures;
  if (metres_per_pixel > 0.0) metres_per_pixel_ = metres_per_pixel;
  if (keyframe_metres_per_pixel > 0.0) {
    keyframe_ = std::move(keyframe);
    keyframe_metres_per_pixel_ = keyframe_metres_per_pixel;
  } else {
    keyframe_.reset();
    keyframe_metres_per_pixel_ = metres_per_pixel_;
  }
}

std::optional<double> VisualOdometry::ScaleFromKeyframe(
    const FrameFeatures& frame, const absl::StatusOr<PlanarMotion>& motion,
    bool dense) const {
  // The keyframe's scale is checked against the chain's, so a step without
  // a key-point fit takes a new keyframe.
  if (dense || !motion.ok() || motion->inliers < kKeyframeMinInliers) {
    return std::nullopt;
  }
  const double chained = metres_per_pixel_ * motion->scale;
  // The reference is the keyframe: the step's own fit measured it.
  if (!keyframe_.has_value()) return chained;
  CameraModel at_keyframe = camera_;
  at_keyframe.metres_per_pixel = keyframe_metres_per_pixel_;
  const std::vector<FeatureMatch> matches = MatchFeatures(
      frame.descriptors, keyframe_->descriptors, options_.matcher);
  absl::StatusOr<PlanarMotion> fit =
      EstimatePlanarMotion(keyframe_->keypoints, frame.keypoints, matches,
                           at_keyframe, options_.motion);
  if (!fit.ok() || fit->inliers < kKeyframeMinInliers ||
      fit->inliers < kKeyframeMinInlierShare * motion->inliers) {
    return std::nullopt;
  }
  const double measured = keyframe_metres_per_pixel_ * fit->scale;
  if (std::abs(measured / chained - 1.0) > kKeyframeMaxDisagreement) {
    return std::nullopt;
  }
  return measured;
}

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
    keyframe_.reset();
    inlier_history_.push_back(0);
    if (measured_mpp) metres_per_pixel_ = *measured_mpp;
    keyframe_metres_per_pixel_ = metres_per_pixel_;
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
  // This frame's ground scale: measured by an altimeter, or against the
  // keyframe; when the keyframe no longer fits, this frame is the new one,
  // its scale carried over from the reference (and scaled by the motion
  // when there is one), then pulled toward the model's.
  const std::optional<double> from_keyframe =
      measured_mpp ? std::nullopt
                   : ScaleFromKeyframe(frame, motion, step.dense);
  if (from_keyframe) {
    metres_per_pixel_ = *from_keyframe;
    // The keyframe stays; when it was the reference, it is kept apart.
    if (!keyframe_.has_value()) keyframe_ = std::move(reference_);
  } else {
    const double carried =
        motion.ok() ? metres_per_pixel_ * motion->scale : metres_per_pixel_;
    metres_per_pixel_ = measured_mpp ? *measured_mpp
                                     : carried + options_.altitude_reversion *
                                                     (model_mpp - carried);
    keyframe_.reset();
    keyframe_metres_per_pixel_ = metres_per_pixel_;
  }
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
  step.metres_per_pixel = metres_per_pixel_;
  return step;
}

}  // namespace topomap::features
