#ifndef TOPOMAP_CORE_FEATURES_HOMOGRAPHY_MOTION_H_
#define TOPOMAP_CORE_FEATURES_HOMOGRAPHY_MOTION_H_

#include <Eigen/Core>
#include <opencv2/core/types.hpp>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/common/camera_model.h"
#include "core/common/descriptors.h"
#include "core/common/pose2d.h"
#include "core/features/feature_matcher.h"

namespace topomap::features {

// Robust estimators offered by cv::findHomography (OpenCV 4.6).
enum class HomographyMethod {
  kRansac,        // cv::RANSAC, classic
  kRho,           // cv::RHO, PROSAC-based
  kUsacDefault,   // cv::USAC_DEFAULT
  kUsacFast,      // cv::USAC_FAST
  kUsacAccurate,  // cv::USAC_ACCURATE
  kUsacMagsac,    // cv::USAC_MAGSAC
};
const char* HomographyMethodName(HomographyMethod method);

// The model fitted to the matches between two frames.
enum class MotionModel {
  // 4 DoF (rotation, isotropic scale, translation): the physical model of a
  // down-looking camera over a floor, whose altitude may change. RANSAC on
  // 2-point samples (cv::estimateAffinePartial2D), then least squares on
  // the inliers (Umeyama's closed form) and a recount.
  kSimilarity = 0,
  // 8 DoF (cv::findHomography with `method`): for a tilted camera or a
  // floor that is not flat; the first paper's choice.
  kHomography = 1,
};

struct MotionOptions {
  MotionModel model = MotionModel::kSimilarity;
  // kHomography only. Default picked by bench/features_bench.cc
  // (BM_Homography/*): the fastest estimator that found as many inliers as
  // the others on real SIFT matches.
  HomographyMethod method = HomographyMethod::kUsacFast;
  double reprojection_threshold_px = 3.0;  // inlier distance, pixels (> 0)
  // Fewer -> NotFound (>= 4). A 4-DoF model is fixed by 2 matches, so 8
  // agreeing ones are strong support (the plain SIFT chain accepts 8 too).
  int min_inliers = 8;
  int max_iterations = 2000;  // RANSAC iterations (>= 1)
  double confidence = 0.995;  // in (0, 1)
  // |scale - 1| above this -> FailedPrecondition. A down-looking camera at a
  // steady altitude sees almost no scale change between frames.
  double max_scale_change = 0.25;  // in (0, 1)
  // |h20|, |h21| (1/pixel, after h22 = 1) above this -> FailedPrecondition:
  // a flat floor seen by a down-looking camera gives a near-affine H.
  double max_perspective = 1e-3;  // > 0

  absl::Status Validate() const;
};

// Relative motion between two frames of a down-looking camera.
struct PlanarMotion {
  Pose2d delta;  // current camera pose in the previous camera's body frame, m
  double scale = 1.0;  // sqrt|det A|, ~1 at constant altitude
  int inliers = 0;
  int matches = 0;
  Eigen::Matrix3d homography =
      Eigen::Matrix3d::Identity();  // current->previous px
};

// First paper, Figure 1: "the relative motion between frames is estimated,
// using the correlated points and the homography matrix".
//
// H maps current-frame pixels to previous-frame pixels: the fitted
// similarity [sR | t] (MotionModel::kSimilarity) or
// findHomography(current_pts, previous_pts) (kHomography). With the frame
// convention of core/common/pose2d.h, p_prev = c + R(dθ)(p_cur - c) + d/s for a
// planar rigid motion, so with H normalised to h22 = 1 and A its top-left 2x2:
//   dθ    = atan2(A10 - A01, A00 + A11)  (the rotation of A's polar
//           decomposition, the least-squares rotation closest to A; it is
//           robust to a small anisotropic scale where atan2(A10, A00) is not)
//   scale = sqrt(|det A|)
//   d     = H(c) - c, c the principal point (where the current frame's
//           centre lands in the previous frame), pixels
//   delta = {s d.x, s d.y, dθ}, s = camera.MetresPerPixel() of the
//           PREVIOUS frame (d is measured in its pixels)
// and the new pose is Compose(previous_pose, delta). `scale` > 1 means the
// current frame sees the floor smaller: the camera rose by that factor.
//
// `matches` use query = row of `current`, train = row of `previous`; they
// are handed to the estimator in increasing descriptor distance.
// Errors: invalid options/camera or out-of-range match indices ->
// InvalidArgument; fewer than max(4, min_inliers) matches ->
// FailedPrecondition; no homography found or fewer inliers than min_inliers
// -> NotFound; a degenerate H (non-finite, det A <= 0 i.e. a reflection or
// collapse, scale change or perspective beyond the limits) ->
// FailedPrecondition. Messages name the numbers. Never returns a pose on
// error. Thread-safe (a pure function; cv::findHomography keeps no state).
absl::StatusOr<PlanarMotion> EstimatePlanarMotion(
    const KeypointMatrix& previous, const KeypointMatrix& current,
    const std::vector<FeatureMatch>& matches, const CameraModel& camera,
    const MotionOptions& options);

// The similarity step of EstimatePlanarMotion: RANSAC, then least squares
// on the consensus and a recount to a fixed point, then least squares on
// the matches within 3 sigma of the residuals (sigma from their median);
// `dst` ~ s R `src` + t as a 3x3 matrix, and the final model's inlier count
// at the threshold in `inliers`. NotFound when RANSAC finds no model.
absl::StatusOr<Eigen::Matrix3d> FitSimilarity(
    const std::vector<cv::Point2f>& src, const std::vector<cv::Point2f>& dst,
    const MotionOptions& options, int* inliers);

// The decomposition above for a given H (current -> previous pixels),
// without the degeneracy checks; exposed for tests and tools.
PlanarMotion MotionFromHomography(const Eigen::Matrix3d& homography,
                                  const CameraModel& camera);

}  // namespace topomap::features

#endif  // TOPOMAP_CORE_FEATURES_HOMOGRAPHY_MOTION_H_
