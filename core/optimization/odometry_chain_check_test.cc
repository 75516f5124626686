#include "core/optimization/odometry_chain_check.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <cmath>
#include <random>
#include <vector>

namespace topomap::optimization::internal {
namespace {

Eigen::Matrix3d Diag(double xx, double yy, double hh) {
  return Eigen::Vector3d(xx, yy, hh).asDiagonal();
}

// Two 1 m steps ahead; the first turns with variance s2 and nothing else is
// uncertain: the end's heading has variance s2 and, 1 m further on, its
// lateral position s2 * 1^2, fully correlated with the heading.
TEST(ComposeChainTest, HeadingErrorSwingsTheRestOfTheChain) {
  const double s2 = 0.01;
  const ChainPrediction p =
      ComposeChain({{{1, 0, 0}, Diag(0, 0, s2)}, {{1, 0, 0}, Diag(0, 0, 0)}});
  EXPECT_NEAR(p.relative.x, 2.0, 1e-12);
  EXPECT_NEAR(p.relative.y, 0.0, 1e-12);
  EXPECT_NEAR(p.covariance(0, 0), 0.0, 1e-12);
  EXPECT_NEAR(p.covariance(1, 1), s2, 1e-12);
  EXPECT_NEAR(p.covariance(2, 2), s2, 1e-12);
  EXPECT_NEAR(p.covariance(1, 2), s2, 1e-12);
}

TEST(ComposeChainTest, NoStepsIsTheIdentity) {
  const ChainPrediction p = ComposeChain({});
  EXPECT_EQ(p.relative.x, 0.0);
  EXPECT_EQ(p.relative.heading, 0.0);
  EXPECT_TRUE(p.covariance.isZero());
}

// First-order propagation against sampling: 20 noisy steps round a bend.
TEST(ComposeChainTest, MatchesMonteCarlo) {
  const Eigen::Matrix3d step_cov = Diag(1e-4, 4e-4, 1e-4);
  std::vector<ChainStep> steps;
  for (int i = 0; i < 20; ++i) steps.push_back({{0.5, 0.0, 0.05}, step_cov});
  const ChainPrediction p = ComposeChain(steps);

  std::mt19937 rng(9);
  std::normal_distribution<double> gauss(0.0, 1.0);
  const Eigen::Matrix3d l = step_cov.llt().matrixL();
  const int samples = 20000;
  Eigen::Matrix3d sampled = Eigen::Matrix3d::Zero();
  for (int k = 0; k < samples; ++k) {
    Pose2d end;
    for (const ChainStep& s : steps) {
      const Eigen::Vector3d n =
          l * Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng));
      end = Compose(
          end, {s.motion.x + n(0), s.motion.y + n(1), s.motion.heading + n(2)});
    }
    const Eigen::Vector3d d(end.x - p.relative.x, end.y - p.relative.y,
                            WrapAngle(end.heading - p.relative.heading));
    sampled += d * d.transpose() / samples;
  }
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      EXPECT_NEAR(p.covariance(r, c), sampled(r, c),
                  0.05 * std::sqrt(sampled(r, r) * sampled(c, c)))
          << r << "," << c;
    }
  }
}

// (1, 0, 0) with heading variance s2 inverts to (-1, 0, 0): seen from the
// end, the start swings sideways by the same angle.
TEST(InvertPredictionTest, InvertsPoseAndCovariance) {
  ChainPrediction p;
  p.relative = {1, 0, 0};
  p.covariance = Diag(0, 0, 0.04);
  const ChainPrediction inv = InvertPrediction(p);
  EXPECT_NEAR(inv.relative.x, -1.0, 1e-12);
  EXPECT_NEAR(inv.relative.y, 0.0, 1e-12);
  EXPECT_NEAR(inv.covariance(1, 1), 0.04, 1e-12);
  EXPECT_NEAR(inv.covariance(2, 2), 0.04, 1e-12);
  EXPECT_NEAR(inv.covariance(0, 0), 0.0, 1e-12);

  ChainPrediction q;
  q.relative = {2, -1, 0.7};
  q.covariance = Diag(0.01, 0.02, 0.003);
  const ChainPrediction back = InvertPrediction(InvertPrediction(q));
  EXPECT_NEAR(back.relative.x, q.relative.x, 1e-12);
  EXPECT_NEAR(back.relative.y, q.relative.y, 1e-12);
  EXPECT_NEAR(back.relative.heading, q.relative.heading, 1e-12);
  EXPECT_LT((back.covariance - q.covariance).norm(), 1e-12);
}

TEST(LoopChi2Test, MahalanobisOfTheDisagreement) {
  ChainPrediction p;
  p.relative = {3, 0, 3.1};
  p.covariance = Diag(0.03, 0.01, 0.0);
  // Agrees, across the heading wrap.
  EXPECT_NEAR(LoopChi2(p, {3, 0, 3.1 - 2 * M_PI}, Diag(0.01, 0.01, 0.01)), 0.0,
              1e-12);
  // 0.6 m off in x against a total variance of 0.04: (0.6 / 0.2)^2 = 9.
  EXPECT_NEAR(LoopChi2(p, {3.6, 0, 3.1}, Diag(0.01, 0.01, 0.01)), 9.0, 1e-9);
}

}  // namespace
}  // namespace topomap::optimization::internal
