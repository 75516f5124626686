#include "server/proto_conversion.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>

namespace topomap::server {
namespace {

v1::Observation Floats(const std::vector<float>& values, int dim) {
  v1::Observation o;
  o.set_sensor_id("sonar");
  auto* d = o.mutable_descriptors();
  d->set_encoding(v1::PackedDescriptors::ENCODING_FLOAT32);
  d->set_dimension(dim);
  d->set_data(values.data(), values.size() * sizeof(float));
  return o;
}

TEST(ProtoConversionTest, UnpacksUint8Descriptors) {
  v1::Observation o;
  o.set_sensor_id("cam");
  auto* d = o.mutable_descriptors();
  d->set_encoding(v1::PackedDescriptors::ENCODING_UINT8);
  d->set_dimension(3);
  const uint8_t bytes[] = {1, 2, 255, 0, 7, 9};
  d->set_data(bytes, sizeof(bytes));
  const float kp[] = {10.5f, 20.0f, 30.0f, 40.25f};
  d->set_keypoints(kp, sizeof(kp));
  auto obs = ObservationFromProto(o, RequestLimits());
  ASSERT_TRUE(obs.ok()) << obs.status();
  ASSERT_EQ(obs->descriptors.rows(), 2);
  EXPECT_EQ(obs->descriptors(0, 2), 255.0f);
  EXPECT_EQ(obs->descriptors(1, 1), 7.0f);
  ASSERT_EQ(obs->keypoints.rows(), 2);
  EXPECT_EQ(obs->keypoints(1, 1), 40.25f);
}

TEST(ProtoConversionTest, UnpacksFloatDescriptors) {
  auto obs = ObservationFromProto(Floats({0.5f, -1.0f, 2.0f, 3.0f}, 2),
                                  RequestLimits());
  ASSERT_TRUE(obs.ok()) << obs.status();
  EXPECT_EQ(obs->descriptors.rows(), 2);
  EXPECT_EQ(obs->descriptors(1, 0), 2.0f);
}

TEST(ProtoConversionTest, RejectsBadDescriptors) {
  const RequestLimits limits;
  // Not a multiple of the dimension.
  EXPECT_EQ(ObservationFromProto(Floats({1, 2, 3}, 2), limits).status().code(),
            absl::StatusCode::kInvalidArgument);
  // NaN and Inf.
  EXPECT_FALSE(
      ObservationFromProto(
          Floats({1, std::numeric_limits<float>::quiet_NaN()}, 2), limits)
          .ok());
  EXPECT_FALSE(
      ObservationFromProto(
          Floats({1, std::numeric_limits<float>::infinity()}, 2), limits)
          .ok());
  // Over the per-frame limit.
  RequestLimits small;
  small.max_descriptors_per_frame = 1;
  EXPECT_FALSE(ObservationFromProto(Floats({1, 2, 3, 4}, 2), small).ok());
  // Keypoints of the wrong length.
  v1::Observation o = Floats({1, 2}, 2);
  o.mutable_descriptors()->set_keypoints(std::string(4, '\0'));
  EXPECT_FALSE(ObservationFromProto(o, limits).ok());
  // Neither image nor descriptors.
  v1::Observation empty;
  empty.set_sensor_id("cam");
  EXPECT_FALSE(ObservationFromProto(empty, limits).ok());
}

TEST(ProtoConversionTest, ImagesPassTheServerGate) {
  v1::Observation o;
  o.set_sensor_id("cam");
  o.set_image("II*\0garbage-tiff-bytes-here", 27);
  auto obs = ObservationFromProto(o, RequestLimits());
  ASSERT_FALSE(obs.ok());
  EXPECT_NE(obs.status().message().find("image gate"), std::string::npos);
}

TEST(ProtoConversionTest, FrameNeedsVehicleAndObservations) {
  v1::Frame f;
  f.set_sequence(1);
  *f.add_observations() = Floats({1, 2}, 2);
  EXPECT_FALSE(FrameFromProto("m", f, RequestLimits()).ok());
  f.set_vehicle_id("auv");
  auto in = FrameFromProto("m", f, RequestLimits());
  ASSERT_TRUE(in.ok()) << in.status();
  EXPECT_EQ(in->vehicle.value(), "auv");
  EXPECT_FALSE(in->pose_prior.has_value());
  f.clear_observations();
  EXPECT_FALSE(FrameFromProto("m", f, RequestLimits()).ok());
}

TEST(ProtoConversionTest, SensorSpecRoundTrip) {
  v1::SensorSpec s;
  s.set_sensor_id("sonar");
  s.set_kind(v1::SENSOR_KIND_DESCRIPTORS);
  s.set_descriptor_dimension(16);
  s.set_trust(0.5);
  auto c = SensorFromProto(s);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->descriptor_dimension, 16);
  EXPECT_EQ(c->gcs.dimension, 16);
  v1::SensorSpec back;
  SensorToProto(*c, &back);
  EXPECT_EQ(back.sensor_id(), "sonar");
  EXPECT_EQ(back.kind(), v1::SENSOR_KIND_DESCRIPTORS);
  EXPECT_EQ(back.trust(), 0.5);
  s.set_kind(v1::SENSOR_KIND_UNSPECIFIED);
  EXPECT_FALSE(SensorFromProto(s).ok());
  s.set_kind(v1::SENSOR_KIND_CAMERA);  // a camera without a model
  EXPECT_FALSE(SensorFromProto(s).ok());
}

TEST(ProtoConversionTest, ContrastEqualisationIsACameraOption) {
  v1::SensorSpec s;
  s.set_sensor_id("cam");
  s.set_kind(v1::SENSOR_KIND_CAMERA);
  s.mutable_camera()->set_width(320);
  s.mutable_camera()->set_height(240);
  s.mutable_camera()->set_fx(320);
  s.mutable_camera()->set_fy(320);
  s.mutable_camera()->set_metres_per_pixel(0.005);
  auto plain = SensorFromProto(s);
  ASSERT_TRUE(plain.ok()) << plain.status();
  EXPECT_FALSE(plain->preprocess.equalize);
  s.set_equalize_contrast(true);
  auto clahe = SensorFromProto(s);
  ASSERT_TRUE(clahe.ok()) << clahe.status();
  EXPECT_TRUE(clahe->preprocess.equalize);
  v1::SensorSpec back;
  SensorToProto(*clahe, &back);
  EXPECT_TRUE(back.equalize_contrast());
  s.set_kind(v1::SENSOR_KIND_DESCRIPTORS);
  s.set_descriptor_dimension(16);
  EXPECT_FALSE(SensorFromProto(s).ok());
}

TEST(ProtoConversionTest, MapOptionsAreClampedToServerLimits) {
  RequestLimits limits;
  limits.image_gate.max_width = 1024;
  auto m = MapOptionsFromProto(v1::MapOptions(), limits);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->image_gate.max_width, 1024);
  v1::MapOptions o;
  o.set_max_image_width(2048);
  EXPECT_FALSE(MapOptionsFromProto(o, limits).ok());
  o.set_max_image_width(640);
  o.set_place_distance_m(0.5);
  m = MapOptionsFromProto(o, limits);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->image_gate.max_width, 640);
  EXPECT_EQ(m->place_distance_m, 0.5);
}

TEST(ProtoConversionTest, PlanEndpoints) {
  v1::PlanPathRequest r;
  r.set_map_id("m");
  r.mutable_from()->set_place_id(3);
  r.mutable_to()->mutable_position()->set_x(1.5);
  r.set_algorithm(v1::PLAN_ALGORITHM_DIJKSTRA);
  auto p = PlanFromProto(r, RequestLimits());
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_EQ(p->from.kind, engine::PathEndpoint::Kind::kPlace);
  EXPECT_EQ(p->from.place.value(), 3);
  EXPECT_EQ(p->to.kind, engine::PathEndpoint::Kind::kPosition);
  EXPECT_EQ(p->to.position.x(), 1.5);
  EXPECT_EQ(p->options.algorithm, planning::Algorithm::kDijkstra);
  r.clear_to();
  EXPECT_FALSE(PlanFromProto(r, RequestLimits()).ok());
}

}  // namespace
}  // namespace topomap::server
