#include "server/proto_conversion.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>

#include "absl/strings/str_cat.h"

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
  EXPECT_FALSE(
      FrameFromProto("m", f, engine::ApiFrame::kImage, RequestLimits()).ok());
  f.set_vehicle_id("auv");
  auto in = FrameFromProto("m", f, engine::ApiFrame::kImage, RequestLimits());
  ASSERT_TRUE(in.ok()) << in.status();
  EXPECT_EQ(in->vehicle.value(), "auv");
  EXPECT_FALSE(in->pose_prior.has_value());
  f.clear_observations();
  EXPECT_FALSE(
      FrameFromProto("m", f, engine::ApiFrame::kImage, RequestLimits()).ok());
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

v1::SensorSpec CameraSpec() {
  v1::SensorSpec s;
  s.set_sensor_id("cam");
  s.set_kind(v1::SENSOR_KIND_CAMERA);
  s.mutable_camera()->set_width(320);
  s.mutable_camera()->set_height(240);
  s.mutable_camera()->set_fx(320);
  s.mutable_camera()->set_fy(320);
  s.mutable_camera()->set_metres_per_pixel(0.005);
  return s;
}

TEST(ProtoConversionTest, ContrastEqualisationIsACameraOption) {
  v1::SensorSpec s = CameraSpec();
  auto plain = SensorFromProto(s);
  ASSERT_TRUE(plain.ok()) << plain.status();
  EXPECT_EQ(plain->preprocess.contrast, features::ContrastMode::kAuto);
  s.set_contrast(v1::CONTRAST_MODE_OFF);
  auto off = SensorFromProto(s);
  ASSERT_TRUE(off.ok()) << off.status();
  EXPECT_EQ(off->preprocess.contrast, features::ContrastMode::kOff);
  // The old flag still forces CLAHE on, and cannot be combined with OFF.
  EXPECT_FALSE(SensorFromProto([&] {
                 v1::SensorSpec t = s;
                 t.set_equalize_contrast(true);
                 return t;
               }())
                   .ok());
  s.set_contrast(v1::CONTRAST_MODE_AUTO);
  s.set_equalize_contrast(true);
  auto clahe = SensorFromProto(s);
  ASSERT_TRUE(clahe.ok()) << clahe.status();
  EXPECT_EQ(clahe->preprocess.contrast, features::ContrastMode::kOn);
  v1::SensorSpec back;
  SensorToProto(*clahe, &back);
  EXPECT_TRUE(back.equalize_contrast());
  EXPECT_EQ(back.contrast(), v1::CONTRAST_MODE_ON);
  s.set_kind(v1::SENSOR_KIND_DESCRIPTORS);
  s.set_descriptor_dimension(16);
  EXPECT_FALSE(SensorFromProto(s).ok());
  s.set_equalize_contrast(false);
  s.set_contrast(v1::CONTRAST_MODE_ON);
  EXPECT_FALSE(SensorFromProto(s).ok());
}

TEST(ProtoConversionTest, GcsSpecOverridesTheCameraDefaults) {
  v1::SensorSpec s = CameraSpec();
  s.mutable_gcs()->set_max_nodes(300);
  s.mutable_gcs()->set_lambda(250);
  s.mutable_gcs()->set_eps_n(0.001);
  auto c = SensorFromProto(s);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->gcs.max_nodes, 300);
  EXPECT_EQ(c->gcs.lambda, 250);
  EXPECT_EQ(c->gcs.eps_n, 0.001);
  // Unset fields keep the camera's own defaults, not GcsOptions'.
  const gcs::GcsOptions d =
      engine::SensorConfig::Camera(SensorId("cam"), c->camera).gcs;
  ASSERT_NE(d.insertion_distance, gcs::GcsOptions().insertion_distance);
  EXPECT_EQ(c->gcs.insertion_distance, d.insertion_distance);
  EXPECT_EQ(c->gcs.eps_b, d.eps_b);
  EXPECT_EQ(c->gcs.alpha, d.alpha);
  EXPECT_EQ(c->gcs.beta, d.beta);
  EXPECT_EQ(c->gcs.deletion_interval, d.deletion_interval);
  EXPECT_EQ(c->gcs.dimension, 128);
}

