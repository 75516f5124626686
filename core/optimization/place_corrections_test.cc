#include "core/optimization/place_corrections.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace topomap::optimization {
namespace {

std::vector<PoseGraphNode> Nodes(std::vector<Pose2d> poses) {
  std::vector<PoseGraphNode> out;
  for (size_t i = 0; i < poses.size(); ++i) {
    out.push_back({PlaceId(static_cast<int64_t>(i) + 1), poses[i], false});
  }
  return out;
}

void ExpectNear(const Eigen::Vector2d& got, const Eigen::Vector2d& want) {
  EXPECT_NEAR(got.x(), want.x(), 1e-12);
  EXPECT_NEAR(got.y(), want.y(), 1e-12);
}

// Place 1 does not move; place 2 turns a quarter turn about its own centre
// and shifts by (1, 0). A point 1 m ahead of place 2 (x axis of its frame)
// ends 1 m ahead of it along the new heading.
TEST(PlaceCorrectionsTest, CarriesPointsInThePlaceFrame) {
  const auto before = Nodes({{0, 0, 0}, {5, 5, 0}});
  const auto after = Nodes({{0, 0, 0}, {6, 5, M_PI / 2}});
  auto c = PlaceCorrections::Create(before, after);
  ASSERT_TRUE(c.ok()) << c.status();
  ExpectNear(*c->Apply(PlaceId(1), {3, 4}), {3, 4});
  ExpectNear(*c->Apply(PlaceId(2), {6, 5}), {6, 6});
  ExpectNear(*c->Apply(PlaceId(2), {5, 5}), {6, 5});
  auto pose = c->ApplyToPose(PlaceId(2), {5, 5, 0.25});
  ASSERT_TRUE(pose.ok());
  EXPECT_NEAR(pose->x, 6, 1e-12);
  EXPECT_NEAR(pose->y, 5, 1e-12);
  EXPECT_NEAR(pose->heading, 0.25 + M_PI / 2, 1e-12);
}

TEST(PlaceCorrectionsTest, MapsOldPosesOntoNewOnes) {
  const auto before = Nodes({{1, 2, 3.0}, {-4, 0.5, -1.0}});
  const auto after = Nodes({{1.3, 1.8, -3.1}, {-4.2, 0.9, -0.8}});
  auto c = PlaceCorrections::Create(before, after);
  ASSERT_TRUE(c.ok());
  for (size_t i = 0; i < before.size(); ++i) {
    auto moved = c->ApplyToPose(before[i].id, before[i].pose);
    ASSERT_TRUE(moved.ok());
    EXPECT_NEAR(moved->x, after[i].pose.x, 1e-12);
    EXPECT_NEAR(moved->y, after[i].pose.y, 1e-12);
    EXPECT_NEAR(moved->heading, after[i].pose.heading, 1e-12);
  }
}

TEST(PlaceCorrectionsTest, FollowCopiesTheLeadersMotion) {
  auto c = PlaceCorrections::Create(Nodes({{0, 0, 0}}), Nodes({{1, 0, M_PI}}));
  ASSERT_TRUE(c.ok());
  ASSERT_TRUE(c->Follow(PlaceId(9), PlaceId(1)).ok());
  EXPECT_EQ(c->size(), 2);
  ExpectNear(*c->Apply(PlaceId(9), {2, 0}), *c->Apply(PlaceId(1), {2, 0}));
  EXPECT_EQ(c->Follow(PlaceId(9), PlaceId(1)).code(),
            absl::StatusCode::kAlreadyExists);
  EXPECT_EQ(c->Follow(PlaceId(10), PlaceId(77)).code(),
            absl::StatusCode::kNotFound);
}

TEST(PlaceCorrectionsTest, ApplyInPlaceIsAllOrNothing) {
  auto c = PlaceCorrections::Create(Nodes({{0, 0, 0}}), Nodes({{1, 0, 0}}));
  ASSERT_TRUE(c.ok());
  std::vector<Eigen::Vector2d> positions = {{0, 0}, {2, 2}};
  const std::vector<PlaceId> bad = {PlaceId(1), PlaceId(2)};
  EXPECT_EQ(c->ApplyInPlace(bad, absl::MakeSpan(positions)).code(),
            absl::StatusCode::kNotFound);
  ExpectNear(positions[0], {0, 0});  // untouched
  const std::vector<PlaceId> good = {PlaceId(1), PlaceId(1)};
  ASSERT_TRUE(c->ApplyInPlace(good, absl::MakeSpan(positions)).ok());
  ExpectNear(positions[0], {1, 0});
  ExpectNear(positions[1], {3, 2});
  const std::vector<PlaceId> short_list = {PlaceId(1)};
  EXPECT_EQ(c->ApplyInPlace(short_list, absl::MakeSpan(positions)).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(c->Apply(PlaceId(3), {0, 0}).status().code(),
            absl::StatusCode::kNotFound);
}

TEST(PlaceCorrectionsTest, RejectsMismatchedInput) {
  const auto one = Nodes({{0, 0, 0}});
  const auto two = Nodes({{0, 0, 0}, {1, 0, 0}});
  EXPECT_EQ(PlaceCorrections::Create(one, two).status().code(),
            absl::StatusCode::kInvalidArgument);
  auto renamed = two;
  renamed[1].id = PlaceId(5);
  EXPECT_EQ(PlaceCorrections::Create(two, renamed).status().code(),
            absl::StatusCode::kInvalidArgument);
  auto repeated = two;
  repeated[1].id = PlaceId(1);
  EXPECT_EQ(PlaceCorrections::Create(repeated, repeated).status().code(),
            absl::StatusCode::kInvalidArgument);
  auto nan = two;
  nan[0].pose.x = std::nan("");
  EXPECT_EQ(PlaceCorrections::Create(two, nan).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace topomap::optimization
