#include "core/optimization/odometry_chain_check.h"

#include <Eigen/Cholesky>
#include <cmath>
#include <limits>

namespace topomap::optimization::internal {

ChainPrediction ComposeChain(const std::vector<ChainStep>& steps) {
  ChainPrediction p;
  for (const ChainStep& step : steps) {
    // x' = x + R(h) m_xy, h' = h + m_h. With respect to (x, y, h):
    //   J1 = [1 0 -(s mx + c my); 0 1 (c mx - s my); 0 0 1],
    // with respect to m: J2 = blockdiag(R(h), 1).
    const double c = std::cos(p.relative.heading);
    const double s = std::sin(p.relative.heading);
    const double mx = step.motion.x, my = step.motion.y;
    Eigen::Matrix3d j1 = Eigen::Matrix3d::Identity();
    j1(0, 2) = -(s * mx + c * my);
    j1(1, 2) = c * mx - s * my;
    Eigen::Matrix3d j2 = Eigen::Matrix3d::Identity();
    j2.topLeftCorner<2, 2>() = p.relative.rotation();
    p.covariance = j1 * p.covariance * j1.transpose() +
                   j2 * step.covariance * j2.transpose();
    p.relative = Compose(p.relative, step.motion);
  }
  return p;
}

ChainPrediction InvertPrediction(const ChainPrediction& p) {
  // inv(x, y, h) = (-R(h)^T t, -h); its Jacobian with respect to (x, y, h):
  //   [-R^T, dR^T/dh * (-t); 0 0 -1].
  const double c = std::cos(p.relative.heading);
  const double s = std::sin(p.relative.heading);
  const double x = p.relative.x, y = p.relative.y;
  Eigen::Matrix3d j = Eigen::Matrix3d::Zero();
  j.topLeftCorner<2, 2>() = -p.relative.rotation().transpose();
  j(0, 2) = s * x - c * y;
  j(1, 2) = c * x + s * y;
  j(2, 2) = -1.0;
  ChainPrediction out;
  out.relative = Between(p.relative, Pose2d{});
  out.covariance = j * p.covariance * j.transpose();
  return out;
}

double LoopChi2(const ChainPrediction& predicted, const Pose2d& measured,
                const Eigen::Matrix3d& measured_covariance) {
  // Se2Residual's error with `predicted` as the measurement taken from the
  // identity: e = (measured_xy - predicted_xy, wrap(measured_h - predicted_h))
  // to first order in the start's frame.
  const Eigen::Vector3d e(
      measured.x - predicted.relative.x, measured.y - predicted.relative.y,
      WrapAngle(measured.heading - predicted.relative.heading));
  const Eigen::Matrix3d sigma = predicted.covariance + measured_covariance;
  Eigen::LLT<Eigen::Matrix3d> llt(sigma);
  if (llt.info() != Eigen::Success) {
    return std::numeric_limits<double>::infinity();
  }
  return e.dot(llt.solve(e));
}

}  // namespace topomap::optimization::internal
