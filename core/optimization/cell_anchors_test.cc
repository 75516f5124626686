#include "core/optimization/cell_anchors.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "core/optimization/pose_graph_test_util.h"

namespace topomap::optimization {
namespace {

void ExpectNear(const Eigen::Vector2d& got, const Eigen::Vector2d& want,
                double tol = 1e-12) {
  EXPECT_NEAR(got.x(), want.x(), tol);
  EXPECT_NEAR(got.y(), want.y(), tol);
}

// Pose2d's convention: at heading pi/2 the place's x axis points along the
// world's +y.
TEST(CellAnchorsTest, OffsetIsInThePlaceFrame) {
  const Pose2d place{2, 3, M_PI / 2};
  const CellAnchor a = AnchorCell(PlaceId(4), place, {2, 5});
  EXPECT_EQ(a.place, PlaceId(4));
  ExpectNear(a.offset, {2, 0});
  ExpectNear(AnchoredPosition(place, a), {2, 5});
}

TEST(CellAnchorsTest, AnchorThenPositionIsTheIdentity) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-10, 10);
  for (int i = 0; i < 100; ++i) {
    const Pose2d place{u(rng), u(rng), u(rng) / 3};
    const Eigen::Vector2d world(u(rng), u(rng));
    ExpectNear(AnchoredPosition(place, AnchorCell(PlaceId(1), place, world)),
               world, 1e-12);
  }
}

