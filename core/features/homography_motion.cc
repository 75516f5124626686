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

// Least-squares similarity dst = s R src + t over `idx` (Umeyama 1991,
// 2-D), as a 3x3 matrix.
Eigen::Matrix3d Umeyama(const std::vector<cv::Point2f>& src,
                        const std::vector<cv::Point2f>& dst,
                        const std::vector<int>& idx) {
  Eigen::Vector2d ms = Eigen::Vector2d::Zero(), md = Eigen::Vector2d::Zero();
  for (int i : idx) {
    ms += Eigen::Vector2d(src[i].x, src[i].y);
    md += Eigen::Vector2d(dst[i].x, dst[i].y);
  }
  ms /= idx.size();
  md /= idx.size();
  double a = 0.0, b = 0.0, var = 0.0;
  for (int i : idx) {
    const Eigen::Vector2d p = Eigen::Vector2d(src[i].x, src[i].y) - ms;
    const Eigen::Vector2d q = Eigen::Vector2d(dst[i].x, dst[i].y) - md;
    a += p.dot(q);
    b += p.x() * q.y() - p.y() * q.x();
    var += p.squaredNorm();
  }
  Eigen::Matrix3d h = Eigen::Matrix3d::Identity();
  if (!(var > 0.0)) {
    h.topRightCorner<2, 1>() = md - ms;
    return h;
  }
  // s R = [[a, -b], [b, a]] / var.
  Eigen::Matrix2d sr;
  sr << a / var, -b / var, b / var, a / var;
  h.topLeftCorner<2, 2>() = sr;
  h.topRightCorner<2, 1>() = md - sr * ms;
  return h;
}

// Where the similarity `h` puts `s`, less `d`, pixels.
Eigen::Vector2d SimilarityResidual(const Eigen::Matrix3d& h,
                                   const cv::Point2f& s, const cv::Point2f& d) {
  return h.topLeftCorner<2, 2>() * Eigen::Vector2d(s.x, s.y) +
         h.topRightCorner<2, 1>() - Eigen::Vector2d(d.x, d.y);
}

std::vector<int> SimilarityInliers(const std::vector<cv::Point2f>& src,
                                   const std::vector<cv::Point2f>& dst,
                                   const Eigen::Matrix3d& h, double threshold) {
  std::vector<int> idx;
  const double t2 = threshold * threshold;
  for (int i = 0; i < static_cast<int>(src.size()); ++i) {
    if (SimilarityResidual(h, src[i], dst[i]).squaredNorm() <= t2) {
      idx.push_back(i);
    }
  }
  return idx;
}

}  // namespace

absl::StatusOr<Eigen::Matrix3d> FitSimilarity(
    const std::vector<cv::Point2f>& src, const std::vector<cv::Point2f>& dst,
    const MotionOptions& options, int* inliers) {
  cv::Mat a, mask;
  try {
    a = cv::estimateAffinePartial2D(src, dst, mask, cv::RANSAC,
                                    options.reprojection_threshold_px,
                                    options.max_iterations, options.confidence,
                                    /*refineIters=*/0);
  } catch (const cv::Exception& e) {
    return absl::NotFoundError(
        absl::StrCat("estimateAffinePartial2D failed: ", e.what()));
  }
  if (a.empty()) {
    return absl::NotFoundError(
        absl::StrCat("no similarity found from ", src.size(), " matches"));
  }
  std::vector<int> idx;
  for (int i = 0; i < mask.rows; ++i) {
    if (mask.at<uchar>(i)) idx.push_back(i);
  }
  Eigen::Matrix3d h = Eigen::Matrix3d::Identity();
  for (int r = 0; r < 2; ++r) {
    for (int c = 0; c < 3; ++c) h(r, c) = a.at<double>(r, c);
  }
  // RANSAC's model is that of its best minimal sample, and its consensus
  // at the threshold can be a percent off in scale over a narrow overlap
  // (seen at 40% overlap: a sample 2% off in scale held 65 matches, the
  // true motion 64). So the model is refined: least squares on the
  // consensus and a recount, to a fixed point (at most four rounds); then,
  // as the consensus can hold matches a few pixels off (a pebble matched
  // to its neighbour), least squares on the matches within 3 sigma of the
  // residuals (sigma from their median, as for a 2-D Gaussian: median |r|
  // = 1.177 sigma), never more than the threshold. The inlier count is the
  // final model's at the threshold.
  for (int round = 0; round < 4 && idx.size() >= 2; ++round) {
    const Eigen::Matrix3d refined = Umeyama(src, dst, idx);
    std::vector<int> recount =
        SimilarityInliers(src, dst, refined, options.reprojection_threshold_px);
    if (recount.size() < 2) break;
    h = refined;
    if (recount == idx) break;
    idx = std::move(recount);
  }
  for (int round = 0; round < 2 && idx.size() >= 8; ++round) {
    std::vector<double> r;
    r.reserve(idx.size());
    for (int i : idx) r.push_back(SimilarityResidual(h, src[i], dst[i]).norm());
    std::vector<double> sorted = r;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2,
                     sorted.end());
    const double sigma = sorted[sorted.size() / 2] / 1.177;
    const double cut =
        std::min(options.reprojection_threshold_px, std::max(0.3, 3 * sigma));
    std::vector<int> tight;
    for (size_t k = 0; k < idx.size(); ++k) {
      if (r[k] <= cut) tight.push_back(idx[k]);
    }
    if (tight.size() < std::max<size_t>(8, idx.size() / 2) ||
        tight.size() == idx.size()) {
      break;
    }
    h = Umeyama(src, dst, tight);
  }
  idx = SimilarityInliers(src, dst, h, options.reprojection_threshold_px);
  *inliers = static_cast<int>(idx.size());
  return h;
}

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
  if (model != MotionModel::kSimilarity && model != MotionModel::kHomography) {
    return absl::InvalidArgumentError(
        "motion model must be similarity or "
        "homography");
  }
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
        absl::StrCat("too few matches for the motion: ", n, " < ", needed));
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
  Eigen::Matrix3d hm;
  int inliers = 0;
  if (options.model == MotionModel::kSimilarity) {
    absl::StatusOr<Eigen::Matrix3d> sim =
        FitSimilarity(cur, prev, options, &inliers);
    if (!sim.ok()) return sim.status();
    hm = *sim;
  } else {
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
    inliers = cv::countNonZero(mask);
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) hm(r, c) = h.at<double>(r, c);
    }
  }
  if (inliers < options.min_inliers) {
    return absl::NotFoundError(absl::StrCat("motion has ", inliers,
                                            " inliers of ", n, " matches < ",
                                            options.min_inliers));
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
