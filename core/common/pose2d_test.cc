#include "core/common/pose2d.h"

#include <gtest/gtest.h>

#include "core/common/ids.h"

namespace topomap {
namespace {

TEST(Pose2dTest, ComposeThenBetweenRoundTrips) {
  const Pose2d a{1.0, -2.0, 0.7};
  const Pose2d delta{0.3, 0.4, -1.2};
  const Pose2d b = Compose(a, delta);
  const Pose2d back = Between(a, b);
  EXPECT_NEAR(back.x, delta.x, 1e-12);
  EXPECT_NEAR(back.y, delta.y, 1e-12);
  EXPECT_NEAR(back.heading, delta.heading, 1e-12);
}

TEST(Pose2dTest, ComposeRotatesBodyTranslation) {
  const Pose2d quarter_turn{0.0, 0.0, M_PI / 2};
  const Pose2d b = Compose(quarter_turn, {1.0, 0.0, 0.0});
  EXPECT_NEAR(b.x, 0.0, 1e-12);
  EXPECT_NEAR(b.y, 1.0, 1e-12);
}

TEST(Pose2dTest, WrapAngleStaysInHalfOpenInterval) {
  EXPECT_NEAR(WrapAngle(3 * M_PI), M_PI, 1e-12);
  EXPECT_NEAR(WrapAngle(-M_PI), M_PI, 1e-12);
  EXPECT_NEAR(WrapAngle(0.5 - 4 * M_PI), 0.5, 1e-12);
}

TEST(StrongIdTest, OrdersAndHashesByValue) {
  EXPECT_LT(NodeId(1), NodeId(2));
  EXPECT_EQ(VehicleId("auv-1"), VehicleId("auv-1"));
  EXPECT_NE(std::hash<NodeId>()(NodeId(1)), std::hash<NodeId>()(NodeId(2)));
}

}  // namespace
}  // namespace topomap
