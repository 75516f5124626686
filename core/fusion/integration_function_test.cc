#include "core/fusion/integration_function.h"

#include <gtest/gtest.h>

namespace topomap::fusion {
namespace {

// The second paper's rule on numbers worked by hand:
//   laser (z = 0.8) at (10, 0), camera (z = 0.2) at (0, 5)
//   X_cR = (0.8*10 + 0.2*0) / 1.0 = 8,  Y_cR = (0.8*0 + 0.2*5) / 1.0 = 1
//   laser:  d = (8-10, 1-0) = (-2, 1),  move = d * 0.2 = (-0.4, 0.2)
//   camera: d = (8-0,  1-5) = (8, -4),  move = d * 0.8 = (6.4, -3.2)
TEST(IntegrateTest, MatchesHandComputedExample) {
  auto result = Integrate({{SensorId("laser"), {10, 0}, 0.8, {}},
                           {SensorId("camera"), {0, 5}, 0.2, {}}});
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_NEAR(result->fused.x(), 8.0, 1e-12);
  EXPECT_NEAR(result->fused.y(), 1.0, 1e-12);
  ASSERT_EQ(result->point_moves.size(), 2u);
  EXPECT_NEAR(result->point_moves[0].x(), -0.4, 1e-12);
  EXPECT_NEAR(result->point_moves[0].y(), 0.2, 1e-12);
  EXPECT_NEAR(result->point_moves[1].x(), 6.4, 1e-12);
  EXPECT_NEAR(result->point_moves[1].y(), -3.2, 1e-12);
}

TEST(IntegrateTest, FullyTrustedSensorDoesNotMove) {
  auto result = Integrate(
      {{SensorId("a"), {1, 1}, 1.0, {}}, {SensorId("b"), {3, 1}, 1.0, {}}});
  ASSERT_TRUE(result.ok());
  EXPECT_NEAR(result->fused.x(), 2.0, 1e-12);
  EXPECT_TRUE(result->point_moves[0].isZero());
  EXPECT_TRUE(result->point_moves[1].isZero());
}

TEST(IntegrateTest, SingleSensorIsItsOwnCentroid) {
  auto result = Integrate({{SensorId("a"), {4, -2}, 0.3, {}}});
  ASSERT_TRUE(result.ok());
  EXPECT_EQ(result->fused, Eigen::Vector2d(4, -2));
  EXPECT_TRUE(result->point_moves[0].isZero());
}

TEST(IntegrateTest, RejectsBadInput) {
  EXPECT_EQ(Integrate({}).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Integrate({{SensorId("a"), {0, 0}, 0.0, {}}}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Integrate({{SensorId("a"), {0, 0}, 1.5, {}}}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Integrate({{SensorId("a"), {NAN, 0}, 0.5, {}}}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace topomap::fusion
