#include "core/optimization/pose_graph_test_util.h"

#include <cmath>
#include <random>

namespace topomap::optimization::testing {

std::vector<Pose2d> SquareLoop(int per_side, double side_m,
                               const Pose2d& origin) {
  std::vector<Pose2d> out;
  const double step = side_m / per_side;
  Pose2d p = origin;
  for (int side = 0; side < 4; ++side) {
    for (int i = 0; i < per_side; ++i) {
      out.push_back(p);
      // The last step of a side turns at the corner.
      const double turn = i == per_side - 1 ? M_PI / 2 : 0.0;
      p = Compose(p, {step, 0.0, turn});
    }
  }
  return out;
}

std::vector<Pose2d> Lawnmower(int lanes, int per_lane, double step_m,
                              double spacing_m) {
  std::vector<Pose2d> out;
  for (int lane = 0; lane < lanes; ++lane) {
    const bool forward = lane % 2 == 0;
    for (int i = 0; i < per_lane; ++i) {
      const int k = forward ? i : per_lane - 1 - i;
      out.push_back({k * step_m, lane * spacing_m, forward ? 0.0 : M_PI});
    }
  }
  return out;
}

Chain DriftedChain(const std::vector<Pose2d>& truth, int64_t first_id,
                   const OdometryNoise& noise) {
  return DriftedChain(truth, first_id, noise, truth.front());
}

Chain DriftedChain(const std::vector<Pose2d>& truth, int64_t first_id,
                   const OdometryNoise& noise, const Pose2d& start) {
  std::mt19937 rng(noise.seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  Chain chain;
  Eigen::Matrix3d info = Eigen::Matrix3d::Zero();
  info(0, 0) = info(1, 1) =
      1.0 / (noise.stated_sigma_xy * noise.stated_sigma_xy);
  info(2, 2) = 1.0 / (noise.stated_sigma_heading * noise.stated_sigma_heading);
  Pose2d estimate = start;
  chain.nodes.push_back({PlaceId(first_id), estimate, false});
  for (size_t i = 1; i < truth.size(); ++i) {
    const Pose2d step = Between(truth[i - 1], truth[i]);
    Pose2d measured;
    measured.x =
        step.x * (1.0 + noise.scale_bias) + noise.sigma_xy * gauss(rng);
    measured.y =
        step.y * (1.0 + noise.scale_bias) + noise.sigma_xy * gauss(rng);
    measured.heading = WrapAngle(step.heading + noise.heading_bias +
                                 noise.sigma_heading * gauss(rng));
    estimate = Compose(estimate, measured);
    const int64_t id = first_id + static_cast<int64_t>(i);
    chain.nodes.push_back({PlaceId(id), estimate, false});
    chain.odometry.push_back({PlaceId(id - 1), PlaceId(id), measured, info,
                              ConstraintKind::kOdometry});
  }
  return chain;
}

PoseConstraint LoopEdge(int64_t from, int64_t to, const Pose2d& from_pose,
                        const Pose2d& to_pose, double sigma_xy,
                        double sigma_heading) {
  Eigen::Matrix3d info = Eigen::Matrix3d::Zero();
  info(0, 0) = info(1, 1) = 1.0 / (sigma_xy * sigma_xy);
  info(2, 2) = 1.0 / (sigma_heading * sigma_heading);
  return {PlaceId(from), PlaceId(to), Between(from_pose, to_pose), info,
          ConstraintKind::kLoop};
}

double MeanError(const std::vector<PoseGraphNode>& nodes,
                 const std::vector<Pose2d>& truth, int64_t first_id) {
  double sum = 0.0;
  int count = 0;
  for (const PoseGraphNode& n : nodes) {
    const int64_t i = n.id.value() - first_id;
    if (i < 0 || i >= static_cast<int64_t>(truth.size())) continue;
    sum += Distance(n.pose, truth[i]);
    ++count;
  }
  return count == 0 ? 0.0 : sum / count;
}

}  // namespace topomap::optimization::testing
