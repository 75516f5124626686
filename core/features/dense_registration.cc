#include "core/features/dense_registration.h"

#include <Eigen/LU>
#include <algorithm>
#include <array>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace topomap::features {
namespace {

constexpr double kFineSigma = 1.0;    // texture pixels
constexpr double kCoarseSigma = 8.0;  // texture pixels
constexpr int kMinWidth = 32;
constexpr int kMinHeight = 24;

constexpr std::array<double, 5> kStartAnglesDeg = {-10.0, -5.0, 0.0, 5.0, 10.0};
constexpr int kRefinedStarts = 2;
constexpr double kMinCorrelation = 0.35;
constexpr double kMinPeak = 0.12;
constexpr int kEccIterations = 50;
constexpr double kEccEpsilon = 1e-4;
constexpr double kMaxAnisotropy = 1.02;

struct Start {
  double peak = 0.0;
  int angle_index = 0;
  cv::Matx23f warp;  // previous texture px -> current texture px
};

cv::Mat ToFloat(const cv::Mat& texture) {
  cv::Mat f;
  texture.convertTo(f, CV_32F, 1.0 / kTextureUnit);
  return f;
}

// The ECC warp W maps previous-texture pixels to current-texture pixels
// (current(W x) ~ previous(x)). Its start from a rotation of the current
// texture by `angle` about the centre (R) and the phase correlation's shift
// s of the rotated texture against the previous one: W = R^-1 T(s).
cv::Matx23f StartWarp(double angle_deg, const cv::Point2d& shift,
                      const cv::Point2f& centre) {
  const cv::Mat r = cv::getRotationMatrix2D(centre, angle_deg, 1.0);
  cv::Matx33d r3(r.at<double>(0, 0), r.at<double>(0, 1), r.at<double>(0, 2),
                 r.at<double>(1, 0), r.at<double>(1, 1), r.at<double>(1, 2),
                 0.0, 0.0, 1.0);
  const cv::Matx33d t(1.0, 0.0, shift.x, 0.0, 1.0, shift.y, 0.0, 0.0, 1.0);
  const cv::Matx33d w = r3.inv() * t;
  return cv::Matx23f(static_cast<float>(w(0, 0)), static_cast<float>(w(0, 1)),
                     static_cast<float>(w(0, 2)), static_cast<float>(w(1, 0)),
                     static_cast<float>(w(1, 1)), static_cast<float>(w(1, 2)));
}

}  // namespace

DenseTexture MakeDenseTexture(const cv::Mat& grey) {
  DenseTexture out;
  if (grey.empty() || grey.type() != CV_8UC1) return out;
  const int factor =
      std::max(1, static_cast<int>(std::lround(static_cast<double>(grey.cols) /
                                               kTextureTargetWidth)));
  const int width = grey.cols / factor;
  const int height = grey.rows / factor;
  if (width < kMinWidth || height < kMinHeight) return out;
  cv::Mat small;
  cv::Mat source = grey(cv::Rect(0, 0, width * factor, height * factor));
  source.convertTo(small, CV_32F);
  if (factor > 1) {
    cv::resize(small, small, cv::Size(width, height), 0.0, 0.0, cv::INTER_AREA);
  }
  cv::Mat fine, coarse;
  cv::GaussianBlur(small, fine, cv::Size(), kFineSigma);
  cv::GaussianBlur(small, coarse, cv::Size(), kCoarseSigma);
  cv::Mat band = fine - coarse;
  cv::Scalar mean, sigma;
  cv::meanStdDev(band, mean, sigma);
  const double scale = kTextureUnit / std::max(sigma[0], 1e-6);
  band.convertTo(out.image, CV_8S, scale, -mean[0] * scale);
  out.factor = factor;
  return out;
}

