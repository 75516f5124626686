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
#include "absl/types/span.h"

namespace topomap::features {
namespace {

constexpr double kFineSigma = 1.0;    // texture pixels
constexpr double kCoarseSigma = 8.0;  // texture pixels
constexpr int kMinWidth = 32;
constexpr int kMinHeight = 24;

constexpr std::array<double, 5> kStartAnglesDeg = {-10.0, -5.0, 0.0, 5.0, 10.0};
// Around a guess (RegisterDenseNear): its angle and scale each one step off.
constexpr std::array<double, 3> kNearAnglesDeg = {-5.0, 0.0, 5.0};
constexpr std::array<double, 3> kNearScales = {1.0 / 1.08, 1.0, 1.08};
constexpr int kRefinedStarts = 2;
constexpr double kMinCorrelation = 0.35;
constexpr double kMinPeak = 0.12;
// A start this strong, which ECC only polishes (it stays within
// kStrongStartMaxMovePx of it), is accepted from a lower correlation: where
// independent sensor noise in each frame dominates a faint texture (sand
// in harbour water), ECC's correlation of the whole frames stays at
// 0.25-0.34 for the right motion while the phase correlation, which weighs
// every frequency alike, still peaks at 0.54-0.73. Measured over 18
// generated scenes (four seabeds, levels 0-4, steps of 10-30%): of 17,344
// searches of pairs of frames 5 m or more apart (RegisterDense's and
// RegisterDenseNear's), no refined start that stayed within 5 px reached
// a peak of 0.3 (the largest 0.29); the right registrations of later
// passes at level 2 went from 1,473 to 1,533 of 1,536.
constexpr double kStrongPeak = 0.4;
constexpr double kStrongPeakMinCorrelation = 0.2;
constexpr double kStrongStartMaxMovePx = 2.0;
constexpr int kEccIterations = 50;
constexpr double kEccEpsilon = 1e-4;
constexpr double kMaxAnisotropy = 1.02;

struct Start {
  double peak = 0.0;
  int index = 0;  // in the order tried, for reproducible ties
  int scale_index = 0;
  cv::Matx23f warp;  // previous texture px -> (scaled) current texture px
};

// The current texture resampled by `scale` about the centre (ECC's
// Euclidean motion has no scale), and the map from current texture px to
// its px.
struct ScaledTexture {
  cv::Mat image;
  cv::Matx33d to_scaled = cv::Matx33d::eye();
};

// A texture-resolution motion W (previous -> current px) as the
// full-resolution homography current -> previous: x_full = f x_tex +
// (f - 1) / 2 (INTER_AREA's cells).
Eigen::Matrix3d FullResolutionHomography(const cv::Matx33d& w, int factor) {
  Eigen::Matrix3d e = Eigen::Matrix3d::Identity();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) e(r, c) = w(r, c);
  }
  const double f = factor;
  Eigen::Matrix3d s = Eigen::Matrix3d::Identity();
  s(0, 0) = s(1, 1) = f;
  s(0, 2) = s(1, 2) = 0.5 * (f - 1.0);
  return s * e.inverse() * s.inverse();
}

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

