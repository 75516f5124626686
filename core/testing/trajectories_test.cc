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

namespace topomap::testing {
namespace {

// Evenly spaced by arc length, inside the rectangle, every lap the same,
// and on a corner each step turns by step / radius.
TEST(RoundedRectangleTrajectoryTest, EvenStepsAndCornerTurns) {
  const Eigen::Vector2d c(10, 8);
  const double w = 12, h = 8, r = 2;
  const int n = 200;
  const std::vector<Pose2d> poses =
      RoundedRectangleTrajectory(c, w, h, r, n, 2);
  ASSERT_EQ(poses.size(), 400u);
  const double perimeter = RoundedRectanglePerimeter(w, h, r);
  EXPECT_NEAR(perimeter, 2 * 8 + 2 * 4 + 2 * M_PI * 2, 1e-12);
  const double step = perimeter / n;
  EXPECT_NEAR(poses[0].x, c.x() + w / 2, 1e-12);
  EXPECT_NEAR(poses[0].y, c.y(), 1e-12);
  EXPECT_NEAR(poses[0].heading, M_PI / 2, 1e-12);
  for (size_t i = 0; i < poses.size(); ++i) {
    EXPECT_LE(std::abs(poses[i].x - c.x()), w / 2 + 1e-9);
    EXPECT_LE(std::abs(poses[i].y - c.y()), h / 2 + 1e-9);
    if (i >= n) {
      EXPECT_NEAR(Distance(poses[i], poses[i - n]), 0.0, 1e-9);
    }
    if (i == 0) continue;
    const double d = Distance(poses[i - 1], poses[i]);
    EXPECT_GT(d, 0.99 * step) << i;
    EXPECT_LE(d, step + 1e-9) << i;
    // The heading is the direction of travel: the chord between two poses
    // points between their headings.
    const Eigen::Vector2d dir =
        poses[i].translation() - poses[i - 1].translation();
    const double turn = WrapAngle(poses[i].heading - poses[i - 1].heading);
    const double mid = poses[i - 1].heading + 0.5 * turn;
    EXPECT_LE(std::abs(WrapAngle(std::atan2(dir.y(), dir.x()) - mid)),
              0.5 * std::abs(turn) + 1e-9)
        << i;
  }
  EXPECT_NEAR(MaxHeadingChange(poses), step / r, 1e-9);
  EXPECT_NEAR(PathLength(poses), 2 * perimeter - step, 0.05);
  // A corner radius of half the shorter side is a stadium; beyond, clamped.
  EXPECT_EQ(RoundedRectanglePerimeter(w, h, 100),
            RoundedRectanglePerimeter(w, h, 4));
  EXPECT_TRUE(RoundedRectangleTrajectory(c, 0, h, r, n, 1).empty());
  EXPECT_TRUE(RoundedRectangleTrajectory(c, w, h, r, 0, 1).empty());
}

TEST(RoundedRectangleTrajectoryTest, MaxHeadingChangeWraps) {
  EXPECT_EQ(MaxHeadingChange({}), 0.0);
  EXPECT_NEAR(MaxHeadingChange({{0, 0, M_PI - 0.05}, {1, 0, -M_PI + 0.05}}),
              0.1, 1e-12);
}

}  // namespace
}  // namespace topomap::testing
