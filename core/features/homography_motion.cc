#include "core/features/homography_motion.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <numeric>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace topomap::features {
namespace {

int CvMethod(HomographyMethod m) {
  switch (m) {
    case HomographyMethod::kRansac:
      return cv::RANSAC;
    case HomographyMethod::kRho:
      return cv::RHO;
    case HomographyMethod::kUsacDefault:
      return cv::USAC_DEFAULT;
    case HomographyMethod::kUsacFast:
      return cv::USAC_FAST;
    case HomographyMethod::kUsacAccurate:
      return cv::USAC_ACCURATE;
    case HomographyMethod::kUsacMagsac:
      return cv::USAC_MAGSAC;
  }
  return cv::RANSAC;
}

}  // namespace

const char* HomographyMethodName(HomographyMethod method) {
  switch (method) {
    case HomographyMethod::kRansac:
      return "RANSAC";
    case HomographyMethod::kRho:
      return "RHO";
    case HomographyMethod::kUsacDefault:
      return "USAC_DEFAULT";
    case HomographyMethod::kUsacFast:
      return "USAC_FAST";
    case HomographyMethod::kUsacAccurate:
      return "USAC_ACCURATE";
    case HomographyMethod::kUsacMagsac:
      return "USAC_MAGSAC";
  }
  return "unknown";
}

absl::Status MotionOptions::Validate() const {
  if (!(reprojection_threshold_px > 0.0)) {
    return absl::InvalidArgumentError("reprojection_threshold_px must be > 0");
  }
  if (min_inliers < 4)
    return absl::InvalidArgumentError("min_inliers must be >= 4");
  if (max_iterations < 1) {
    return absl::InvalidArgumentError("max_iterations must be >= 1");
  }
  if (!(confidence > 0.0 && confidence < 1.0)) {
    return absl::InvalidArgumentError("confidence must be in (0, 1)");
  }
  if (!(max_scale_change > 0.0 && max_scale_change < 1.0)) {
    return absl::InvalidArgumentError("max_scale_change must be in (0, 1)");
  }
  if (!(max_perspective > 0.0)) {
    return absl::InvalidArgumentError("max_perspective must be > 0");
  }
  return absl::OkStatus();
}

PlanarMotion MotionFromHomography(const Eigen::Matrix3d& homography,
                                  const CameraModel& camera) {
  PlanarMotion m;
  m.homography = homography / homography(2, 2);
  const Eigen::Matrix2d a = m.homography.topLeftCorner<2, 2>();
  m.scale = std::sqrt(std::abs(a.determinant()));
  const double dtheta = std::atan2(a(1, 0) - a(0, 1), a(0, 0) + a(1, 1));
  const Eigen::Vector2d c = camera.PrincipalPoint();
  const Eigen::Vector3d hc = m.homography * Eigen::Vector3d(c.x(), c.y(), 1.0);
  const Eigen::Vector2d d = hc.head<2>() / hc.z() - c;
  const double s = camera.MetresPerPixel();
  m.delta = {s * d.x(), s * d.y(), WrapAngle(dtheta)};
  return m;
}

absl::StatusOr<PlanarMotion> EstimatePlanarMotion(
    const KeypointMatrix& previous, const KeypointMatrix& current,
    const std::vector<FeatureMatch>& matches, const CameraModel& camera,
    const MotionOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (absl::Status s = camera.Validate(); !s.ok()) return s;
  const int needed = std::max(4, options.min_inliers);
  const int n = static_cast<int>(matches.size());
  if (n < needed) {
    return absl::FailedPreconditionError(
        absl::StrCat("too few matches for a homography: ", n, " < ", needed));
  }
  for (int i = 0; i < n; ++i) {
    const FeatureMatch& m = matches[i];
    if (m.query < 0 || m.query >= current.rows() || m.train < 0 ||
        m.train >= previous.rows()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "match ", i, " (", m.query, " -> ", m.train, ") is out of range for ",
          current.rows(), " current and ", previous.rows(),
          " previous keypoints"));
    }
  }
  // Best descriptor distance first: RHO's PROSAC sampler draws from the
  // head of the list, and the others do not care about the order.
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    return matches[a].distance < matches[b].distance;
  });
  std::vector<cv::Point2f> cur(n), prev(n);
  for (int i = 0; i < n; ++i) {
    const FeatureMatch& m = matches[order[i]];
    cur[i] = {current(m.query, 0), current(m.query, 1)};
    prev[i] = {previous(m.train, 0), previous(m.train, 1)};
  }
  cv::Mat h, mask;
  try {
    h = cv::findHomography(cur, prev, CvMethod(options.method),
                           options.reprojection_threshold_px, mask,
                           options.max_iterations, options.confidence);
  } catch (const cv::Exception& e) {
    return absl::NotFoundError(
        absl::StrCat("findHomography failed: ", e.what()));
  }
  if (h.empty()) {
    return absl::NotFoundError(
        absl::StrCat("no homography found from ", n, " matches with ",
                     HomographyMethodName(options.method)));
  }
  const int inliers = cv::countNonZero(mask);
  if (inliers < options.min_inliers) {
    return absl::NotFoundError(absl::StrCat("homography has ", inliers,
                                            " inliers of ", n, " matches < ",
                                            options.min_inliers));
  }
  Eigen::Matrix3d hm;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) hm(r, c) = h.at<double>(r, c);
  }
  if (!hm.allFinite() || std::abs(hm(2, 2)) < 1e-12) {
    return absl::FailedPreconditionError("degenerate homography: not finite");
  }
  hm /= hm(2, 2);
  const double det = hm.topLeftCorner<2, 2>().determinant();
  if (!(det > 0.0)) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "degenerate homography: det A = %g (reflection or collapse)", det));
  }
  const double persp = std::max(std::abs(hm(2, 0)), std::abs(hm(2, 1)));
  if (persp > options.max_perspective) {
    return absl::FailedPreconditionError(
        absl::StrFormat("degenerate homography: perspective term %g > %g",
                        persp, options.max_perspective));
  }
  PlanarMotion motion = MotionFromHomography(hm, camera);
  if (std::abs(motion.scale - 1.0) > options.max_scale_change) {
    return absl::FailedPreconditionError(
        absl::StrFormat("degenerate homography: scale %g is beyond 1 +- %g",
                        motion.scale, options.max_scale_change));
  }
  motion.inliers = inliers;
  motion.matches = n;
  return motion;
}

}  // namespace topomap::features
