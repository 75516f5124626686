#ifndef TOPOMAP_EVAL_REFERENCE_CHAIN_H_
#define TOPOMAP_EVAL_REFERENCE_CHAIN_H_

#include <cstdint>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <vector>

#include "absl/status/statusor.h"
#include "core/common/camera_model.h"
#include "core/common/pose2d.h"
#include "eval/scene/scenario.h"

namespace topomap::eval {

// The plain reference every evaluation number is set beside: visual
// odometry as a newcomer would write it with OpenCV, chained frame to frame
// with no map. Per frame: SIFT (OpenCV's defaults, at most max_keypoints as
// the service) on the raw grey frame, brute-force 2-NN matching against the
// previous frame with Lowe's ratio test, and a 4-DoF similarity
// (cv::estimateAffinePartial2D, RANSAC) from the previous frame's pixels to
// this one's. With at least min_inliers (and a scale change between 0.5 and
// 2, which rejects degenerate fits to a few wrong matches) the step is
// composed onto the previous pose; otherwise the step fails and the pose
// stands still (no motion), and the next frame is matched against this one.
//
// Ground scale: a frame's metres per pixel is its altitude over the camera's
// fx, the altimeter's reading when there is one, else the camera model's
// nominal altitude (no scale tracking from the images).
//
// Thread-compatible: one chain per thread.
class ReferenceChain {
 public:
  struct Options {
    int max_keypoints = 500;
    double ratio = 0.8;      // Lowe's ratio test
    double ransac_px = 3.0;  // RANSAC reprojection threshold, pixels
    int min_inliers = 8;
  };

  struct Step {
    Pose2d pose;
    bool ok = false;  // the first frame and every step with enough inliers
    int keypoints = 0;
    int inliers = 0;
  };

  // `camera` is the model the server is told; `first` the first frame's
  // pose (the prior the server gets).
  ReferenceChain(const CameraModel& camera, const Pose2d& first,
                 const Options& options);

  // Chains the next frame. `altitude_m` > 0 is the altimeter's reading;
  // 0 uses the camera model's altitude. InvalidArgument when the bytes do
  // not decode to an image of the camera's size.
  absl::StatusOr<Step> Add(const std::vector<uint8_t>& jpeg, double altitude_m);

 private:
  CameraModel camera_;
  Options options_;
  cv::Ptr<cv::SIFT> sift_;
  cv::BFMatcher matcher_;
  Pose2d pose_;
  bool started_ = false;
  std::vector<cv::KeyPoint> previous_keypoints_;
  cv::Mat previous_descriptors_;
  double previous_mpp_ = 0.0;
};

// The chain over every frame of `vehicle` in `scenario`, the very bytes
// MainFrame renders for the server (with the altimeter's reading when the
// scenario sends it), from the vehicle's first true pose.
absl::StatusOr<std::vector<ReferenceChain::Step>> RunReferenceChain(
    const Scenario& scenario, int vehicle,
    const ReferenceChain::Options& options = {});

}  // namespace topomap::eval

#endif  // TOPOMAP_EVAL_REFERENCE_CHAIN_H_