// How far `refined` moves the texture's centre from where `start` puts it,
// in texture pixels.
double CentreMove(const cv::Matx23f& start, const cv::Matx23f& refined,
                  const cv::Point2f& centre) {
  const cv::Vec3f c(centre.x, centre.y, 1.0f);
  const cv::Vec2f d = refined * c - start * c;
  return std::hypot(d[0], d[1]);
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

namespace {

absl::Status CheckTextures(const DenseTexture& previous,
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
  return absl::OkStatus();
}

// The search of RegisterDense over `scaled` (the current texture, resampled
// per scale) and `angles`: the texture-resolution motion previous ->
// current px, its correlation and its start's peak.
absl::StatusOr<DenseMotion> Search(const cv::Mat& a,
                                   const std::vector<ScaledTexture>& scaled,
                                   absl::Span<const double> angles_deg,
                                   cv::Matx33d* warp_out) {
  const cv::Size size = a.size();
  const cv::Point2f centre(0.5f * size.width, 0.5f * size.height);
  cv::Mat window;
  cv::createHanningWindow(window, size, CV_32F);

  std::vector<Start> starts;
  starts.reserve(scaled.size() * angles_deg.size());
  try {
    for (int k = 0; k < static_cast<int>(scaled.size()); ++k) {
      for (double angle : angles_deg) {
        const cv::Mat r = cv::getRotationMatrix2D(centre, angle, 1);
        cv::Mat rotated;
        cv::warpAffine(scaled[k].image, rotated, r, size);
        // OpenCV 4.6 applies the window to its inputs in place: a copy
        // keeps `a` the same for every angle.
        cv::Mat a_copy = a.clone();
        double peak = 0.0;
        const cv::Point2d shift =
            cv::phaseCorrelate(a_copy, rotated, window, &peak);
        starts.push_back({peak, static_cast<int>(starts.size()), k,
                          StartWarp(angle, shift, centre)});
      }
    }
  } catch (const cv::Exception& e) {
    return absl::InternalError(
        absl::StrCat("phase correlation failed: ", e.what()));
  }
  // Strongest first; equal peaks in the order tried, so the order is
  // reproducible.
  std::sort(starts.begin(), starts.end(), [](const Start& x, const Start& y) {
    if (x.peak != y.peak) return x.peak > y.peak;
    return x.index < y.index;
  });

  bool found = false;
  DenseMotion best;
  cv::Matx23f best_warp;
  int best_scale = 0;
  const cv::TermCriteria criteria(
      cv::TermCriteria::COUNT | cv::TermCriteria::EPS, kEccIterations,
      kEccEpsilon);
  for (int k = 0; k < kRefinedStarts && k < static_cast<int>(starts.size());
       ++k) {
    if (starts[k].peak < kMinPeak) break;
    const cv::Mat& b = scaled[starts[k].scale_index].image;
    cv::Mat warp(starts[k].warp);
    double correlation = -1.0;
    try {
      correlation = cv::findTransformECC(a, b, warp, cv::MOTION_EUCLIDEAN,
                                         criteria, cv::noArray(), 1);
    } catch (const cv::Exception&) {
      continue;  // ECC diverged from this start: the images disagree there
    }
    if (!std::isfinite(correlation)) continue;
    const bool confirms_strong_start =
        starts[k].peak >= kStrongPeak &&
        correlation >= kStrongPeakMinCorrelation &&
        CentreMove(starts[k].warp, cv::Matx23f(warp), centre) <=
            kStrongStartMaxMovePx;
    if (correlation < kMinCorrelation && !confirms_strong_start) continue;
    if (!found || correlation > best.correlation) {
      found = true;
      best.correlation = correlation;
      best.peak = starts[k].peak;
      best_warp = cv::Matx23f(warp);
      best_scale = starts[k].scale_index;
    }
  }
  if (!found) {
    return absl::NotFoundError(
        absl::StrCat("no dense registration: the strongest phase "
                     "correlation peak is ",
                     starts.empty() ? 0.0 : starts.front().peak));
  }
  // The altitude swells between frames, which a rigid motion cannot
  // follow: ECC's affine motion, started from the rigid one, measures the
  // scale change. It is kept when it correlates at least as well and is
  // a similarity to within 2% (a flat floor seen straight down).
  const cv::Mat& b = scaled[best_scale].image;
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
  // Previous px -> scaled current px, then back to current px.
  const cv::Matx33d w(best_warp(0, 0), best_warp(0, 1), best_warp(0, 2),
                      best_warp(1, 0), best_warp(1, 1), best_warp(1, 2), 0.0,
                      0.0, 1.0);
  *warp_out = scaled[best_scale].to_scaled.inv() * w;
  return best;
}

}  // namespace

absl::StatusOr<DenseMotion> RegisterDense(const DenseTexture& previous,
                                          const DenseTexture& current) {
  if (absl::Status s = CheckTextures(previous, current); !s.ok()) return s;
  const cv::Mat a = ToFloat(previous.image);
  std::vector<ScaledTexture> scaled = {{ToFloat(current.image)}};
  cv::Matx33d warp;
  absl::StatusOr<DenseMotion> motion =
      Search(a, scaled, kStartAnglesDeg, &warp);
  if (!motion.ok()) return motion;
  motion->homography = FullResolutionHomography(warp, previous.factor);
  return motion;
}

absl::StatusOr<DenseMotion> RegisterDenseNear(const DenseTexture& reference,
                                              const DenseTexture& current,
                                              double angle_rad, double scale) {
  if (absl::Status s = CheckTextures(reference, current); !s.ok()) return s;
  if (!std::isfinite(angle_rad) || !(scale > 0.25 && scale < 4.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("a guess of ", angle_rad, " rad at scale ", scale,
                     " is not a camera's motion"));
  }
  const cv::Mat a = ToFloat(reference.image);
  const cv::Mat b = ToFloat(current.image);
  const cv::Size size = a.size();
  const cv::Point2f centre(0.5f * size.width, 0.5f * size.height);
  // The guess turns current px by the motion's rotation: in image
  // coordinates (y down) a rotation by dtheta is OpenCV's angle -dtheta.
  const double guess_deg = -angle_rad * 180.0 / M_PI;
  std::vector<double> angles;
  for (double a_deg : kNearAnglesDeg) angles.push_back(guess_deg + a_deg);
  std::vector<ScaledTexture> scaled;
  for (double factor : kNearScales) {
    const double sc = scale * factor;
    const cv::Mat m = cv::getRotationMatrix2D(centre, 0.0, sc);
    ScaledTexture t;
    cv::warpAffine(b, t.image, m, size);
    t.to_scaled =
        cv::Matx33d(m.at<double>(0, 0), m.at<double>(0, 1), m.at<double>(0, 2),
                    m.at<double>(1, 0), m.at<double>(1, 1), m.at<double>(1, 2),
                    0.0, 0.0, 1.0);
    scaled.push_back(std::move(t));
  }
  cv::Matx33d warp;
  absl::StatusOr<DenseMotion> motion = Search(a, scaled, angles, &warp);
  if (!motion.ok()) return motion;
  motion->homography = FullResolutionHomography(warp, reference.factor);
  return motion;
}

}  // namespace topomap::features
