#include "core/optimization/se2_residual.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <memory>

namespace topomap::optimization::internal {
namespace {

using Block = std::array<double, 3>;

Block ToBlock(const Pose2d& p) { return {p.x, p.y, p.heading}; }

Eigen::Vector3d Evaluate(const ceres::CostFunction& cost, const Pose2d& a,
                         const Pose2d& b) {
  Block pa = ToBlock(a), pb = ToBlock(b);
  const double* params[] = {pa.data(), pb.data()};
  Eigen::Vector3d r;
  EXPECT_TRUE(cost.Evaluate(params, r.data(), nullptr));
  return r;
}

TEST(NormalizeAngleTest, WrapsIntoOneTurn) {
  EXPECT_NEAR(NormalizeAngle(3.0 * M_PI / 2), -M_PI / 2, 1e-12);
  EXPECT_NEAR(NormalizeAngle(-3.0 * M_PI / 2), M_PI / 2, 1e-12);
  EXPECT_NEAR(NormalizeAngle(0.25), 0.25, 1e-15);
  EXPECT_NEAR(NormalizeAngle(20.0 * M_PI + 0.1), 0.1, 1e-12);
}

TEST(Se2ResidualTest, ZeroAtTheMeasuredRelativePose) {
  const Pose2d a{1.0, -2.0, 0.7}, b{3.5, 0.25, -2.9};
  std::unique_ptr<ceres::CostFunction> cost(
      Se2Residual::Create(Between(a, b), Eigen::Matrix3d::Identity()));
  EXPECT_LT(Evaluate(*cost, a, b).norm(), 1e-12);
}

// Headings 3.1 and -3.1 are 0.083 rad apart across the wrap, not 6.2.
TEST(Se2ResidualTest, HeadingErrorIsWrapped) {
  const Pose2d a{0, 0, 3.1}, b{0, 0, -3.1};
  std::unique_ptr<ceres::CostFunction> cost(Se2Residual::Create(
      {0.0, 0.0, 2 * M_PI - 6.2}, Eigen::Matrix3d::Identity()));
  EXPECT_NEAR(Evaluate(*cost, a, b)(2), 0.0, 1e-12);
  // Unwrapped headings (a solve lets them run) give the same residual.
  const Pose2d b_unwrapped{0, 0, -3.1 + 4 * M_PI};
  EXPECT_NEAR(Evaluate(*cost, a, b_unwrapped)(2), 0.0, 1e-9);
}

// The error is expressed in a's frame: b 1 m ahead of a heading pi/2 is
// (1, 0) in a's frame whatever the world says.
TEST(Se2ResidualTest, ErrorIsInTheFromFrame) {
  const Pose2d a{2, 3, M_PI / 2}, b{2, 4, M_PI / 2};
  std::unique_ptr<ceres::CostFunction> cost(
      Se2Residual::Create({0.0, 0.0, 0.0}, Eigen::Matrix3d::Identity()));
  const Eigen::Vector3d r = Evaluate(*cost, a, b);
  EXPECT_NEAR(r(0), 1.0, 1e-12);
  EXPECT_NEAR(r(1), 0.0, 1e-12);
  EXPECT_NEAR(r(2), 0.0, 1e-12);
}

// r^T r = e^T information e for the square root the optimiser passes (L^T
// of the Cholesky factor).
TEST(Se2ResidualTest, WhitenedByTheSquareRootInformation) {
  Eigen::Matrix3d info;
  info << 400, 50, 3, 50, 300, -2, 3, -2, 900;
  const Eigen::Matrix3d upper = info.llt().matrixU();
  const Pose2d a{0, 0, 0.1}, b{1.2, 0.3, 0.2}, z{1.0, 0.0, 0.0};
  std::unique_ptr<ceres::CostFunction> cost(Se2Residual::Create(z, upper));
  const Eigen::Vector3d r = Evaluate(*cost, a, b);
  Eigen::Vector3d e;
  Se2Residual(z, upper).Error(ToBlock(a).data(), ToBlock(b).data(), e);
  EXPECT_NEAR(r.squaredNorm(), e.dot(info * e), 1e-9 * e.dot(info * e));
}

TEST(SwitchedSe2ResidualTest, SwitchScalesTheResidual) {
  const Pose2d a{0, 0, 0}, b{1, 1, 0.5};
  const Eigen::Matrix3d sqrt_info = 2.0 * Eigen::Matrix3d::Identity();
  std::unique_ptr<ceres::CostFunction> plain(
      Se2Residual::Create({0.5, 0.0, 0.0}, sqrt_info));
  std::unique_ptr<ceres::CostFunction> switched(
      SwitchedSe2Residual::Create({0.5, 0.0, 0.0}, sqrt_info));
  Block pa = ToBlock(a), pb = ToBlock(b);
  for (double s : {0.0, 0.3, 1.0}) {
    const double* params[] = {pa.data(), pb.data(), &s};
    Eigen::Vector3d r;
    ASSERT_TRUE(switched->Evaluate(params, r.data(), nullptr));
    EXPECT_LT((r - s * Evaluate(*plain, a, b)).norm(), 1e-12) << "s " << s;
  }
}

TEST(SwitchPriorTest, PullsTheSwitchOn) {
  std::unique_ptr<ceres::CostFunction> prior(SwitchPrior::Create(4.0));
  for (double s : {0.0, 0.5, 1.0}) {
    const double* params[] = {&s};
    double r = 0.0, jac = 0.0;
    double* jacobians[] = {&jac};
    ASSERT_TRUE(prior->Evaluate(params, &r, jacobians));
    EXPECT_NEAR(r, 2.0 * (1.0 - s), 1e-12);
    EXPECT_NEAR(jac, -2.0, 1e-12);
  }
}

}  // namespace
}  // namespace topomap::optimization::internal
