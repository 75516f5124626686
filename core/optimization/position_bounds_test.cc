#include "core/optimization/position_bounds.h"

#include <gtest/gtest.h>

#include <cmath>

namespace topomap::optimization {
namespace {

PoseConstraint Edge(int from, int to, Pose2d measurement, double sigma_m,
                    double sigma_rad,
                    ConstraintKind kind = ConstraintKind::kOdometry) {
  PoseConstraint c;
  c.from = PlaceId(from);
  c.to = PlaceId(to);
  c.measurement = measurement;
  c.information =
      Eigen::Vector3d(1.0 / (sigma_m * sigma_m), 1.0 / (sigma_m * sigma_m),
                      1.0 / (sigma_rad * sigma_rad))
          .asDiagonal();
  c.kind = kind;
  return c;
}

// Places 1..n one metre apart along x.
std::vector<PoseGraphNode> Line(int n) {
  std::vector<PoseGraphNode> nodes;
  for (int i = 1; i <= n; ++i) nodes.push_back({PlaceId(i), {i - 1.0, 0, 0}});
  return nodes;
}

std::vector<bool> FirstIsRoot(int n) {
  std::vector<bool> roots(n, false);
  roots[0] = true;
  return roots;
}

TEST(PositionBoundsTest,
     VariancesAddAlongAChainAndTheHeadingSwingsThePosition) {
  const auto nodes = Line(4);
  std::vector<PoseConstraint> edges;
  for (int i = 1; i < 4; ++i)
    edges.push_back(Edge(i, i + 1, {1, 0, 0}, 0.01, 0.1));
  const auto b = PositionBounds(nodes, FirstIsRoot(4), edges, 10.0);
  ASSERT_EQ(b.size(), 4u);
  EXPECT_EQ(b[0].position_variance, 0.0);
  EXPECT_NEAR(b[1].position_variance, 1e-4, 1e-12);
  EXPECT_NEAR(b[1].heading_variance, 0.01, 1e-12);
  // Node 3: node 2's 1e-4 + 1e-4 + 0.01 heading variance over 1 m.
  EXPECT_NEAR(b[2].position_variance, 2e-4 + 0.01, 1e-12);
  EXPECT_NEAR(b[3].position_variance, 3e-4 + 0.01 + 0.02, 1e-12);
}

// The motivating case: a stretch crossed only by a coast (sigma 1 m) is
// placed no better than the coast, though its own chain is exact; a second
// joint to the well-placed part brings it back.
TEST(PositionBoundsTest,
     AStretchJoinedOnlyByACoastIsUncertainUntilAnotherJoint) {
  const auto nodes = Line(5);
  std::vector<PoseConstraint> edges = {
      Edge(1, 2, {1, 0, 0}, 0.01, 0.001), Edge(2, 3, {1, 0, 0}, 1.0, 0.1),
      Edge(3, 4, {1, 0, 0}, 0.01, 0.001), Edge(4, 5, {1, 0, 0}, 0.01, 0.001)};
  auto b = PositionBounds(nodes, FirstIsRoot(5), edges, 10.0);
  EXPECT_LT(std::sqrt(b[1].position_variance), 0.02);
  for (int i = 2; i < 5; ++i) EXPECT_GT(std::sqrt(b[i].position_variance), 1.0);

  edges.push_back(Edge(1, 4, {3, 0, 0}, 0.02, 0.01, ConstraintKind::kLoop));
  b = PositionBounds(nodes, FirstIsRoot(5), edges, 10.0);
  EXPECT_LT(std::sqrt(b[3].position_variance), 0.03);
  EXPECT_LT(std::sqrt(b[2].position_variance), 0.04);  // from node 4
  EXPECT_LT(std::sqrt(b[4].position_variance), 0.04);
}

TEST(PositionBoundsTest, ALoopThatDisagreesWithThePosesIsLeftOut) {
  const auto nodes = Line(3);
  std::vector<PoseConstraint> edges = {
      Edge(1, 2, {1, 0, 0}, 0.01, 0.001), Edge(2, 3, {1, 0, 0}, 1.0, 0.1),
      // Says node 3 is 1 m from node 1; the poses say 2 m: chi^2 = 2500.
      Edge(1, 3, {1, 0, 0}, 0.02, 0.01, ConstraintKind::kLoop)};
  const auto b = PositionBounds(nodes, FirstIsRoot(3), edges, 10.0);
  EXPECT_GT(std::sqrt(b[2].position_variance), 1.0);
  const auto trusting = PositionBounds(nodes, FirstIsRoot(3), edges, 1e9);
  EXPECT_LT(std::sqrt(trusting[2].position_variance), 0.03);
}

TEST(PositionBoundsTest, NodesNoChainReachesStayUnknown) {
  const auto nodes = Line(4);
  const std::vector<PoseConstraint> edges = {
      Edge(1, 2, {1, 0, 0}, 0.01, 0.001), Edge(3, 4, {1, 0, 0}, 0.01, 0.001),
      Edge(2, 99, {1, 0, 0}, 0.01, 0.001)};  // an unknown id is skipped
  const auto b = PositionBounds(nodes, FirstIsRoot(4), edges, 10.0);
  EXPECT_TRUE(b[1].known());
  EXPECT_FALSE(b[2].known());
  EXPECT_FALSE(b[3].known());
  // A second root (another vehicle's first place) places its own chain.
  std::vector<bool> roots = {true, false, true, false};
  const auto two = PositionBounds(nodes, roots, edges, 10.0);
  EXPECT_EQ(two[2].position_variance, 0.0);
  EXPECT_TRUE(two[3].known());
}

TEST(PositionBoundsTest, AnUnobservedHeadingIsCappedNotInfinite) {
  PoseConstraint c = Edge(1, 2, {2, 0, 0}, 0.01, 1.0);
  c.information(2, 2) = 1e-6;  // heading variance 1e6
  const PositionBound b = Propagate({0.0, 0.0}, c);
  EXPECT_TRUE(b.known());
  EXPECT_LE(b.heading_variance, 10.0);
  const PositionBound next = Propagate(b, Edge(2, 3, {1, 0, 0}, 0.01, 0.01));
  EXPECT_TRUE(std::isfinite(next.position_variance));
  EXPECT_GT(next.position_variance, 9.0);  // pi^2 over 1 m
  EXPECT_FALSE(Propagate(PositionBound{}, c).known());
}

}  // namespace
}  // namespace topomap::optimization