TEST(ProtoConversionTest, GcsSpecOverridesTheDescriptorDefaults) {
  v1::SensorSpec s;
  s.set_sensor_id("sonar");
  s.set_kind(v1::SENSOR_KIND_DESCRIPTORS);
  s.set_descriptor_dimension(16);
  // An explicit 0 is a value, not "unset": it turns eq. 5 insertion off.
  s.mutable_gcs()->set_lambda(0);
  s.mutable_gcs()->set_insertion_distance(40.0);
  s.mutable_gcs()->set_deletion_interval(500);
  s.mutable_gcs()->set_alpha(0.25);
  s.mutable_gcs()->set_beta(0.01);
  s.mutable_gcs()->set_eps_b(0.1);
  auto c = SensorFromProto(s);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->gcs.lambda, 0);
  EXPECT_EQ(c->gcs.insertion_distance, 40.0);
  EXPECT_EQ(c->gcs.deletion_interval, 500);
  EXPECT_EQ(c->gcs.alpha, 0.25);
  EXPECT_EQ(c->gcs.beta, 0.01);
  EXPECT_EQ(c->gcs.eps_b, 0.1);
  const gcs::GcsOptions d =
      engine::SensorConfig::Descriptors(SensorId("sonar"), 16, 1.0).gcs;
  EXPECT_EQ(c->gcs.eps_n, d.eps_n);
  EXPECT_EQ(c->gcs.max_nodes, d.max_nodes);
  EXPECT_EQ(c->gcs.dimension, 16);
  // Without a GcsSpec at all, every default holds.
  s.clear_gcs();
  c = SensorFromProto(s);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->gcs.lambda, d.lambda);
  EXPECT_EQ(c->gcs.insertion_distance, d.insertion_distance);
}

TEST(ProtoConversionTest, SensorToProtoReportsTheGcsInForce) {
  v1::SensorSpec s = CameraSpec();
  s.mutable_gcs()->set_max_nodes(300);
  auto c = SensorFromProto(s);
  ASSERT_TRUE(c.ok()) << c.status();
  v1::SensorSpec back;
  SensorToProto(*c, &back);
  ASSERT_TRUE(back.has_gcs());
  const v1::GcsSpec& g = back.gcs();
  EXPECT_TRUE(g.has_eps_b() && g.has_eps_n() && g.has_lambda() &&
              g.has_insertion_distance() && g.has_alpha() && g.has_beta() &&
              g.has_deletion_interval() && g.has_max_nodes());
  EXPECT_EQ(g.max_nodes(), 300);
  EXPECT_EQ(g.insertion_distance(), c->gcs.insertion_distance);
  EXPECT_EQ(g.lambda(), c->gcs.lambda);
  EXPECT_EQ(g.eps_b(), c->gcs.eps_b);
  // What DescribeMap shows creates the same sensor again.
  auto again = SensorFromProto(back);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(again->gcs.max_nodes, c->gcs.max_nodes);
  EXPECT_EQ(again->gcs.eps_n, c->gcs.eps_n);
  EXPECT_EQ(again->gcs.beta, c->gcs.beta);
  EXPECT_EQ(again->gcs.deletion_interval, c->gcs.deletion_interval);
}

