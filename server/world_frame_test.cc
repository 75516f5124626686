#include "server/world_frame.h"

#include <gtest/gtest.h>

#include <cmath>

#include "server/proto_conversion.h"

namespace topomap::server {
namespace {

using engine::ApiFrame;

TEST(WorldFrameTest, ImageFrameIsTheEngineFrame) {
  const Pose2d p{1.5, -2.25, 0.75};
  const Pose2d w = ToWorld(ApiFrame::kImage, p);
  EXPECT_EQ(w.x, 1.5);
  EXPECT_EQ(w.y, -2.25);
  EXPECT_EQ(w.heading, 0.75);
  EXPECT_EQ(HeadingFromWorld(ApiFrame::kImage, -3.0), -3.0);
}

// A known pose: 2 m right of the origin and 3 m down the image, heading a
// quarter turn from +x towards +y (image "down", so south): in ENU 2 m
// east, 3 m south, facing south, yaw -pi/2.
TEST(WorldFrameTest, EnuKnownPose) {
  const Pose2d w = ToWorld(ApiFrame::kEnu, Pose2d{2.0, 3.0, M_PI / 2});
  EXPECT_EQ(w.x, 2.0);
  EXPECT_EQ(w.y, -3.0);
  EXPECT_DOUBLE_EQ(w.heading, -M_PI / 2);
  // Facing image -x (west) stays facing west: pi in both frames, never -pi.
  EXPECT_DOUBLE_EQ(ToWorld(ApiFrame::kEnu, Pose2d{0, 0, M_PI}).heading, M_PI);
  // A point ahead of the pose is ahead of it in both frames.
  const Pose2d core{2.0, 3.0, 0.4};
  const Eigen::Vector2d ahead =
      core.translation() + core.rotation() * Eigen::Vector2d(1.0, 0.0);
  const Pose2d enu = ToWorld(ApiFrame::kEnu, core);
  const Eigen::Vector2d ahead_enu =
      enu.translation() + enu.rotation() * Eigen::Vector2d(1.0, 0.0);
  EXPECT_TRUE(ToWorld(ApiFrame::kEnu, ahead).isApprox(ahead_enu, 1e-12));
}

// A zero stays +0: JSON and the exports never show "-0".
TEST(WorldFrameTest, ZeroStaysPositive) {
  const Pose2d w = ToWorld(ApiFrame::kEnu, Pose2d{0.0, 0.0, 0.0});
  EXPECT_FALSE(std::signbit(w.y));
  EXPECT_FALSE(std::signbit(w.heading));
  EXPECT_FALSE(
      std::signbit(ToWorld(ApiFrame::kEnu, Eigen::Vector2d(1.0, 0.0)).y()));
  EXPECT_FALSE(std::signbit(HeadingFromWorld(ApiFrame::kEnu, 0.0)));
}

TEST(WorldFrameTest, RoundTripsBothWays) {
  for (ApiFrame frame : {ApiFrame::kImage, ApiFrame::kEnu}) {
    for (double h : {-3.0, -M_PI / 3, 0.0, 0.1, 2.5, M_PI}) {
      const Pose2d p{-4.5, 7.25, h};
      const Pose2d there = FromWorld(frame, ToWorld(frame, p));
      EXPECT_DOUBLE_EQ(there.x, p.x);
      EXPECT_DOUBLE_EQ(there.y, p.y);
      EXPECT_NEAR(std::remainder(there.heading - p.heading, 2 * M_PI), 0,
                  1e-15);
      const Pose2d back = ToWorld(frame, FromWorld(frame, p));
      EXPECT_DOUBLE_EQ(back.y, p.y);
      EXPECT_DOUBLE_EQ(HeadingToWorld(frame, HeadingFromWorld(frame, h)), h);
    }
    const Eigen::Vector2d q(3.0, -1.0);
    EXPECT_EQ(FromWorld(frame, ToWorld(frame, q)), q);
  }
  EXPECT_EQ(FromWorld(ApiFrame::kEnu, Eigen::Vector2d(3.0, -1.0)),
            Eigen::Vector2d(3.0, 1.0));
}

TEST(WorldFrameTest, ProtoEnum) {
  EXPECT_EQ(*ApiFrameFromProto(v1::WORLD_FRAME_UNSPECIFIED), ApiFrame::kImage);
  EXPECT_EQ(*ApiFrameFromProto(v1::WORLD_FRAME_IMAGE), ApiFrame::kImage);
  EXPECT_EQ(*ApiFrameFromProto(v1::WORLD_FRAME_ENU), ApiFrame::kEnu);
  absl::StatusOr<ApiFrame> bad =
      ApiFrameFromProto(static_cast<v1::WorldFrame>(7));
  ASSERT_TRUE(absl::IsInvalidArgument(bad.status()));
  EXPECT_NE(bad.status().message().find("options.world_frame"),
            std::string::npos);
  EXPECT_EQ(ApiFrameToProto(ApiFrame::kImage), v1::WORLD_FRAME_IMAGE);
  EXPECT_EQ(ApiFrameToProto(ApiFrame::kEnu), v1::WORLD_FRAME_ENU);
}

// The conversions of proto_conversion.h go through the frame both ways.
TEST(WorldFrameTest, ProtoConversionsUseTheMapsFrame) {
  v1::MapOptions o;
  o.set_world_frame(v1::WORLD_FRAME_ENU);
  absl::StatusOr<engine::MapOptions> m = MapOptionsFromProto(o, {});
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->api_frame, ApiFrame::kEnu);
  v1::MapOptions back;
  MapOptionsToProto(*m, &back);
  EXPECT_EQ(back.world_frame(), v1::WORLD_FRAME_ENU);
  EXPECT_EQ(back.place_distance_m(), m->place_distance_m);

