#include "core/optimization/pose_graph_2d.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <utility>
#include <vector>

#include "core/optimization/pose_graph_test_util.h"

namespace topomap::optimization {
namespace {

using testing::Chain;
using testing::DriftedChain;
using testing::LoopEdge;
using testing::MeanError;
using testing::OdometryNoise;
using testing::SquareLoop;

// A 20 m square, 40 places 2 m apart, dead-reckoned with a heading drift of
// 0.004 rad and 1% scale a step: the last place ends about a metre from the
// first.
struct SquareScene {
  std::vector<Pose2d> truth = SquareLoop(10, 20.0);
  Chain chain = DriftedChain(truth, 1, OdometryNoise{});
  int last() const { return static_cast<int>(truth.size()); }
  // The loop a revisit of the start would add: from the last place to the
  // first, measured from the truth.
  PoseConstraint closing_loop() const {
    return LoopEdge(last(), 1, truth.back(), truth.front());
  }
  std::vector<PoseConstraint> with(std::vector<PoseConstraint> loops) const {
    std::vector<PoseConstraint> all = chain.odometry;
    all.insert(all.end(), loops.begin(), loops.end());
    return all;
  }
};

TEST(PoseGraph2dTest, OneCorrectLoopRecoversTheSquare) {
  SquareScene scene;
  const double drift = MeanError(scene.chain.nodes, scene.truth);
  const double end_gap =
      Distance(scene.chain.nodes.back().pose,
               Compose(scene.truth.front(),
                       Between(scene.truth.front(), scene.truth.back())));
  ASSERT_GT(drift, 0.3) << "the scene must drift to test anything";
  ASSERT_GT(end_gap, 0.5);

  auto result =
      OptimizePoseGraph(scene.chain.nodes, scene.with({scene.closing_loop()}));
  ASSERT_TRUE(result.ok()) << result.status();
  // The loop closes to within its own sigma (2 cm)...
  const Pose2d closed =
      Compose(result->nodes.back().pose, scene.closing_loop().measurement);
  EXPECT_LT(Distance(closed, result->nodes.front().pose), 0.02);
  // ...and most of the drift is gone. Not all: a heading bias bends every
  // side, and one loop only tells where the end is (the maximum-likelihood
  // answer, given the odometry's covariance, keeps 13% of it).
  const double error = MeanError(result->nodes, scene.truth);
  EXPECT_LT(error, 0.15 * drift) << "drift " << drift;
  EXPECT_LT(error, 0.002 * 80.0) << "0.2% of the 80 m pass";
  ASSERT_EQ(result->loops.size(), 1u);
  EXPECT_TRUE(result->loops[0].accepted);
  EXPECT_EQ(result->loops[0].constraint_index, scene.last() - 1);
  EXPECT_GT(result->loops[0].switch_value, 0.9);
  EXPECT_EQ(result->summary.loops_accepted, 1);
  EXPECT_EQ(result->summary.loops_rejected, 0);
  EXPECT_TRUE(result->summary.converged);
  EXPECT_LT(result->summary.final_cost, result->summary.initial_cost);
  // The gauge: the first place is held where it was.
  EXPECT_EQ(result->nodes[0].pose.x, scene.chain.nodes[0].pose.x);
  EXPECT_EQ(result->nodes[0].pose.y, scene.chain.nodes[0].pose.y);
  EXPECT_EQ(result->nodes[0].pose.heading, scene.chain.nodes[0].pose.heading);
  for (const PoseGraphNode& n : result->nodes) {
    EXPECT_GT(n.pose.heading, -M_PI);
    EXPECT_LE(n.pose.heading, M_PI);
  }
}

TEST(PoseGraph2dTest, WithoutALoopTheDriftStays) {
  SquareScene scene;
  auto result = OptimizePoseGraph(scene.chain.nodes, scene.chain.odometry);
  ASSERT_TRUE(result.ok()) << result.status();
  // Odometry alone is already its own optimum: nothing moves.
  for (size_t i = 0; i < result->nodes.size(); ++i) {
    EXPECT_NEAR(result->nodes[i].pose.x, scene.chain.nodes[i].pose.x, 1e-9);
    EXPECT_NEAR(result->nodes[i].pose.y, scene.chain.nodes[i].pose.y, 1e-9);
  }
  EXPECT_TRUE(result->loops.empty());
}

// A revisit that localised at the wrong place: place 15 (on the second side)
// claimed to be where place 32 (on the fourth) is, with the confidence of a
// good match.
PoseConstraint FalseLoop(const SquareScene& scene) {
  return LoopEdge(32, 15, scene.truth[31], scene.truth[31]);
}

TEST(PoseGraph2dTest, OneFalseLoopIsRejectedAndBarelyChangesTheMap) {
  SquareScene scene;
  auto clean =
      OptimizePoseGraph(scene.chain.nodes, scene.with({scene.closing_loop()}));
  auto fooled = OptimizePoseGraph(
      scene.chain.nodes, scene.with({scene.closing_loop(), FalseLoop(scene)}));
  ASSERT_TRUE(clean.ok()) << clean.status();
  ASSERT_TRUE(fooled.ok()) << fooled.status();

  const double clean_error = MeanError(clean->nodes, scene.truth);
  const double fooled_error = MeanError(fooled->nodes, scene.truth);
  EXPECT_LT(std::abs(fooled_error - clean_error), 0.1 * clean_error)
      << "clean " << clean_error << " fooled " << fooled_error;
  double moved = 0.0;
  for (size_t i = 0; i < clean->nodes.size(); ++i) {
    moved += Distance(clean->nodes[i].pose, fooled->nodes[i].pose);
  }
  EXPECT_LT(moved / clean->nodes.size(), 0.1 * clean_error);

  ASSERT_EQ(fooled->loops.size(), 2u);
  EXPECT_TRUE(fooled->loops[0].accepted);
  EXPECT_FALSE(fooled->loops[1].accepted);
  EXPECT_LT(fooled->loops[1].switch_value, 0.5);
  EXPECT_GT(fooled->loops[1].chi2_final, 1000.0);
  EXPECT_EQ(fooled->summary.loops_accepted, 1);
  EXPECT_EQ(fooled->summary.loops_rejected, 1);
  EXPECT_EQ(fooled->summary.solves, PoseGraphOptions{}.warm_start_steps + 2);
}

// The same over drifts from none to 0.24 rad (3.8 stated sigma) and false
// loops between places 6 m to 28 m apart: every true loop kept, every false
// one rejected, the map within 10% of the one without the false loop.
TEST(PoseGraph2dTest, GuardHoldsOverSeedsAndFalseLoops) {
  const std::vector<Pose2d> truth = SquareLoop(10, 20.0);
  for (uint32_t seed = 1; seed <= 6; ++seed) {
    OdometryNoise noise;
    noise.seed = seed;
    noise.heading_bias = (seed % 3) * 0.003;
    const Chain chain = DriftedChain(truth, 1, noise);
    std::vector<PoseConstraint> clean_edges = chain.odometry;
    clean_edges.push_back(LoopEdge(40, 1, truth.back(), truth.front()));
    auto clean = OptimizePoseGraph(chain.nodes, clean_edges);
    ASSERT_TRUE(clean.ok()) << clean.status();
    ASSERT_TRUE(clean->loops[0].accepted) << "seed " << seed;
    const double clean_error = MeanError(clean->nodes, truth);
    for (const auto& [from, to] : std::vector<std::pair<int, int>>{{5, 1},
                                                                   {12, 5},
                                                                   {19, 1},
                                                                   {26, 17},
                                                                   {33, 9},
                                                                   {40, 21},
                                                                   {36, 33},
                                                                   {22, 10}}) {
      std::vector<PoseConstraint> edges = clean_edges;
      // `from` claims to be where `to` is... at `from`'s own true pose.
      edges.push_back(LoopEdge(from, to, truth[from - 1], truth[from - 1]));
      auto fooled = OptimizePoseGraph(chain.nodes, edges);
      ASSERT_TRUE(fooled.ok()) << fooled.status();
      SCOPED_TRACE(::testing::Message()
                   << "seed " << seed << " false loop " << from << "->" << to);
      EXPECT_TRUE(fooled->loops[0].accepted);
      EXPECT_FALSE(fooled->loops[1].accepted);
      EXPECT_LT(std::abs(MeanError(fooled->nodes, truth) - clean_error),
                0.1 * clean_error);
    }
  }
}

// A longer loop (100 places, 200 m) with more drift (0.006 rad a step, the
// loop 6 sigma out by the odometry's stated covariance), and a false loop
// between places 22 m apart. Switches alone keep the map from folding but
// lose the true loop with it; the odometry check rules the false one out
// before any solve (chi^2 264 against the chain), and the map is corrected.
TEST(PoseGraph2dTest, OdometryCheckRulesOutAFalseLoopOnALongChain) {
  const std::vector<Pose2d> truth = SquareLoop(25, 50.0);
  OdometryNoise noise;
  noise.seed = 5;
  noise.heading_bias = 0.006;
  const Chain chain = DriftedChain(truth, 1, noise);
  std::vector<PoseConstraint> clean_edges = chain.odometry;
  clean_edges.push_back(LoopEdge(100, 1, truth.back(), truth.front()));
  std::vector<PoseConstraint> edges = clean_edges;
  edges.push_back(LoopEdge(100, 12, truth[99], truth[99]));

  auto clean = OptimizePoseGraph(chain.nodes, clean_edges);
  auto fooled = OptimizePoseGraph(chain.nodes, edges);
  ASSERT_TRUE(clean.ok() && fooled.ok());
  const double drift = MeanError(chain.nodes, truth);
  const double clean_error = MeanError(clean->nodes, truth);
  EXPECT_LT(clean_error, 0.1 * drift) << "drift " << drift;
  EXPECT_TRUE(fooled->loops[0].accepted);
  EXPECT_LT(fooled->loops[0].odometry_chi2, 100.0);
  EXPECT_FALSE(fooled->loops[1].accepted);
  EXPECT_GT(fooled->loops[1].odometry_chi2, 100.0);
  EXPECT_EQ(fooled->loops[1].switch_value, 0.0);
  EXPECT_LT(std::abs(MeanError(fooled->nodes, truth) - clean_error),
            0.1 * clean_error);

  PoseGraphOptions switches_only;
  switches_only.odometry_chi2_gate = std::numeric_limits<double>::infinity();
  auto unchecked = OptimizePoseGraph(chain.nodes, edges, switches_only);
  ASSERT_TRUE(unchecked.ok());
  EXPECT_FALSE(unchecked->loops[1].accepted);
  EXPECT_FALSE(unchecked->loops[0].accepted)
      << "without the check, the true loop went with the false one";
  EXPECT_GT(MeanError(unchecked->nodes, truth), 0.5 * drift);
}

// Switches judged at the dead-reckoned poses: the true loop, 50 sigma out
// there, is switched off and the drift stays.
TEST(PoseGraph2dTest, WithoutTheWarmStartTheTrueLoopIsSwitchedOff) {
  SquareScene scene;
  PoseGraphOptions cold;
  cold.cauchy_warm_start = false;
  auto result = OptimizePoseGraph(scene.chain.nodes,
                                  scene.with({scene.closing_loop()}), cold);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_FALSE(result->loops[0].accepted);
  EXPECT_LT(result->loops[0].switch_value, 0.01);
  EXPECT_GT(MeanError(result->nodes, scene.truth),
            0.9 * MeanError(scene.chain.nodes, scene.truth));
}

// The guard is what saves the map: without switches and with a plain
// quadratic loss, the same false loop folds the square.
TEST(PoseGraph2dTest, WithoutTheGuardTheFalseLoopFoldsTheMap) {
  SquareScene scene;
  PoseGraphOptions unguarded;
  unguarded.switchable_loops = false;
  unguarded.loop_loss = RobustLoss::kNone;
  unguarded.loop_chi2_gate = std::numeric_limits<double>::infinity();
  unguarded.odometry_chi2_gate = std::numeric_limits<double>::infinity();
  auto clean = OptimizePoseGraph(scene.chain.nodes,
                                 scene.with({scene.closing_loop()}), unguarded);
  auto fooled = OptimizePoseGraph(
      scene.chain.nodes, scene.with({scene.closing_loop(), FalseLoop(scene)}),
      unguarded);
  ASSERT_TRUE(clean.ok() && fooled.ok());
  EXPECT_GT(MeanError(fooled->nodes, scene.truth),
            5.0 * MeanError(clean->nodes, scene.truth));
  EXPECT_TRUE(fooled->loops[1].accepted);
}

// Two vehicles: A flies the square from the origin, B a smaller square inside
// it, placed by a global relocalisation 0.8 m and 0.1 rad off. Three revisits
// of A's places by B join the chains.
struct TwoVehicles {
  static constexpr int64_t kBFirst = 1001;
  SquareScene a;
  std::vector<Pose2d> b_truth = SquareLoop(6, 12.0, {4.0, 4.0, 0.0});
  Pose2d b_start{b_truth[0].x + 0.8, b_truth[0].y - 0.5, 0.1};
  Chain b;
  std::vector<PoseGraphNode> nodes;
  std::vector<PoseConstraint> edges;

