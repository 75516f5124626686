#include "eval/metrics.h"

#include <gtest/gtest.h>

#include <cmath>

namespace topomap::eval {
namespace {

std::vector<Pose2d> Line(int n) {
  std::vector<Pose2d> p;
  for (int i = 0; i < n; ++i) p.push_back({0.1 * i, 0.02 * i * i, 0.01 * i});
  return p;
}

TEST(MetricsTest, ChainOdometryUndoesTheCorrections) {
  // The server's predictions are corrected[i-1] + the true step; the
  // corrections are arbitrary. The chain must recover the steps alone.
  const std::vector<Pose2d> truth = Line(20);
  std::vector<Pose2d> predicted, corrected;
  for (int i = 0; i < 20; ++i) {
    const Pose2d pred =
        i == 0 ? truth[0]
               : Compose(corrected.back(), Between(truth[i - 1], truth[i]));
    predicted.push_back(pred);
    corrected.push_back({pred.x + 0.3 * std::sin(i), pred.y - 0.1 * i,
                         WrapAngle(pred.heading + 0.05 * std::cos(i))});
  }
  const std::vector<Pose2d> chain = ChainOdometry(predicted, corrected);
  ASSERT_EQ(chain.size(), truth.size());
  for (int i = 0; i < 20; ++i) {
    EXPECT_NEAR(chain[i].x, truth[i].x, 1e-9) << i;
    EXPECT_NEAR(chain[i].y, truth[i].y, 1e-9) << i;
    EXPECT_NEAR(WrapAngle(chain[i].heading - truth[i].heading), 0.0, 1e-9);
  }
  EXPECT_TRUE(ChainOdometry(predicted, {}).empty());
}

TEST(MetricsTest, AteIgnoresARigidMotionButNotNoise) {
  const std::vector<Pose2d> truth = Line(50);
  const Pose2d motion{3.0, -2.0, 0.7};
  std::vector<Pose2d> moved;
  for (const Pose2d& p : truth) moved.push_back(Compose(motion, p));
  EXPECT_NEAR(AbsoluteTrajectoryRmse(moved, truth), 0.0, 1e-9);
  std::vector<Pose2d> noisy = truth;
  for (size_t i = 0; i < noisy.size(); ++i) noisy[i].x += (i % 2 ? 0.1 : -0.1);
  EXPECT_NEAR(AbsoluteTrajectoryRmse(noisy, truth), 0.1, 0.01);
  EXPECT_GT(MeanPositionError(moved, truth, 0, 50), 1.0);
}

TEST(MetricsTest, RelativeErrorSeesDriftPerStep) {
  const std::vector<Pose2d> truth = Line(30);
  // Each step 1 cm too long in x of the vehicle's frame.
  std::vector<Pose2d> drift = {truth[0]};
  for (int i = 1; i < 30; ++i) {
    Pose2d step = Between(truth[i - 1], truth[i]);
    step.x += 0.01;
    drift.push_back(Compose(drift.back(), step));
  }
  const RelativePoseError e = RelativeError(drift, truth, 1);
  EXPECT_NEAR(e.translation_rmse_m, 0.01, 1e-6);
  EXPECT_NEAR(e.rotation_rmse_rad, 0.0, 1e-9);
  EXPECT_EQ(RelativeError(drift, truth, 30).translation_rmse_m, 0.0);
}

}  // namespace
}  // namespace topomap::eval