TEST(ProtoConversionTest, RejectsEachBadGcsValueNamingIt) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  struct Case {
    const char* field;
    void (*set)(v1::GcsSpec*);
  };
  const Case cases[] = {
      {"eps_b", [](v1::GcsSpec* g) { g->set_eps_b(0.0); }},
      {"eps_b", [](v1::GcsSpec* g) { g->set_eps_b(1.5); }},
      {"eps_n", [](v1::GcsSpec* g) { g->set_eps_n(-0.1); }},
      {"lambda", [](v1::GcsSpec* g) { g->set_lambda(-1); }},
      {"insertion_distance",
       [](v1::GcsSpec* g) { g->set_insertion_distance(-1.0); }},
      {"alpha", [](v1::GcsSpec* g) { g->set_alpha(1.5); }},
      {"beta", [](v1::GcsSpec* g) { g->set_beta(1.0); }},
      {"deletion_interval",
       [](v1::GcsSpec* g) { g->set_deletion_interval(-5); }},
      {"max_nodes", [](v1::GcsSpec* g) { g->set_max_nodes(2); }},
      {"max_nodes", [](v1::GcsSpec* g) { g->set_max_nodes(-1); }},
  };
  for (const Case& c : cases) {
    v1::SensorSpec s = CameraSpec();
    c.set(s.mutable_gcs());
    SCOPED_TRACE(s.gcs().ShortDebugString());
    auto r = SensorFromProto(s);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(r.status().message().find(absl::StrCat("gcs.", c.field, " = ")),
              std::string::npos)
        << r.status();
    EXPECT_NE(r.status().message().find("sensor 'cam'"), std::string::npos)
        << r.status();
  }
  // Non-finite values fail every range check.
  for (double bad : {nan, inf}) {
    for (int field = 0; field < 5; ++field) {
      v1::SensorSpec s = CameraSpec();
      v1::GcsSpec* g = s.mutable_gcs();
      const char* name[] = {"eps_b", "eps_n", "insertion_distance", "alpha",
                            "beta"};
      switch (field) {
        case 0:
          g->set_eps_b(bad);
          break;
        case 1:
          g->set_eps_n(bad);
          break;
        case 2:
          g->set_insertion_distance(bad);
          break;
        case 3:
          g->set_alpha(bad);
          break;
        default:
          g->set_beta(bad);
      }
      SCOPED_TRACE(g->ShortDebugString());
      auto r = SensorFromProto(s);
      ASSERT_FALSE(r.ok());
      EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
      EXPECT_NE(r.status().message().find(absl::StrCat("gcs.", name[field])),
                std::string::npos)
          << r.status();
    }
  }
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
  EXPECT_EQ(m->localize_max_map_sigma_m, 0.25);  // the default
  o.set_localize_max_map_sigma_m(std::numeric_limits<double>::infinity());
  m = MapOptionsFromProto(o, limits);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_TRUE(std::isinf(m->localize_max_map_sigma_m));
  EXPECT_TRUE(m->loop_closure.enabled);  // the default
  o.set_loop_closure(false);
  m = MapOptionsFromProto(o, limits);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_FALSE(m->loop_closure.enabled);
}

TEST(ProtoConversionTest, PlanEndpoints) {
  v1::PlanPathRequest r;
  r.set_map_id("m");
  r.mutable_from()->set_place_id(3);
  r.mutable_to()->mutable_position()->set_x(1.5);
  r.set_algorithm(v1::PLAN_ALGORITHM_DIJKSTRA);
  auto p = PlanFromProto(r, engine::ApiFrame::kImage, RequestLimits());
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_EQ(p->from.kind, engine::PathEndpoint::Kind::kPlace);
  EXPECT_EQ(p->from.place.value(), 3);
  EXPECT_EQ(p->to.kind, engine::PathEndpoint::Kind::kPosition);
  EXPECT_EQ(p->to.position.x(), 1.5);
  EXPECT_EQ(p->options.algorithm, planning::Algorithm::kDijkstra);
  r.clear_to();
  EXPECT_FALSE(
      PlanFromProto(r, engine::ApiFrame::kImage, RequestLimits()).ok());
}

// A console following a vehicle on WatchMap sees where it starts a new run.
TEST(ProtoConversionTest, ChangeCarriesTheRunAndSequenceOfItsFrame) {
  engine::IngestResult r;
  r.run = 2;
  r.sequence = 0;
  r.placed = true;
  r.corrected_pose = Pose2d{1.5, -2.0, 0.25};
  const v1::MapChange c =
      ChangeToProto(MapId("reef"), engine::ApiFrame::kImage, VehicleId("auv"),
                    r, engine::FrameChanges());
  EXPECT_EQ(c.map_id(), "reef");
  EXPECT_EQ(c.vehicle_id(), "auv");
  EXPECT_EQ(c.run(), 2);
  EXPECT_EQ(c.sequence(), 0);
  EXPECT_TRUE(c.placed());
  EXPECT_EQ(c.vehicle_pose().x(), 1.5);
  EXPECT_EQ(c.vehicle_pose().heading(), 0.25);
}

}  // namespace
}  // namespace topomap::server