  TwoVehicles() {
    OdometryNoise b_noise;
    b_noise.seed = 2;
    b_noise.heading_bias = -0.003;
    b = DriftedChain(b_truth, kBFirst, b_noise, b_start);
    nodes = a.chain.nodes;
    nodes.insert(nodes.end(), b.nodes.begin(), b.nodes.end());
    edges = a.with({a.closing_loop()});
    edges.insert(edges.end(), b.odometry.begin(), b.odometry.end());
    // B's places 1001, 1009 and 1017 revisit A's 3, 13 and 23, 4 m to 6 m
    // away (within a camera footprint at a few metres' altitude): loop edges
    // measured from the truth.
    const int pairs[][2] = {{0, 2}, {8, 12}, {16, 22}};
    for (const auto& p : pairs) {
      edges.push_back(LoopEdge(kBFirst + p[0], 1 + p[1], b_truth[p[0]],
                               a.truth[p[1]], 0.05, 0.01));
    }
  }
  std::vector<PoseGraphNode> a_part(const PoseGraphResult& r) const {
    return {r.nodes.begin(), r.nodes.begin() + a.last()};
  }
  std::vector<PoseGraphNode> b_part(const PoseGraphResult& r) const {
    return {r.nodes.begin() + a.last(), r.nodes.end()};
  }
  double error(const PoseGraphResult& r) const {
    return (MeanError(a_part(r), a.truth) * a.last() +
            MeanError(b_part(r), b_truth, kBFirst) * b_truth.size()) /
           nodes.size();
  }
};

TEST(PoseGraph2dTest, InterVehicleLoopsJoinTwoChains) {
  TwoVehicles scene;
  const double b_before =
      MeanError(scene.b.nodes, scene.b_truth, TwoVehicles::kBFirst);
  ASSERT_GT(b_before, 0.5);

  auto result = OptimizePoseGraph(scene.nodes, scene.edges);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_LT(MeanError(scene.a_part(*result), scene.a.truth), 0.2);
  // B has no loop of its own: its bias is corrected only where it revisits
  // A, but its misplaced start is.
  const std::vector<PoseGraphNode> b_after = scene.b_part(*result);
  const double b_after_error =
      MeanError(b_after, scene.b_truth, TwoVehicles::kBFirst);
  EXPECT_LT(b_after_error, 0.25);
  EXPECT_LT(b_after_error, 0.4 * b_before) << "before " << b_before;
  EXPECT_LT(Distance(b_after[0].pose, scene.b_truth[0]),
            0.25 * Distance(scene.b_start, scene.b_truth[0]));
  EXPECT_EQ(result->summary.loops_accepted, 4);
  EXPECT_EQ(result->summary.loops_rejected, 0);
  // Between vehicles there is no odometry chain to check against.
  EXPECT_EQ(result->loops[1].odometry_chi2, -1.0);
  EXPECT_GE(result->loops[0].odometry_chi2, 0.0);
}

// A false loop between the vehicles (B's place 1005 taken for A's place 30,
// 10 m away): no odometry chain judges it, the switches must.
TEST(PoseGraph2dTest, AFalseLoopBetweenVehiclesIsRejected) {
  TwoVehicles scene;
  auto clean = OptimizePoseGraph(scene.nodes, scene.edges);
  std::vector<PoseConstraint> edges = scene.edges;
  edges.push_back(LoopEdge(TwoVehicles::kBFirst + 4, 30, scene.b_truth[4],
                           scene.b_truth[4], 0.05, 0.01));
  auto fooled = OptimizePoseGraph(scene.nodes, edges);
  ASSERT_TRUE(clean.ok() && fooled.ok());
  ASSERT_EQ(fooled->loops.size(), 5u);
  EXPECT_FALSE(fooled->loops[4].accepted);
  EXPECT_EQ(fooled->loops[4].odometry_chi2, -1.0);
  EXPECT_LT(fooled->loops[4].switch_value, 0.5);
  EXPECT_EQ(fooled->summary.loops_accepted, 4);
  const double clean_error = scene.error(*clean);
  EXPECT_LT(std::abs(scene.error(*fooled) - clean_error), 0.1 * clean_error)
      << "clean " << clean_error;
}

// A second vehicle that no loop joins keeps its own frame: its first place is
// held, as the first vehicle's is.
TEST(PoseGraph2dTest, AChainNoLoopJoinsKeepsItsFirstPlace) {
  SquareScene a;
  const std::vector<Pose2d> b_truth = SquareLoop(4, 8.0, {50.0, 0.0, 1.0});
  Chain b = DriftedChain(b_truth, 501, OdometryNoise{});
  std::vector<PoseGraphNode> nodes = a.chain.nodes;
  nodes.insert(nodes.end(), b.nodes.begin(), b.nodes.end());
  std::vector<PoseConstraint> edges = a.with({a.closing_loop()});
  edges.insert(edges.end(), b.odometry.begin(), b.odometry.end());
  auto result = OptimizePoseGraph(nodes, edges);
  ASSERT_TRUE(result.ok()) << result.status();
  const PoseGraphNode& b0 = result->nodes[a.last()];
  EXPECT_EQ(b0.id, PlaceId(501));
  EXPECT_EQ(b0.pose.x, b.nodes[0].pose.x);
  EXPECT_EQ(b0.pose.y, b.nodes[0].pose.y);
  EXPECT_EQ(b0.pose.heading, b.nodes[0].pose.heading);
}

TEST(PoseGraph2dTest, FixedNodesStayWhereTheyAre) {
  SquareScene scene;
  std::vector<PoseGraphNode> nodes = scene.chain.nodes;
  // Hold place 21 (half-way) at its true pose instead of place 1.
  nodes[20].pose = scene.truth[20];
  nodes[20].fixed = true;
  auto result = OptimizePoseGraph(nodes, scene.with({scene.closing_loop()}));
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->nodes[20].pose.x, scene.truth[20].x);
  EXPECT_EQ(result->nodes[20].pose.y, scene.truth[20].y);
  EXPECT_NE(result->nodes[0].pose.x, nodes[0].pose.x);
  EXPECT_TRUE(result->nodes[20].fixed);
}

bool BitEqual(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

TEST(PoseGraph2dTest, TwoRunsAreBitIdentical) {
  SquareScene scene;
  const auto edges = scene.with({scene.closing_loop(), FalseLoop(scene)});
  auto first = OptimizePoseGraph(scene.chain.nodes, edges);
  auto second = OptimizePoseGraph(scene.chain.nodes, edges);
  ASSERT_TRUE(first.ok() && second.ok());
  ASSERT_EQ(first->nodes.size(), second->nodes.size());
  for (size_t i = 0; i < first->nodes.size(); ++i) {
    EXPECT_TRUE(BitEqual(first->nodes[i].pose.x, second->nodes[i].pose.x));
    EXPECT_TRUE(BitEqual(first->nodes[i].pose.y, second->nodes[i].pose.y));
    EXPECT_TRUE(
        BitEqual(first->nodes[i].pose.heading, second->nodes[i].pose.heading));
  }
  for (size_t k = 0; k < first->loops.size(); ++k) {
    EXPECT_TRUE(
        BitEqual(first->loops[k].switch_value, second->loops[k].switch_value));
    EXPECT_TRUE(
        BitEqual(first->loops[k].chi2_final, second->loops[k].chi2_final));
  }
  EXPECT_TRUE(BitEqual(first->summary.final_cost, second->summary.final_cost));
  EXPECT_EQ(first->summary.iterations, second->summary.iterations);
}

// --- Degenerate input: an error status, never a crash. ---------------------

PoseConstraint Edge(int64_t from, int64_t to) {
  return {PlaceId(from),
          PlaceId(to),
          {1.0, 0.0, 0.0},
          Eigen::Matrix3d::Identity(),
          ConstraintKind::kOdometry};
}
std::vector<PoseGraphNode> TwoNodes() {
  return {{PlaceId(1), {0, 0, 0}, false}, {PlaceId(2), {1, 0, 0}, false}};
}

TEST(PoseGraph2dTest, NoNodesIsInvalid) {
  auto result = OptimizePoseGraph({}, {});
  EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(PoseGraph2dTest, NoEdgesIsNothingToOptimise) {
  auto one = OptimizePoseGraph({{PlaceId(1), {0, 0, 0}, false}}, {});
  EXPECT_EQ(one.status().code(), absl::StatusCode::kFailedPrecondition);
  auto two = OptimizePoseGraph(TwoNodes(), {});
  EXPECT_EQ(two.status().code(), absl::StatusCode::kFailedPrecondition);
}

TEST(PoseGraph2dTest, NanInformationIsInvalid) {
  PoseConstraint edge = Edge(1, 2);
  edge.information(1, 1) = std::numeric_limits<double>::quiet_NaN();
  auto result = OptimizePoseGraph(TwoNodes(), {edge});
  EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(result.status().message().find("not finite"), std::string::npos)
      << result.status();
}

TEST(PoseGraph2dTest, BadInformationIsInvalid) {
  PoseConstraint asymmetric = Edge(1, 2);
  asymmetric.information(0, 1) = 0.5;
  PoseConstraint indefinite = Edge(1, 2);
  indefinite.information(2, 2) = -1.0;
  PoseConstraint zero = Edge(1, 2);
  zero.information.setZero();
  for (const PoseConstraint& e : {asymmetric, indefinite, zero}) {
    EXPECT_EQ(OptimizePoseGraph(TwoNodes(), {e}).status().code(),
              absl::StatusCode::kInvalidArgument);
  }
}

TEST(PoseGraph2dTest, BadGraphsAreInvalid) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::vector<PoseGraphNode> repeated = TwoNodes();
  repeated[1].id = PlaceId(1);
  std::vector<PoseGraphNode> nan_pose = TwoNodes();
  nan_pose[1].pose.heading = nan;
  PoseConstraint unknown = Edge(1, 3);
  PoseConstraint self = Edge(2, 2);
  PoseConstraint nan_measurement = Edge(1, 2);
  nan_measurement.measurement.x = nan;
  const auto code = [](const absl::StatusOr<PoseGraphResult>& r) {
    return r.status().code();
  };
  EXPECT_EQ(code(OptimizePoseGraph(repeated, {Edge(1, 2)})),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(OptimizePoseGraph(nan_pose, {Edge(1, 2)})),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(OptimizePoseGraph(TwoNodes(), {unknown})),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(OptimizePoseGraph(TwoNodes(), {self})),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(OptimizePoseGraph(TwoNodes(), {nan_measurement})),
            absl::StatusCode::kInvalidArgument);
}

TEST(PoseGraph2dTest, BadOptionsAreInvalid) {
  PoseGraphOptions options;
  options.switch_prior_information = 0.0;
  EXPECT_EQ(
      OptimizePoseGraph(TwoNodes(), {Edge(1, 2)}, options).status().code(),
      absl::StatusCode::kInvalidArgument);
  options = {};
  options.min_switch_to_accept = 1.5;
  EXPECT_FALSE(options.Validate().ok());
  options = {};
  options.loop_loss_scale = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(options.Validate().ok());
  options = {};
  options.max_iterations = 0;
  EXPECT_FALSE(options.Validate().ok());
  EXPECT_TRUE(PoseGraphOptions{}.Validate().ok());
}

TEST(PoseGraph2dTest, TwoNodesOneEdgeGivesTheMeasurement) {
  auto result = OptimizePoseGraph(
      {{PlaceId(7), {1, 2, 3.0}, false}, {PlaceId(9), {0, 0, 0}, false}},
      {{PlaceId(7),
        PlaceId(9),
        {1.0, -0.5, 0.4},
        Eigen::Matrix3d::Identity(),
        ConstraintKind::kOdometry}});
  ASSERT_TRUE(result.ok()) << result.status();
  const Pose2d want = Compose({1, 2, 3.0}, {1.0, -0.5, 0.4});
  EXPECT_NEAR(result->nodes[1].pose.x, want.x, 1e-6);
  EXPECT_NEAR(result->nodes[1].pose.y, want.y, 1e-6);
  EXPECT_NEAR(result->nodes[1].pose.heading, want.heading, 1e-6);
}

}  // namespace
}  // namespace topomap::optimization
