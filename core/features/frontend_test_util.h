#ifndef TOPOMAP_CORE_FEATURES_FRONTEND_TEST_UTIL_H_
#define TOPOMAP_CORE_FEATURES_FRONTEND_TEST_UTIL_H_

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "core/common/camera_model.h"
#include "core/common/pose2d.h"

namespace topomap::features::test {

// A grey photograph from the opencv-doc data folder (empty if missing).
inline cv::Mat LoadGrey(const std::string& name) {
  return cv::imread(std::string(TOPOMAP_OPENCV_DATA_DIR) + "/" + name,
                    cv::IMREAD_GRAYSCALE);
}

// The frame a camera at `pose` (translation in PHOTO pixels) sees when the
// photo is the floor: frame pixel p shows photo pixel t + k R (p - c), i.e.
// core/common/pose2d.h with one photo pixel per metre and `k` photo pixels
// per frame pixel (k != 1 models an altitude change).
inline cv::Mat RenderFromPhoto(const cv::Mat& photo, const Pose2d& pose,
                               const CameraModel& camera, double k = 1.0) {
  const double c = std::cos(pose.heading) * k, s = std::sin(pose.heading) * k;
  const cv::Matx23d m(c, -s, pose.x - (c * camera.cx - s * camera.cy), s, c,
                      pose.y - (s * camera.cx + c * camera.cy));
  cv::Mat frame;
  cv::warpAffine(photo, frame, m, cv::Size(camera.width, camera.height),
                 cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, cv::BORDER_REFLECT);
  return frame;
}

}  // namespace topomap::features::test

#endif  // TOPOMAP_CORE_FEATURES_FRONTEND_TEST_UTIL_H_
