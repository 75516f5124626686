#ifndef TOPOMAP_CORE_COMMON_DESCRIPTORS_H_
#define TOPOMAP_CORE_COMMON_DESCRIPTORS_H_

#include <Eigen/Core>

namespace topomap {

// One descriptor per row (SIFT: 128 columns), float, row-major so that a row
// is contiguous and a frame's descriptors can be handed to Eigen products and
// to OpenCV (cv::Mat header over the same memory) without copies.
using DescriptorMatrix =
    Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Image coordinates of keypoints, one per row: (x, y) in pixels.
using KeypointMatrix = Eigen::Matrix<float, Eigen::Dynamic, 2, Eigen::RowMajor>;

}  // namespace topomap

#endif  // TOPOMAP_CORE_COMMON_DESCRIPTORS_H_
