#include "core/localization/localizer.h"

#include <gtest/gtest.h>

#include <random>

namespace topomap::localization {
namespace {

constexpr int kDim = 16;

// A map of `n` nodes with well-separated random prototypes, placed on a
// 2 m x 2 m patch of floor, connected as a strip of triangles.
gcs::GrowingCellStructures MakeMap(int n, std::mt19937& rng) {
  std::uniform_real_distribution<float> proto(0.0f, 100.0f);
  std::uniform_real_distribution<double> pos(0.0, 2.0);
  gcs::GcsState state;
  state.dimension = kDim;
  for (int i = 0; i < n; ++i) {
    gcs::Node node;
    node.id = NodeId(i);
    node.prototype =
        Eigen::VectorXf::NullaryExpr(kDim, [&] { return proto(rng); });
    node.position = {pos(rng), pos(rng)};
    node.win_count = 1;
    for (int j : {i - 2, i - 1, i + 1, i + 2}) {
      if (j >= 0 && j < n) node.neighbours.push_back(NodeId(j));
    }
    state.nodes.push_back(node);
  }
  state.next_id = n;
  gcs::GcsOptions options;
  options.dimension = kDim;
  auto map = gcs::GrowingCellStructures::FromState(options, state);
  EXPECT_TRUE(map.ok()) << map.status();
  return *std::move(map);
}

// Observations of the nodes in `ids` from a vehicle at `pose`: descriptors
// are the prototypes plus noise, offsets are the body-frame positions.
void Observe(const gcs::GrowingCellStructures& map, const std::vector<int>& ids,
             const Pose2d& pose, std::mt19937& rng, DescriptorMatrix* d,
             OffsetMatrix* o) {
  std::normal_distribution<float> noise(0.0f, 1.0f);
  d->resize(ids.size(), kDim);
  o->resize(ids.size(), 2);
  for (size_t k = 0; k < ids.size(); ++k) {
    const gcs::Node* node = map.node(NodeId(ids[k]));
    d->row(k) =
        node->prototype.transpose() +
        Eigen::RowVectorXf::NullaryExpr(kDim, [&] { return noise(rng); });
    o->row(k) =
        (pose.rotation().transpose() * (node->position - pose.translation()))
            .transpose();
  }
}

LocalizerOptions Options() {
  LocalizerOptions options;
  options.max_descriptor_distance = 30.0;
  options.inlier_radius_m = 0.02;
  return options;
}

// A camera 6% higher than its model says sees offsets 6% short: the
// placement measures that factor instead of losing the frame's edges.
TEST(LocalizerTest, MeasuresTheGroundScaleOfTheOffsets) {
  std::mt19937 rng(4);
  auto map = MakeMap(200, rng);
  const Pose2d truth{0.9, 1.2, -0.4};
  std::vector<int> ids;
  for (int i = 0; i < 80; ++i) ids.push_back(i * 2);
  DescriptorMatrix d;
  OffsetMatrix o;
  Observe(map, ids, truth, rng, &d, &o);
  o /= 1.06;
  auto result = Localize(map, d, o, std::nullopt, Options());
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_NEAR(result->scale, 1.06, 1e-6);
  EXPECT_NEAR(result->pose.x, truth.x, 1e-6);
  EXPECT_NEAR(result->pose.y, truth.y, 1e-6);
  EXPECT_NEAR(result->pose.heading, truth.heading, 1e-6);
  EXPECT_EQ(result->supporting_matches, 80);
  // Beyond max_scale_mismatch it is no placement at all.
  o /= 1.2;
  EXPECT_FALSE(Localize(map, d, o, std::nullopt, Options()).ok());
}

// Cells at or above the id bound (a vehicle's own recent trail) are not
// matched, even when they are the best.
TEST(LocalizerTest, MatchesOnlyCellsBelowTheIdBound) {
  std::mt19937 rng(6);
  auto map = MakeMap(200, rng);
  const Pose2d truth{1.0, 1.0, 0.3};
  std::vector<int> ids;
  for (int i = 0; i < 60; ++i) ids.push_back(i * 3);  // 0..177
  DescriptorMatrix d;
  OffsetMatrix o;
  Observe(map, ids, truth, rng, &d, &o);
  auto all = Localize(map, d, o, std::nullopt, Options(), NodeId(200));
  ASSERT_TRUE(all.ok()) << all.status();
  EXPECT_EQ(all->supporting_matches, 60);
  auto early = Localize(map, d, o, std::nullopt, Options(), NodeId(90));
  ASSERT_TRUE(early.ok()) << early.status();
  EXPECT_EQ(early->supporting_matches, 30);  // ids 0, 3, ..., 87
  for (NodeId n : early->support_nodes) EXPECT_LT(n.value(), 90);
  EXPECT_FALSE(Localize(map, d, o, std::nullopt, Options(), NodeId(0)).ok());
}

TEST(LocalizerTest, RecoversPoseWithoutPrior) {
  std::mt19937 rng(1);
  auto map = MakeMap(200, rng);
  const Pose2d truth{1.1, 0.7, 0.9};
  std::vector<int> ids;
  for (int i = 0; i < 60; ++i) ids.push_back(i * 3);
  DescriptorMatrix d;
  OffsetMatrix o;
  Observe(map, ids, truth, rng, &d, &o);

  auto result = Localize(map, d, o, std::nullopt, Options());
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_NEAR(result->pose.x, truth.x, 1e-6);
  EXPECT_NEAR(result->pose.y, truth.y, 1e-6);
  EXPECT_NEAR(result->pose.heading, truth.heading, 1e-6);
  EXPECT_EQ(result->supporting_matches, 60);
  EXPECT_EQ(result->support_nodes.size(), 60u);
  EXPECT_GT(result->confidence, 0.99);
}

TEST(LocalizerTest, RejectsOutliersThatMatchTheWrongPlace) {
  std::mt19937 rng(2);
  auto map = MakeMap(300, rng);
  const Pose2d truth{0.4, 1.6, -2.0};
  std::vector<int> ids;
  for (int i = 0; i < 40; ++i) ids.push_back(i);
  DescriptorMatrix d;
  OffsetMatrix o;
  Observe(map, ids, truth, rng, &d, &o);
  // A third of the observations claim offsets from somewhere else entirely.
  std::uniform_real_distribution<double> wild(-1.0, 1.0);
  for (int k = 0; k < 14; ++k)
    o.row(k) = Eigen::RowVector2d(wild(rng), wild(rng));

  auto result = Localize(map, d, o, std::nullopt, Options());
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_NEAR(result->pose.x, truth.x, 1e-6);
  EXPECT_NEAR(result->pose.y, truth.y, 1e-6);
  EXPECT_NEAR(WrapAngle(result->pose.heading - truth.heading), 0.0, 1e-6);
  EXPECT_EQ(result->supporting_matches, 26);
  EXPECT_EQ(result->candidate_matches, 40);
}

TEST(LocalizerTest, ZeroOffsetsUseHeadingPriorAndConsensus) {
  std::mt19937 rng(3);
  auto map = MakeMap(50, rng);
  // A scan-signature sensor: every descriptor describes the vehicle's own
  // place, so all votes point at that node's position.
  DescriptorMatrix d(10, kDim);
  for (int k = 0; k < 10; ++k)
    d.row(k) = map.node(NodeId(7))->prototype.transpose();
  OffsetMatrix o = OffsetMatrix::Zero(10, 2);
  LocalizerOptions options = Options();
  options.min_matches = 4;
  options.min_inliers = 4;
  auto result = Localize(map, d, o, 0.25, options);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_FALSE(result->heading_observed);
  EXPECT_DOUBLE_EQ(result->pose.heading, 0.25);
  EXPECT_NEAR(result->pose.x, map.node(NodeId(7))->position.x(), 1e-12);
  EXPECT_NEAR(result->pose.y, map.node(NodeId(7))->position.y(), 1e-12);
}

TEST(LocalizerTest, HeadingPriorDiscardsFarHypotheses) {
  std::mt19937 rng(4);
  auto map = MakeMap(100, rng);
  const Pose2d truth{1.0, 1.0, 1.0};
  std::vector<int> ids;
  for (int i = 0; i < 30; ++i) ids.push_back(i);
  DescriptorMatrix d;
  OffsetMatrix o;
  Observe(map, ids, truth, rng, &d, &o);
  // A prior far from the truth leaves no admissible hypothesis.
  auto wrong = Localize(map, d, o, -2.0, Options());
  EXPECT_EQ(wrong.status().code(), absl::StatusCode::kNotFound);
  auto right = Localize(map, d, o, 0.95, Options());
  ASSERT_TRUE(right.ok()) << right.status();
  EXPECT_NEAR(right->pose.heading, 1.0, 1e-6);
}

TEST(LocalizerTest, NotFoundWhenNothingMatches) {
  std::mt19937 rng(5);
  auto map = MakeMap(50, rng);
  DescriptorMatrix d = DescriptorMatrix::Constant(20, kDim, 1000.0f);
  OffsetMatrix o = OffsetMatrix::Zero(20, 2);
  auto result = Localize(map, d, o, std::nullopt, Options());
  EXPECT_EQ(result.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(result.status().message().find("matched"), std::string::npos);
}

TEST(LocalizerTest, EmptyMapAndBadInput) {
  gcs::GcsOptions options;
  options.dimension = kDim;
  gcs::GcsState empty;
  empty.dimension = kDim;
  auto map = gcs::GrowingCellStructures::FromState(options, empty);
  ASSERT_TRUE(map.ok()) << map.status();
  DescriptorMatrix d = DescriptorMatrix::Zero(3, kDim);
  OffsetMatrix o = OffsetMatrix::Zero(3, 2);
  EXPECT_EQ(Localize(*map, d, o, std::nullopt, Options()).status().code(),
            absl::StatusCode::kNotFound);
  OffsetMatrix short_o = OffsetMatrix::Zero(2, 2);
  EXPECT_EQ(Localize(*map, d, short_o, std::nullopt, Options()).status().code(),
            absl::StatusCode::kInvalidArgument);
  DescriptorMatrix wrong_dim = DescriptorMatrix::Zero(3, kDim + 1);
  EXPECT_EQ(
      Localize(*map, wrong_dim, o, std::nullopt, Options()).status().code(),
      absl::StatusCode::kInvalidArgument);
}

TEST(LocalizerTest, NeverChangesTheMap) {
  std::mt19937 rng(6);
  auto map = MakeMap(80, rng);
  const gcs::GcsState before = map.ExportState();
  std::vector<int> ids = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10};
  DescriptorMatrix d;
  OffsetMatrix o;
  Observe(map, ids, {0.5, 0.5, 0.1}, rng, &d, &o);
  ASSERT_TRUE(Localize(map, d, o, std::nullopt, Options()).ok());
  const gcs::GcsState after = map.ExportState();
  ASSERT_EQ(before.nodes.size(), after.nodes.size());
  for (size_t i = 0; i < before.nodes.size(); ++i) {
    EXPECT_EQ(before.nodes[i].prototype, after.nodes[i].prototype);
    EXPECT_EQ(before.nodes[i].position, after.nodes[i].position);
    EXPECT_EQ(before.nodes[i].win_count, after.nodes[i].win_count);
  }
}

}  // namespace
}  // namespace topomap::localization
