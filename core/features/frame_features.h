#ifndef TOPOMAP_CORE_FEATURES_FRAME_FEATURES_H_
#define TOPOMAP_CORE_FEATURES_FRAME_FEATURES_H_

#include <vector>

#include "core/common/descriptors.h"
#include "core/features/dense_registration.h"

namespace topomap::features {

// The SIFT keypoints of one frame. Row i of `keypoints`, row i of
// `descriptors` and `scales[i]` describe the same keypoint; rows are sorted
// by decreasing detector response. Thread-compatible value type.
struct FrameFeatures {
  KeypointMatrix keypoints;      // N x 2, pixels (x right, y down)
  DescriptorMatrix descriptors;  // N x 128, float (SIFT, L2-normalised*512)
  std::vector<float>
      scales;           // N keypoint diameters, pixels (cv::KeyPoint::size)
  int image_width = 0;  // size of the frame they came from, pixels
  int image_height = 0;
  // The frame's fine texture, what odometry registers when the key points
  // do not match (empty for frames given as descriptors).
  DenseTexture texture;

  int size() const { return static_cast<int>(keypoints.rows()); }
};

}  // namespace topomap::features

#endif  // TOPOMAP_CORE_FEATURES_FRAME_FEATURES_H_
