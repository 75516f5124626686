#ifndef TOPOMAP_CORE_OPTIMIZATION_ODOMETRY_CHAIN_CHECK_H_
#define TOPOMAP_CORE_OPTIMIZATION_ODOMETRY_CHAIN_CHECK_H_

#include <Eigen/Core>
#include <vector>

#include "core/common/pose2d.h"

// The odometry consistency check of OptimizePoseGraph's false-loop guard
// (internal: pose_graph_2d.cc and its tests only).
//
// A loop edge between two places of one vehicle claims a relative pose that
// the vehicle's odometry chain between them also predicts. The chain's
// prediction and its covariance come from composing the odometry steps and
// propagating their covariances to first order (Smith, Self and Cheeseman,
// "Estimating Uncertain Spatial Relationships in Robotics", 1990: the
// compounding operator and its Jacobians). The loop is implausible when
//
//   chi^2 = e^T (Sigma_chain + Sigma_loop)^-1 e,   e = the error of the
//   loop's measurement against the chain's prediction (Se2Residual's e),
//
// is far beyond what the odometry's own covariance allows. Switchable
// constraints judge a loop against the whole graph at the current estimate;
// on a long, flexible chain with few loops a wrong loop can win that (the
// chain folds at little cost once a warm start pulled it), while this test
// judges it against the odometry alone, before any solve.

namespace topomap::optimization::internal {

// One odometry step of a chain: the measured motion and its covariance
// (the inverse of the edge's information).
struct ChainStep {
  Pose2d motion;
  Eigen::Matrix3d covariance;
};

// The pose of the chain's end in the frame of its start, and its covariance,
// from composing `steps` in order. Identity and zero for no steps.
struct ChainPrediction {
  Pose2d relative;
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
};
ChainPrediction ComposeChain(const std::vector<ChainStep>& steps);

// The inverse relative pose (start in the frame of the end) with its
// covariance.
ChainPrediction InvertPrediction(const ChainPrediction& p);

// chi^2 of a loop measurement (with its covariance) against a prediction of
// the same relative pose.
double LoopChi2(const ChainPrediction& predicted, const Pose2d& measured,
                const Eigen::Matrix3d& measured_covariance);

}  // namespace topomap::optimization::internal

#endif  // TOPOMAP_CORE_OPTIMIZATION_ODOMETRY_CHAIN_CHECK_H_
