#include "eval/metrics.h"

#include <Eigen/Core>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <cmath>

namespace topomap::eval {

std::vector<Pose2d> ChainOdometry(const std::vector<Pose2d>& predicted,
                                  const std::vector<Pose2d>& corrected) {
  std::vector<Pose2d> chain;
  if (predicted.empty() || predicted.size() != corrected.size()) return chain;
  chain.reserve(predicted.size());
  chain.push_back(predicted[0]);
  for (size_t i = 1; i < predicted.size(); ++i) {
    chain.push_back(
        Compose(chain.back(), Between(corrected[i - 1], predicted[i])));
  }
  return chain;
}

double MeanPositionError(const std::vector<Pose2d>& estimate,
                         const std::vector<Pose2d>& truth, int begin, int end) {
  double sum = 0.0;
  int n = 0;
  for (int i = begin; i < end && i < static_cast<int>(estimate.size()) &&
                      i < static_cast<int>(truth.size());
       ++i, ++n) {
    sum += Distance(estimate[i], truth[i]);
  }
  return n > 0 ? sum / n : 0.0;
}

double AbsoluteTrajectoryRmse(const std::vector<Pose2d>& estimate,
                              const std::vector<Pose2d>& truth) {
  const size_t n = std::min(estimate.size(), truth.size());
  if (n == 0) return 0.0;
  Eigen::Vector2d me = Eigen::Vector2d::Zero(), mt = Eigen::Vector2d::Zero();
  for (size_t i = 0; i < n; ++i) {
    me += estimate[i].translation();
    mt += truth[i].translation();
  }
  me /= n;
  mt /= n;
  Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
  for (size_t i = 0; i < n; ++i) {
    cov += (truth[i].translation() - mt) *
           (estimate[i].translation() - me).transpose();
  }
  Eigen::JacobiSVD<Eigen::Matrix2d> svd(
      cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix2d d = Eigen::Matrix2d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0)
    d(1, 1) = -1;
  const Eigen::Matrix2d r = svd.matrixU() * d * svd.matrixV().transpose();
  double sum2 = 0.0;
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d aligned = r * (estimate[i].translation() - me) + mt;
    sum2 += (aligned - truth[i].translation()).squaredNorm();
  }
  return std::sqrt(sum2 / n);
}

RelativePoseError RelativeError(const std::vector<Pose2d>& estimate,
                                const std::vector<Pose2d>& truth, int delta) {
  RelativePoseError e;
  const int n = static_cast<int>(std::min(estimate.size(), truth.size()));
  if (delta < 1 || n <= delta) return e;
  double t2 = 0.0, r2 = 0.0;
  for (int i = 0; i + delta < n; ++i) {
    const Pose2d de = Between(estimate[i], estimate[i + delta]);
    const Pose2d dt = Between(truth[i], truth[i + delta]);
    const Pose2d err = Between(dt, de);
    t2 += err.translation().squaredNorm();
    r2 += err.heading * err.heading;
  }
  const int m = n - delta;
  e.translation_rmse_m = std::sqrt(t2 / m);
  e.rotation_rmse_rad = std::sqrt(r2 / m);
  return e;
}

}  // namespace topomap::eval
