#include "core/features/preprocessor.h"

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"

namespace topomap::features {

const char* ContrastModeName(ContrastMode mode) {
  switch (mode) {
    case ContrastMode::kAuto:
      return "auto";
    case ContrastMode::kOn:
      return "on";
    case ContrastMode::kOff:
      return "off";
  }
  return "unknown";
}

absl::Status PreprocessOptions::Validate() const {
  if (contrast != ContrastMode::kAuto && contrast != ContrastMode::kOn &&
      contrast != ContrastMode::kOff) {
    return absl::InvalidArgumentError("contrast mode must be auto, on or off");
  }
  if (!(clahe_clip_limit > 0.0)) {
    return absl::InvalidArgumentError("clahe_clip_limit must be > 0");
  }
  if (clahe_tile_grid < 1 || clahe_tile_grid > 64) {
    return absl::InvalidArgumentError("clahe_tile_grid must be in [1, 64]");
  }
  return absl::OkStatus();
}

absl::StatusOr<Preprocessor> Preprocessor::Create(
    const CameraModel& camera, const PreprocessOptions& options) {
  if (absl::Status s = camera.Validate(); !s.ok()) return s;
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  Preprocessor p(camera, options);
  if (options.undistort && camera.HasDistortion()) {
    const cv::Matx33d k(camera.fx, 0, camera.cx, 0, camera.fy, camera.cy, 0, 0,
                        1);
    const cv::Mat d(1, 5, CV_64F,
                    const_cast<double*>(camera.distortion.data()));
    try {
      // Same K as the new camera matrix: the undistorted frame keeps the
      // ground sampling distance the odometry assumes.
      cv::initUndistortRectifyMap(k, d, cv::noArray(), k,
                                  cv::Size(camera.width, camera.height),
                                  CV_16SC2, p.map1_, p.map2_);
    } catch (const cv::Exception& e) {
      return absl::InvalidArgumentError(
          absl::StrCat("undistortion map failed: ", e.what()));
    }
  }
  return p;
}

absl::StatusOr<cv::Mat> Preprocessor::Apply(const cv::Mat& grey) const {
  absl::StatusOr<cv::Mat> out = Undistort(grey);
  if (!out.ok() || options_.contrast != ContrastMode::kOn) return out;
  return Equalize(*out);
}

absl::StatusOr<cv::Mat> Preprocessor::Undistort(const cv::Mat& grey) const {
  if (grey.type() != CV_8UC1 || grey.cols != camera_.width ||
      grey.rows != camera_.height) {
    return absl::InvalidArgumentError(
        absl::StrCat("preprocess expects a ", camera_.width, " x ",
                     camera_.height, " 8-bit grey frame, got ", grey.cols,
                     " x ", grey.rows, " type ", grey.type()));
  }
  if (map1_.empty()) return grey;
  try {
    cv::Mat undistorted;
    cv::remap(grey, undistorted, map1_, map2_, cv::INTER_LINEAR,
              cv::BORDER_CONSTANT, 0);
    return undistorted;
  } catch (const cv::Exception& e) {
    return absl::InternalError(absl::StrCat("undistortion failed: ", e.what()));
  }
}

absl::StatusOr<cv::Mat> Preprocessor::Equalize(const cv::Mat& grey) const {
  if (grey.type() != CV_8UC1 || grey.empty()) {
    return absl::InvalidArgumentError("CLAHE expects an 8-bit grey frame");
  }
  try {
    // cv::CLAHE keeps per-call scratch buffers, so one per call keeps
    // Equalize thread-safe; creating it costs microseconds.
    cv::Ptr<cv::CLAHE> clahe = cv::createCLAHE(
        options_.clahe_clip_limit,
        cv::Size(options_.clahe_tile_grid, options_.clahe_tile_grid));
    cv::Mat equalised;
    clahe->apply(grey, equalised);
    return equalised;
  } catch (const cv::Exception& e) {
    return absl::InternalError(absl::StrCat("CLAHE failed: ", e.what()));
  }
}

}  // namespace topomap::features
