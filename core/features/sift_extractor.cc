#include "core/features/sift_extractor.h"

#include <algorithm>
#include <numeric>

#include "absl/strings/str_cat.h"

namespace topomap::features {

absl::Status SiftOptions::Validate() const {
  if (max_keypoints < 1) {
    return absl::InvalidArgumentError("sift max_keypoints must be >= 1");
  }
  if (octave_layers < 1) {
    return absl::InvalidArgumentError("sift octave_layers must be >= 1");
  }
  if (!(contrast_threshold > 0.0)) {
    return absl::InvalidArgumentError("sift contrast_threshold must be > 0");
  }
  if (!(edge_threshold > 1.0)) {
    return absl::InvalidArgumentError("sift edge_threshold must be > 1");
  }
  if (!(sigma > 0.0))
    return absl::InvalidArgumentError("sift sigma must be > 0");
  return absl::OkStatus();
}

absl::StatusOr<SiftExtractor> SiftExtractor::Create(
    const SiftOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  cv::Ptr<cv::SIFT> sift;
  try {
    sift = cv::SIFT::create(options.max_keypoints, options.octave_layers,
                            options.contrast_threshold, options.edge_threshold,
                            options.sigma);
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(absl::StrCat("SIFT: ", e.what()));
  }
  return SiftExtractor(options, std::move(sift));
}

absl::StatusOr<FrameFeatures> SiftExtractor::Extract(
    const cv::Mat& grey) const {
  if (grey.empty() || grey.type() != CV_8UC1) {
    return absl::InvalidArgumentError(
        absl::StrCat("SIFT expects a non-empty 8-bit grey image, got ",
                     grey.cols, " x ", grey.rows, " type ", grey.type()));
  }
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat descriptors;
  try {
    sift_->detectAndCompute(grey, cv::noArray(), keypoints, descriptors);
  } catch (const cv::Exception& e) {
    return absl::InternalError(absl::StrCat("SIFT failed: ", e.what()));
  }
  // nfeatures already trims to the strongest, but ties at the cut and
  // orientation duplicates can leave a few more; sort and cut exactly.
  std::vector<int> order(keypoints.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    return keypoints[a].response > keypoints[b].response;
  });
  const int n = std::min<int>(order.size(), options_.max_keypoints);

  FrameFeatures f;
  f.image_width = grey.cols;
  f.image_height = grey.rows;
  f.keypoints.resize(n, 2);
  f.descriptors.resize(n, descriptors.empty() ? 128 : descriptors.cols);
  f.scales.resize(n);
  for (int i = 0; i < n; ++i) {
    const int k = order[i];
    f.keypoints(i, 0) = keypoints[k].pt.x;
    f.keypoints(i, 1) = keypoints[k].pt.y;
    f.scales[i] = keypoints[k].size;
    const float* row = descriptors.ptr<float>(k);
    std::copy(row, row + descriptors.cols, f.descriptors.row(i).data());
  }
  return f;
}

}  // namespace topomap::features
