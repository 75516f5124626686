#ifndef TOPOMAP_CORE_OPTIMIZATION_SE2_RESIDUAL_H_
#define TOPOMAP_CORE_OPTIMIZATION_SE2_RESIDUAL_H_

#include <ceres/ceres.h>

#include <Eigen/Core>
#include <cmath>

#include "core/common/pose2d.h"

// The residuals of the 2D pose graph, as Ceres auto-differentiated functors.
// Included only by pose_graph_2d.cc and its tests: Ceres stays out of the
// module's public headers.
//
// A pose is a parameter block of 3 doubles {x, y, heading}, in the
// conventions of core/common/pose2d.h. Headings are left unwrapped during
// the solve (the residual wraps the angle difference), and wrapped once at
// the end.

namespace topomap::optimization::internal {

// Wraps an angle to [-pi, pi) in a form Ceres' Jets can differentiate
// (the derivative of floor is zero), as Ceres' own
// examples/slam/pose_graph_2d/normalize_angle.h does.
template <typename T>
T NormalizeAngle(const T& angle) {
  const T two_pi(2.0 * M_PI);
  return angle - two_pi * ceres::floor((angle + T(M_PI)) / two_pi);
}

// The error of a relative-pose measurement z_ab = (p_ab, theta_ab) between
// poses a and b, whitened by the square root of its information matrix
// (the least-squares form F(x) = sum e^T Omega e of Kümmerle et al.,
// "g2o: A General Framework for Graph Optimization", ICRA 2011; and Ceres'
// examples/slam/pose_graph_2d/pose_graph_2d_error_term.h):
//
//   e = [ R(theta_a)^T (p_b - p_a) - p_ab ;
//         wrap(theta_b - theta_a - theta_ab) ]
//   r = L^T e,  where information = L L^T, so r^T r = e^T information e.
//
// `sqrt_information` is L^T, upper triangular.
class Se2Residual {
 public:
  Se2Residual(const Pose2d& measurement,
              const Eigen::Matrix3d& sqrt_information)
      : measurement_(measurement), sqrt_information_(sqrt_information) {}

  template <typename T>
  bool operator()(const T* const a, const T* const b, T* residual) const {
    Eigen::Matrix<T, 3, 1> e;
    Error(a, b, e);
    Eigen::Map<Eigen::Matrix<T, 3, 1>> r(residual);
    r = sqrt_information_.template cast<T>() * e;
    return true;
  }

  // The unwhitened error e above.
  template <typename T>
  void Error(const T* const a, const T* const b,
             Eigen::Matrix<T, 3, 1>& e) const {
    const T c = ceres::cos(a[2]), s = ceres::sin(a[2]);
    const T dx = b[0] - a[0], dy = b[1] - a[1];
    e(0) = c * dx + s * dy - T(measurement_.x);
    e(1) = -s * dx + c * dy - T(measurement_.y);
    e(2) = NormalizeAngle(b[2] - a[2] - T(measurement_.heading));
  }

  static ceres::CostFunction* Create(const Pose2d& measurement,
                                     const Eigen::Matrix3d& sqrt_information) {
    return new ceres::AutoDiffCostFunction<Se2Residual, 3, 3, 3>(
        new Se2Residual(measurement, sqrt_information));
  }

 private:
  Pose2d measurement_;
  Eigen::Matrix3d sqrt_information_;
};

// A loop edge with a switch (Suenderhauf and Protzel 2012: the switched
// loop-closure term, with the linear switch function psi(s) = s):
//   r = s * L^T e(a, b),  s in [0, 1] a parameter block of its own.
class SwitchedSe2Residual {
 public:
  SwitchedSe2Residual(const Pose2d& measurement,
                      const Eigen::Matrix3d& sqrt_information)
      : edge_(measurement, sqrt_information) {}

  template <typename T>
  bool operator()(const T* const a, const T* const b, const T* const s,
                  T* residual) const {
    edge_(a, b, residual);
    for (int i = 0; i < 3; ++i) residual[i] *= s[0];
    return true;
  }

  static ceres::CostFunction* Create(const Pose2d& measurement,
                                     const Eigen::Matrix3d& sqrt_information) {
    return new ceres::AutoDiffCostFunction<SwitchedSe2Residual, 3, 3, 3, 1>(
        new SwitchedSe2Residual(measurement, sqrt_information));
  }

 private:
  Se2Residual edge_;
};

// The switch prior of the same paper (prior value gamma = 1):
//   r = sqrt(Xi) * (1 - s).
class SwitchPrior {
 public:
  explicit SwitchPrior(double information)
      : sqrt_information_(std::sqrt(information)) {}

  template <typename T>
  bool operator()(const T* const s, T* residual) const {
    residual[0] = T(sqrt_information_) * (T(1.0) - s[0]);
    return true;
  }

  static ceres::CostFunction* Create(double information) {
    return new ceres::AutoDiffCostFunction<SwitchPrior, 1, 1>(
        new SwitchPrior(information));
  }

 private:
  double sqrt_information_;
};

}  // namespace topomap::optimization::internal

#endif  // TOPOMAP_CORE_OPTIMIZATION_SE2_RESIDUAL_H_