TEST(CellAnchorsTest, AnchorsToTheNearestObserver) {
  const std::vector<PoseGraphNode> observers = {{PlaceId(3), {0, 0, 0}, false},
                                                {PlaceId(2), {4, 0, 0}, false},
                                                {PlaceId(1), {4, 2, 0}, false}};
  auto a = AnchorToNearest({3.5, 0.5}, observers);
  ASSERT_TRUE(a.ok());
  EXPECT_EQ(a->place, PlaceId(2));
  ExpectNear(a->offset, {-0.5, 0.5});
  // (4, 1) is 1 m from both 2 and 1: the smaller id wins.
  auto tie = AnchorToNearest({4, 1}, observers);
  ASSERT_TRUE(tie.ok());
  EXPECT_EQ(tie->place, PlaceId(1));
  EXPECT_EQ(AnchorToNearest({0, 0}, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(AnchorToNearest({std::nan(""), 0}, observers).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// A loop closes: the second half of a line of places bends by 0.1 rad about
// place 3. Cells anchored there bend with it, cells of places 1-3 stay.
struct Bend {
  std::vector<PoseGraphNode> before, after;
  Bend() {
    for (int i = 0; i < 6; ++i) {
      const Pose2d old_pose{2.0 * i, 0, 0};
      Pose2d new_pose = old_pose;
      if (i > 2) new_pose = Compose({4, 0, 0.1}, {2.0 * (i - 2), 0, 0});
      before.push_back({PlaceId(i + 1), old_pose, false});
      after.push_back({PlaceId(i + 1), new_pose, false});
    }
  }
};

TEST(CellAnchorsTest, ReanchorMovesCellsWithTheirPlaces) {
  Bend bend;
  const std::vector<PlaceId> anchors = {PlaceId(1), PlaceId(3), PlaceId(6),
                                        PlaceId(6)};
  const std::vector<Eigen::Vector2d> cells = {
      {0.5, 0.5}, {4, -1}, {10, 0}, {10.5, 1}};
  auto moved = ReanchorCells(bend.before, bend.after, anchors, cells);
  ASSERT_TRUE(moved.ok()) << moved.status();
  ASSERT_EQ(moved->size(), 4u);
  ExpectNear((*moved)[0], cells[0]);
  ExpectNear((*moved)[1], cells[1]);
  // Under place 6 exactly: it is where place 6 went.
  ExpectNear((*moved)[2], bend.after[5].pose.translation());
  // Half a metre ahead and 1 m to the side of place 6, in its new frame.
  ExpectNear((*moved)[3],
             AnchoredPosition(bend.after[5].pose, {PlaceId(6), {0.5, 1}}));
  // The distance between two cells of one anchor is kept.
  EXPECT_NEAR(((*moved)[3] - (*moved)[2]).norm(), (cells[3] - cells[2]).norm(),
              1e-12);
}

// Reanchoring is the offset form in one step: anchor at the old poses, place
// at the new ones.
TEST(CellAnchorsTest, ReanchorEqualsOffsetsUnderTheNewPoses) {
  Bend bend;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1, 11);
  std::vector<PlaceId> anchor_ids;
  std::vector<CellAnchor> anchors;
  std::vector<Eigen::Vector2d> cells;
  for (int i = 0; i < 200; ++i) {
    const Eigen::Vector2d cell(u(rng), u(rng) / 5);
    auto a = AnchorToNearest(cell, bend.before);
    ASSERT_TRUE(a.ok());
    anchors.push_back(*a);
    anchor_ids.push_back(a->place);
    cells.push_back(cell);
  }
  auto moved = ReanchorCells(bend.before, bend.after, anchor_ids, cells);
  auto placed = AnchoredPositions(bend.after, anchors);
  ASSERT_TRUE(moved.ok() && placed.ok());
  for (size_t i = 0; i < cells.size(); ++i) {
    ExpectNear((*moved)[i], (*placed)[i], 1e-12);
  }
}

TEST(CellAnchorsTest, UnknownAnchorsAreNotFound) {
  Bend bend;
  const std::vector<PlaceId> anchors = {PlaceId(1), PlaceId(42)};
  const std::vector<Eigen::Vector2d> cells = {{0, 0}, {1, 1}};
  EXPECT_EQ(
      ReanchorCells(bend.before, bend.after, anchors, cells).status().code(),
      absl::StatusCode::kNotFound);
  const std::vector<CellAnchor> offsets = {{PlaceId(42), {0, 0}}};
  EXPECT_EQ(AnchoredPositions(bend.after, offsets).status().code(),
            absl::StatusCode::kNotFound);
  auto repeated = bend.after;
  repeated[1].id = PlaceId(1);
  EXPECT_EQ(AnchoredPositions(repeated, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// The whole of issue 15's first part on the drifted square: cells laid down
// 1-2 m around each place at its dead-reckoned pose carry the drift; after
// the loop is closed and they are re-anchored, they are as good as the
// places.
TEST(CellAnchorsTest, CellsFollowALoopClosure) {
  const std::vector<Pose2d> truth = testing::SquareLoop(10, 20.0);
  const testing::Chain chain =
      testing::DriftedChain(truth, 1, testing::OdometryNoise{});
  std::vector<PoseConstraint> edges = chain.odometry;
  edges.push_back(testing::LoopEdge(40, 1, truth.back(), truth.front()));
  auto result = OptimizePoseGraph(chain.nodes, edges);
  ASSERT_TRUE(result.ok()) << result.status();

  std::mt19937 rng(8);
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  std::vector<PlaceId> anchors;
  std::vector<Eigen::Vector2d> laid, true_positions;
  for (size_t i = 0; i < truth.size(); ++i) {
    for (int k = 0; k < 5; ++k) {
      const CellAnchor offset{chain.nodes[i].id, {u(rng), u(rng)}};
      anchors.push_back(offset.place);
      laid.push_back(AnchoredPosition(chain.nodes[i].pose, offset));
      true_positions.push_back(AnchoredPosition(truth[i], offset));
    }
  }
  auto moved = ReanchorCells(chain.nodes, result->nodes, anchors, laid);
  ASSERT_TRUE(moved.ok()) << moved.status();
  double before = 0.0, after = 0.0;
  for (size_t c = 0; c < laid.size(); ++c) {
    before += (laid[c] - true_positions[c]).norm() / laid.size();
    after += ((*moved)[c] - true_positions[c]).norm() / laid.size();
  }
  const double places_after = testing::MeanError(result->nodes, truth);
  EXPECT_GT(before, 0.5);
  EXPECT_LT(after, 0.2 * before) << "before " << before;
  // As good as the places themselves (1.11 m -> 0.146 m, the places'
  // 0.146 m): an offset adds its anchor's heading error times at most 2.8 m,
  // which averages out over the cells around a place.
  EXPECT_NEAR(after, places_after, 0.01);
}

}  // namespace
}  // namespace topomap::optimization
