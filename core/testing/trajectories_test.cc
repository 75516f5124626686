#include "core/testing/trajectories.h"

#include "gtest/gtest.h"

namespace topomap::testing {
namespace {

TEST(TrajectoriesTest, LoopIsACircleWithTangentHeading) {
  const Eigen::Vector2d c(5.0, 4.0);
  const auto poses = LoopTrajectory(c, 2.0, 100, 3);
  ASSERT_EQ(poses.size(), 300u);
  for (const Pose2d& p : poses) {
    EXPECT_NEAR(std::hypot(p.x - c.x(), p.y - c.y()), 2.0, 1e-9);
  }
  // Three passes over the same reference.
  EXPECT_NEAR(Distance(poses[0], poses[100]), 0.0, 1e-9);
  EXPECT_NEAR(Distance(poses[0], poses[200]), 0.0, 1e-9);
  // Heading points along the motion: the next pose lies ahead on the x axis.
  for (size_t i = 0; i + 1 < poses.size(); ++i) {
    const Pose2d d = Between(poses[i], poses[i + 1]);
    EXPECT_GT(d.x, 0.0);
    EXPECT_NEAR(d.y / d.x, 0.0, 0.05);
  }
  EXPECT_NEAR(PathLength(poses), 3 * 2 * M_PI * 2.0 * 299.0 / 300.0, 0.01);
  EXPECT_TRUE(LoopTrajectory(c, 2.0, 0, 3).empty());
}

TEST(TrajectoriesTest, Lawnmower) {
  const auto poses = LawnmowerTrajectory({1.0, 1.0}, 4.0, 0.5, 3, 0.1);
  // 3 lanes of 40 steps, 2 legs of 5 steps, plus the final pose.
  ASSERT_EQ(poses.size(), 3u * 40 + 2 * 5 + 1);
  EXPECT_NEAR(PathLength(poses), 3 * 4.0 + 2 * 0.5, 1e-9);
  EXPECT_NEAR(poses.back().x, 5.0, 1e-9);
  EXPECT_NEAR(poses.back().y, 2.0, 1e-9);
  EXPECT_NEAR(poses[0].heading, 0.0, 1e-12);
  EXPECT_NEAR(std::abs(poses[50].heading), M_PI, 1e-12);
  for (size_t i = 0; i + 1 < poses.size(); ++i) {
    EXPECT_NEAR(Distance(poses[i], poses[i + 1]), 0.1, 1e-9);
  }
  EXPECT_TRUE(LawnmowerTrajectory({0, 0}, 4.0, 0.5, 0, 0.1).empty());
}

}  // namespace
}  // namespace topomap::testing
