#include "core/features/front_end.h"

#include "core/common/status_macros.h"

namespace topomap::features {

absl::StatusOr<FrontEnd> FrontEnd::Create(const CameraModel& camera,
                                          const PreprocessOptions& preprocess,
                                          const SiftOptions& sift) {
  TOPOMAP_ASSIGN_OR_RETURN(Preprocessor pre,
                           Preprocessor::Create(camera, preprocess));
  TOPOMAP_ASSIGN_OR_RETURN(SiftExtractor extractor,
                           SiftExtractor::Create(sift));
  return FrontEnd(std::move(pre), std::move(extractor));
}

absl::StatusOr<FrontEndResult> FrontEnd::Extract(const cv::Mat& grey) const {
  if (preprocessor_.options().contrast == ContrastMode::kAuto) {
    return ExtractAuto(grey);
  }
  TOPOMAP_ASSIGN_OR_RETURN(cv::Mat ready, preprocessor_.Apply(grey));
  FrontEndResult out;
  TOPOMAP_ASSIGN_OR_RETURN(out.features, sift_.Extract(ready));
  out.features.texture = MakeDenseTexture(ready);
  out.equalized = preprocessor_.options().contrast == ContrastMode::kOn;
  return out;
}

absl::StatusOr<FrontEndResult> FrontEnd::ExtractAuto(
    const cv::Mat& grey) const {
  TOPOMAP_ASSIGN_OR_RETURN(cv::Mat raw, preprocessor_.Undistort(grey));
  FrontEndResult out;
  // The texture of the undistorted frame as it is: its band-pass and unit
  // scaling make it independent of the contrast treatment.
  DenseTexture texture = MakeDenseTexture(raw);
  TOPOMAP_ASSIGN_OR_RETURN(out.features, sift_.ExtractAt(raw, 0));
  out.features.texture = texture;
  if (out.features.size() >= sift_.options().max_keypoints) return out;

  TOPOMAP_ASSIGN_OR_RETURN(cv::Mat equalized, preprocessor_.Equalize(raw));
  TOPOMAP_ASSIGN_OR_RETURN(FrameFeatures eq, sift_.ExtractAt(equalized, 0));
  // A tie goes to CLAHE: the floor's ladder finds more on the equalised
  // frame when neither reached the budget.
  const cv::Mat* kept = &raw;
  if (eq.size() >= out.features.size()) {
    out.features = std::move(eq);
    out.features.texture = texture;
    out.equalized = true;
    kept = &equalized;
  }
  if (out.features.size() >= sift_.options().min_keypoints ||
      sift_.rungs() == 1) {
    return out;
  }
  TOPOMAP_ASSIGN_OR_RETURN(FrameFeatures floor, sift_.ExtractFrom(*kept, 1));
  if (floor.size() > out.features.size()) {
    out.features = std::move(floor);
    out.features.texture = texture;
    out.lowered_threshold = true;
  }
  return out;
}

}  // namespace topomap::features
