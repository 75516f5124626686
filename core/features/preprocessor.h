#ifndef TOPOMAP_CORE_FEATURES_PREPROCESSOR_H_
#define TOPOMAP_CORE_FEATURES_PREPROCESSOR_H_

#include <opencv2/core.hpp>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/common/camera_model.h"

namespace topomap::features {

// Whether frames are equalised (CLAHE) before SIFT.
enum class ContrastMode {
  // Decided per frame from the frame itself (FrontEnd): CLAHE when the raw
  // frame does not fill SIFT's keypoint budget and CLAHE finds more.
  kAuto = 0,
  kOn = 1,   // always
  kOff = 2,  // never
};
const char* ContrastModeName(ContrastMode mode);

struct PreprocessOptions {
  // Remove lens + water-refraction distortion with the camera's calibrated
  // coefficients (a no-op when the camera has none).
  bool undistort = false;
  // Contrast-limited adaptive histogram equalisation, for the dim, hazy
  // contrast of underwater frames. Apply() equalises only for kOn; kAuto is
  // FrontEnd's decision, through Undistort() and Equalize().
  ContrastMode contrast = ContrastMode::kAuto;
  double clahe_clip_limit = 2.0;  // > 0; OpenCV's contrast limit per tile
  int clahe_tile_grid = 8;        // tiles per side, in [1, 64]

  absl::Status Validate() const;
};

// First paper, Figure 1, "pre-processed to removal distortions caused by
// water diffraction": undistortion (cv::remap through a map computed once
// from the CameraModel's intrinsics and distortion, keeping the same camera
// matrix so pixel scale and principal point are unchanged) then optional
// CLAHE.
//
// Thread-safe: Apply is const and builds its CLAHE object per call, so any
// number of threads may share one Preprocessor.
class Preprocessor {
 public:
  // InvalidArgument if the camera or the options are invalid.
  static absl::StatusOr<Preprocessor> Create(const CameraModel& camera,
                                             const PreprocessOptions& options);

  // `grey` must be CV_8UC1 of exactly camera.width x camera.height
  // (InvalidArgument otherwise). Returns a new image; when no step is
  // enabled it is a shallow copy of `grey` (shares its pixels).
  // Pixels that map outside the source after undistortion are 0.
  absl::StatusOr<cv::Mat> Apply(const cv::Mat& grey) const;
  // The two steps of Apply on their own (same contract for `grey`).
  absl::StatusOr<cv::Mat> Undistort(const cv::Mat& grey) const;
  absl::StatusOr<cv::Mat> Equalize(const cv::Mat& grey) const;

  bool undistorts() const { return !map1_.empty(); }
  const PreprocessOptions& options() const { return options_; }

 private:
  Preprocessor(const CameraModel& camera, const PreprocessOptions& options)
      : camera_(camera), options_(options) {}

  CameraModel camera_;
  PreprocessOptions options_;
  cv::Mat map1_, map2_;  // CV_16SC2 + CV_16UC1 fixed-point remap tables
};

}  // namespace topomap::features

#endif  // TOPOMAP_CORE_FEATURES_PREPROCESSOR_H_