  // A pose prior in ENU reaches the engine in its own frame.
  v1::Frame f;
  f.set_vehicle_id("auv");
  f.mutable_pose_prior()->set_x(1.0);
  f.mutable_pose_prior()->set_y(2.0);
  f.mutable_pose_prior()->set_heading(0.5);
  v1::Observation* obs = f.add_observations();
  obs->set_sensor_id("sonar");
  obs->mutable_descriptors()->set_encoding(
      v1::PackedDescriptors::ENCODING_UINT8);
  obs->mutable_descriptors()->set_dimension(1);
  obs->mutable_descriptors()->set_data(std::string(1, '\x01'));
  auto in = FrameFromProto("m", f, ApiFrame::kEnu, RequestLimits());
  ASSERT_TRUE(in.ok()) << in.status();
  ASSERT_TRUE(in->pose_prior.has_value());
  EXPECT_EQ(in->pose_prior->x, 1.0);
  EXPECT_EQ(in->pose_prior->y, -2.0);
  EXPECT_DOUBLE_EQ(in->pose_prior->heading, -0.5);

  // A goal position in, the path's positions out.
  v1::PlanPathRequest r;
  r.set_map_id("m");
  r.mutable_from()->set_place_id(1);
  r.mutable_to()->mutable_position()->set_x(4.0);
  r.mutable_to()->mutable_position()->set_y(5.0);
  auto plan = PlanFromProto(r, ApiFrame::kEnu, RequestLimits());
  ASSERT_TRUE(plan.ok()) << plan.status();
  EXPECT_EQ(plan->to.position, Eigen::Vector2d(4.0, -5.0));
  planning::PathResult path;
  path.positions = {Eigen::Vector2d(4.0, -5.0)};
  v1::PlanPathResponse out;
  PathToProto(path, ApiFrame::kEnu, &out);
  ASSERT_EQ(out.positions_size(), 1);
  EXPECT_EQ(out.positions(0).y(), 5.0);

  // A heading prior, and the answer.
  v1::LocalizeRequest l;
  l.set_map_id("m");
  *l.add_observations() = *obs;
  l.set_heading_prior(0.3);
  auto lr = LocalizeFromProto(l, ApiFrame::kEnu, RequestLimits());
  ASSERT_TRUE(lr.ok()) << lr.status();
  ASSERT_TRUE(lr->heading_prior.has_value());
  EXPECT_DOUBLE_EQ(*lr->heading_prior, -0.3);
  engine::LocalizeResult result;
  result.pose = Pose2d{1.0, -2.0, -0.5};
  v1::LocalizeResponse lo;
  LocalizeResultToProto(result, ApiFrame::kEnu, &lo);
  EXPECT_EQ(lo.pose().y(), 2.0);
  EXPECT_DOUBLE_EQ(lo.pose().heading(), 0.5);

  // A description reports the frame and gives its vehicles in it.
  engine::MapInfo info;
  info.id = MapId("m");
  info.options = *m;
  engine::VehicleInfo v;
  v.id = VehicleId("auv");
  v.pose = Pose2d{1.0, -2.0, -0.5};
  info.vehicles.push_back(v);
  v1::MapDescription d;
  MapInfoToProto(info, &d);
  EXPECT_EQ(d.options().world_frame(), v1::WORLD_FRAME_ENU);
  ASSERT_EQ(d.vehicles_size(), 1);
  EXPECT_EQ(d.vehicles(0).pose().y(), 2.0);
  EXPECT_DOUBLE_EQ(d.vehicles(0).pose().heading(), 0.5);
}

}  // namespace
}  // namespace topomap::server
