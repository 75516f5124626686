#ifndef TOPOMAP_CORE_FEATURES_FRONT_END_H_
#define TOPOMAP_CORE_FEATURES_FRONT_END_H_

#include <opencv2/core.hpp>

#include "absl/status/statusor.h"
#include "core/common/camera_model.h"
#include "core/features/frame_features.h"
#include "core/features/preprocessor.h"
#include "core/features/sift_extractor.h"

namespace topomap::features {

// What FrontEnd::Extract did to one frame.
struct FrontEndResult {
  FrameFeatures features;
  bool equalized = false;  // SIFT ran on the CLAHE frame
  // The keypoint floor lowered SIFT's contrast threshold (kAuto only).
  bool lowered_threshold = false;
};

// The first paper's Figure 1 front end for one camera: undistortion, the
// contrast treatment, and SIFT with its keypoint floor; plus the frame's
// dense texture (MakeDenseTexture of the undistorted frame), which the
// odometry registers when the key points do not match.
//
// ContrastMode::kAuto decides per frame from the frame itself: SIFT on the
// raw frame first; a frame that fills the keypoint budget (max_keypoints)
// has contrast to spare and is kept as it is (clear water: CLAHE there
// amplifies noise and costs accuracy, docs/EVALUATION.md experiment 3).
// Otherwise SIFT runs again on the CLAHE frame and the richer of the two is
// kept; then, below the floor (SiftOptions::min_keypoints), the threshold
// ladder runs on the kept image. Textured frames cost one detection; a
// hazy frame two; a featureless one up to two more.
//
// Thread-safe: Extract is const, and so are the parts it calls.
class FrontEnd {
 public:
  // InvalidArgument for a bad camera or options.
  static absl::StatusOr<FrontEnd> Create(const CameraModel& camera,
                                         const PreprocessOptions& preprocess,
                                         const SiftOptions& sift);

  // `grey`: CV_8UC1 of the camera's size (InvalidArgument otherwise).
  absl::StatusOr<FrontEndResult> Extract(const cv::Mat& grey) const;

 private:
  FrontEnd(Preprocessor preprocessor, SiftExtractor sift)
      : preprocessor_(std::move(preprocessor)), sift_(std::move(sift)) {}

  absl::StatusOr<FrontEndResult> ExtractAuto(const cv::Mat& grey) const;

  Preprocessor preprocessor_;
  SiftExtractor sift_;
};

}  // namespace topomap::features

#endif  // TOPOMAP_CORE_FEATURES_FRONT_END_H_