absl::StatusOr<DenseMotion> RegisterDense(const DenseTexture& previous,
                                          const DenseTexture& current) {
  if (previous.empty() || current.empty()) {
    return absl::InvalidArgumentError("dense registration needs two textures");
  }
  if (previous.factor != current.factor ||
      previous.image.size() != current.image.size() ||
      previous.image.type() != CV_8SC1 || current.image.type() != CV_8SC1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "textures differ: ", previous.image.cols, "x", previous.image.rows,
        " at 1/", previous.factor, " against ", current.image.cols, "x",
        current.image.rows, " at 1/", current.factor));
  }
  const cv::Mat a = ToFloat(previous.image);
  const cv::Mat b = ToFloat(current.image);
  const cv::Size size = a.size();
  const cv::Point2f centre(0.5f * size.width, 0.5f * size.height);
  cv::Mat window;
  cv::createHanningWindow(window, size, CV_32F);

  std::vector<Start> starts;
  starts.reserve(kStartAnglesDeg.size());
  try {
    for (int i = 0; i < static_cast<int>(kStartAnglesDeg.size()); ++i) {
      const cv::Mat r = cv::getRotationMatrix2D(centre, kStartAnglesDeg[i], 1);
      cv::Mat rotated;
      cv::warpAffine(b, rotated, r, size);
      // OpenCV 4.6 applies the window to its inputs in place: a copy keeps
      // `a` the same for every angle.
      cv::Mat a_copy = a.clone();
      double peak = 0.0;
      const cv::Point2d shift =
          cv::phaseCorrelate(a_copy, rotated, window, &peak);
      starts.push_back({peak, i, StartWarp(kStartAnglesDeg[i], shift, centre)});
    }
  } catch (const cv::Exception& e) {
    return absl::InternalError(
        absl::StrCat("phase correlation failed: ", e.what()));
  }
  // Strongest first; equal peaks by angle, so the order is reproducible.
  std::sort(starts.begin(), starts.end(), [](const Start& x, const Start& y) {
    if (x.peak != y.peak) return x.peak > y.peak;
    return x.angle_index < y.angle_index;
  });

  bool found = false;
  DenseMotion best;
  cv::Matx23f best_warp;
  const cv::TermCriteria criteria(
      cv::TermCriteria::COUNT | cv::TermCriteria::EPS, kEccIterations,
      kEccEpsilon);
  for (int k = 0; k < kRefinedStarts && k < static_cast<int>(starts.size());
       ++k) {
    if (starts[k].peak < kMinPeak) break;
    cv::Mat warp(starts[k].warp);
    double correlation = -1.0;
    try {
      correlation = cv::findTransformECC(a, b, warp, cv::MOTION_EUCLIDEAN,
                                         criteria, cv::noArray(), 1);
    } catch (const cv::Exception&) {
      continue;  // ECC diverged from this start: the images disagree there
    }
    if (!std::isfinite(correlation) || correlation < kMinCorrelation) continue;
    if (!found || correlation > best.correlation) {
      found = true;
      best.correlation = correlation;
      best.peak = starts[k].peak;
      best_warp = cv::Matx23f(warp);
    }
  }
  if (found) {
    // The altitude swells between frames, which a rigid motion cannot
    // follow: ECC's affine motion, started from the rigid one, measures the
    // scale change. It is kept when it correlates at least as well and is
    // a similarity to within 2% (a flat floor seen straight down).
    cv::Mat affine(best_warp);
    try {
      const double correlation = cv::findTransformECC(
          a, b, affine, cv::MOTION_AFFINE, criteria, cv::noArray(), 1);
      const cv::Matx22d m(affine.at<float>(0, 0), affine.at<float>(0, 1),
                          affine.at<float>(1, 0), affine.at<float>(1, 1));
      cv::Vec2d singular;
      cv::SVD::compute(m, singular, cv::SVD::NO_UV);
      if (std::isfinite(correlation) && correlation >= best.correlation &&
          singular[1] > 0.0 && singular[0] / singular[1] <= kMaxAnisotropy) {
        best.correlation = correlation;
        best_warp = cv::Matx23f(affine);
      }
    } catch (const cv::Exception&) {
      // The rigid motion stands.
    }
  }
  if (!found) {
    return absl::NotFoundError(
        absl::StrCat("no dense registration: the strongest phase "
                     "correlation peak is ",
                     starts.empty() ? 0.0 : starts.front().peak));
  }
  // H (current -> previous) = W^-1 at texture resolution, then in full
  // resolution pixels: x_full = f x_tex + (f - 1) / 2 (INTER_AREA's cells).
  Eigen::Matrix3d w = Eigen::Matrix3d::Identity();
  for (int r = 0; r < 2; ++r) {
    for (int c = 0; c < 3; ++c) w(r, c) = best_warp(r, c);
  }
  const double f = previous.factor;
  Eigen::Matrix3d s = Eigen::Matrix3d::Identity();
  s(0, 0) = s(1, 1) = f;
  s(0, 2) = s(1, 2) = 0.5 * (f - 1.0);
  best.homography = s * w.inverse() * s.inverse();
  return best;
}

}  // namespace topomap::features
