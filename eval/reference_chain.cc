#include "eval/reference_chain.h"

#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace topomap::eval {

ReferenceChain::ReferenceChain(const CameraModel& camera, const Pose2d& first,
                               const Options& options)
    : camera_(camera),
      options_(options),
      sift_(cv::SIFT::create(options.max_keypoints)),
      matcher_(cv::NORM_L2),
      pose_(first) {}

absl::StatusOr<ReferenceChain::Step> ReferenceChain::Add(
    const std::vector<uint8_t>& jpeg, double altitude_m) {
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat descriptors;
  // OpenCV reports bad input by throwing; this is the file that calls it.
  try {
    const cv::Mat grey = cv::imdecode(jpeg, cv::IMREAD_GRAYSCALE);
    if (grey.cols != camera_.width || grey.rows != camera_.height) {
      return absl::InvalidArgumentError(
          "reference chain: the frame is not an image of the camera's size");
    }
    sift_->detectAndCompute(grey, cv::noArray(), keypoints, descriptors);
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(e.what());
  }
  CameraModel at = camera_;
  if (altitude_m > 0) at.altitude_m = altitude_m;
  const double mpp = at.MetresPerPixel();

  Step step;
  step.keypoints = static_cast<int>(keypoints.size());
  step.ok = !started_;
  if (started_ && !previous_descriptors_.empty() && !descriptors.empty() &&
      previous_keypoints_.size() >= 2 && keypoints.size() >= 2) {
    std::vector<std::vector<cv::DMatch>> knn;
    matcher_.knnMatch(previous_descriptors_, descriptors, knn, 2);
    std::vector<cv::Point2f> from, to;
    for (const auto& m : knn) {
      if (m.size() == 2 && m[0].distance < options_.ratio * m[1].distance) {
        from.push_back(previous_keypoints_[m[0].queryIdx].pt);
        to.push_back(keypoints[m[0].trainIdx].pt);
      }
    }
    if (static_cast<int>(from.size()) >= options_.min_inliers) {
      std::vector<uchar> inliers;
      // Previous frame's pixels -> this frame's; inverted below.
      const cv::Mat m = cv::estimateAffinePartial2D(
          from, to, inliers, cv::RANSAC, options_.ransac_px);
      step.inliers = cv::countNonZero(inliers);
      // A similarity that halves or doubles the ground scale between two
      // frames is a RANSAC fit to a few wrong matches, not a motion.
      const double scale =
          m.empty() ? 0.0 : std::hypot(m.at<double>(0, 0), m.at<double>(1, 0));
      if (!m.empty() && step.inliers >= options_.min_inliers && scale > 0.5 &&
          scale < 2.0) {
        cv::Mat inv;
        cv::invertAffineTransform(m, inv);
        // This frame's pixel p shows the previous frame's pixel A p + b.
        // Its centre c lands at A c + b there, so the pose moves by
        // s_prev R(prev heading) (A c + b - c) and turns by A's angle.
        const Eigen::Vector2d c = camera_.PrincipalPoint();
        const Eigen::Vector2d q(
            inv.at<double>(0, 0) * c.x() + inv.at<double>(0, 1) * c.y() +
                inv.at<double>(0, 2),
            inv.at<double>(1, 0) * c.x() + inv.at<double>(1, 1) * c.y() +
                inv.at<double>(1, 2));
        const Eigen::Vector2d t =
            pose_.translation() + previous_mpp_ * pose_.rotation() * (q - c);
        const double turn =
            std::atan2(inv.at<double>(1, 0), inv.at<double>(0, 0));
        pose_ = {t.x(), t.y(), WrapAngle(pose_.heading + turn)};
        step.ok = true;
      }
    }
  }
  started_ = true;
  previous_keypoints_ = std::move(keypoints);
  previous_descriptors_ = descriptors;
  previous_mpp_ = mpp;
  step.pose = pose_;
  return step;
}

absl::StatusOr<std::vector<ReferenceChain::Step>> RunReferenceChain(
    const Scenario& scenario, int vehicle,
    const ReferenceChain::Options& options) {
  const VehicleTrack& t = scenario.vehicles().at(vehicle);
  std::vector<ReferenceChain::Step> steps;
  if (t.frames() == 0) return steps;
  ReferenceChain chain(scenario.MainCamera(), t.poses[0], options);
  const bool altimeter = scenario.options().send_altimeter;
  steps.reserve(t.frames());
  for (int i = 0; i < t.frames(); ++i) {
    const SensorFrame f = scenario.MainFrame(vehicle, i);
    auto step = chain.Add(f.jpeg, altimeter ? f.altimeter_m : 0.0);
    if (!step.ok()) return step.status();
    steps.push_back(*step);
  }
  return steps;
}

}  // namespace topomap::eval
