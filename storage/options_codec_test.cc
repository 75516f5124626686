#include "storage/options_codec.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "absl/strings/str_split.h"

namespace topomap::storage {
namespace {

std::vector<std::string> Lines(const std::string& text) {
  return absl::StrSplit(text, '\n', absl::SkipEmpty());
}

// Every field set to a value that differs from its default and that needs
// all 17 digits (or 9 for floats) to survive.
engine::MapOptions OddMapOptions() {
  engine::MapOptions o;
  o.image_gate = {33, 34, 4001, 4002, (int64_t{1} << 40) + 3};
  o.odometry.matcher.ratio = 0.7123456f;
  o.odometry.matcher.cross_check = true;
  o.odometry.motion.method = features::HomographyMethod::kUsacMagsac;
  o.odometry.motion.reprojection_threshold_px = 2.0 / 3.0;
  o.odometry.motion.min_inliers = 13;
  o.odometry.motion.max_iterations = 2001;
  o.odometry.motion.confidence = 0.9951234567890123;
  o.odometry.motion.max_scale_change = 0.1 + 0.2;
  o.odometry.motion.max_perspective = 1.2345678901234567e-7;
  o.odometry.motion.model = features::MotionModel::kHomography;
  o.odometry.altitude_reversion = 0.0123;
  o.place_graph.grid_cell_size_m = M_PI;
  o.place_distance_m = 0.26;
  o.place_angle_rad = 0.51;
  o.min_localization_confidence = 0.3;
  o.localize_max_map_sigma_m = std::numeric_limits<double>::infinity();
  o.odometry_sigma_m = 5e-324;  // the smallest denormal
  o.odometry_sigma_fraction = 0.021;
  o.odometry_sigma_rad = 0.0021;
  o.lost_step_sigma_m = 0.11;
  o.lost_step_sigma_rad = 0.12;
  o.localization_sigma_floor_m = 0.0023;
  o.localization_sigma_floor_rad = 0.0024;
  o.pose_prior_sigma_m = std::numeric_limits<double>::max();
  o.max_correction_m = 1.0 / 7.0;
  o.correction_gate_footprints = 0.11;
  o.strong_fix_support = 21;
  o.strong_fix_confidence = 0.31;
  o.max_coast_frames = 9;
  o.lost_sigma_footprints = 0.51;
  o.max_rejected_fixes = 4;
  o.untrusted_position_sigma_m = 0.021;
  o.trail_footprints = 2.5;
  o.revisit_radius_m = 0.27;
  o.revisit_skip_recent = 9;
  o.max_descriptors_per_frame = 4097;
  o.loop_closure.enabled = false;
  o.loop_closure.trigger_chi2 = 26.5;
  o.loop_closure.min_new_place_fraction = 0.125;
  o.api_frame = engine::ApiFrame::kEnu;
  return o;
}

engine::SensorConfig OddSensorConfig() {
  engine::SensorConfig c;
  c.kind = engine::SensorKind::kDescriptors;
  c.descriptor_dimension = 64;
  c.trust = 0.3333333333333333;
  c.camera = {
      321, 241,   300.1, 300.2, 160.3, 120.4, {-0.1, 0.02, 1e-5, -2e-5, 0.003},
      2.5, 0.0031};
  c.preprocess = {true, features::ContrastMode::kOff, 2.5, 9};
  c.sift = {501, 4, 0.041, 10.5, 1.61, 101, 0.0041, 3};
  c.gcs.dimension = 64;
  c.gcs.eps_b = 0.061;
  c.gcs.eps_n = 0.0021;
  c.gcs.neighbourhood = gcs::Neighbourhood::kGaussian;
  c.gcs.gaussian_sigma_hops = 1.1;
  c.gcs.gaussian_radius_hops = 3;
  c.gcs.lambda = 101;
  c.gcs.partner = gcs::InsertionPartner::kFarthest;
  c.gcs.insertion_distance = 123.456;
  c.gcs.alpha = 0.51;
  c.gcs.beta = 0.00051;
  c.gcs.deletion_interval = 77;
  c.gcs.max_nodes = 5000;
  c.gcs.position_update = gcs::PositionUpdate::kAdaptive;
  c.gcs.position_rate = 0.11;
  c.gcs.precision = gcs::PrototypePrecision::kUint8;
  c.gcs.rounding = gcs::PrototypeRounding::kDithered;
  c.localizer.max_descriptor_distance = 261.5;
  c.localizer.ratio = 0.86;
  c.localizer.min_matches = 9;
  c.localizer.min_inliers = 7;
  c.localizer.inlier_radius_m = 0.051;
  c.localizer.ransac_iterations = 257;
  c.localizer.seed = 0xfeedbeefu;  // above INT32_MAX
  c.localizer.max_heading_deviation = 0.36;
  c.localizer.max_scale_mismatch = 0.16;
  return c;
}

TEST(OptionsCodecTest, MapOptionsRoundTripEveryField) {
  const engine::MapOptions odd = OddMapOptions();
  const std::string text = EncodeMapOptions(odd);
  const std::vector<std::string> lines = Lines(text);
  const std::vector<std::string> defaults = Lines(EncodeMapOptions({}));
  // 5 gate + 2 matcher + 8 motion + 1 altitude + 1 place graph + 16 map
  // fields + 8 tracking fields + 3 loop closure + the API's frame.
  ASSERT_EQ(lines.size(), 45u);
  ASSERT_EQ(defaults.size(), lines.size());
  for (size_t i = 0; i < lines.size(); ++i) {
    EXPECT_NE(lines[i], defaults[i])
        << "field not set by the test: " << lines[i];
  }
  absl::StatusOr<engine::MapOptions> back = DecodeMapOptions(text);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(EncodeMapOptions(*back), text);
  // Spot checks on the struct itself, bit for bit.
  EXPECT_EQ(back->image_gate.max_bytes, odd.image_gate.max_bytes);
  EXPECT_EQ(back->odometry.matcher.ratio, odd.odometry.matcher.ratio);
  EXPECT_TRUE(back->odometry.matcher.cross_check);
  EXPECT_EQ(back->odometry.motion.method, odd.odometry.motion.method);
  EXPECT_EQ(back->odometry.motion.max_scale_change, 0.1 + 0.2);
  EXPECT_EQ(back->api_frame, engine::ApiFrame::kEnu);
  EXPECT_EQ(back->odometry_sigma_m, 5e-324);
  EXPECT_EQ(back->pose_prior_sigma_m, std::numeric_limits<double>::max());
  EXPECT_TRUE(std::isinf(back->localize_max_map_sigma_m));
  EXPECT_EQ(back->place_graph.grid_cell_size_m, M_PI);
  EXPECT_EQ(back->max_descriptors_per_frame, 4097);
  EXPECT_FALSE(back->loop_closure.enabled);
  EXPECT_EQ(back->loop_closure.trigger_chi2, 26.5);
  EXPECT_EQ(back->loop_closure.min_new_place_fraction, 0.125);
}

TEST(OptionsCodecTest, SensorConfigRoundTripEveryField) {
  const engine::SensorConfig odd = OddSensorConfig();
  const std::string text = EncodeSensorConfig(odd);
  const std::vector<std::string> lines = Lines(text);
  const std::vector<std::string> defaults = Lines(EncodeSensorConfig({}));
  // 3 + 13 camera + 4 preprocess + 8 sift + 17 gcs + 9 localizer.
  ASSERT_EQ(lines.size(), 54u);
  ASSERT_EQ(defaults.size(), lines.size());
  for (size_t i = 0; i < lines.size(); ++i) {
    EXPECT_NE(lines[i], defaults[i])
        << "field not set by the test: " << lines[i];
  }
  absl::StatusOr<engine::SensorConfig> back = DecodeSensorConfig(text);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(EncodeSensorConfig(*back), text);
  EXPECT_EQ(back->kind, engine::SensorKind::kDescriptors);
  EXPECT_EQ(back->trust, 0.3333333333333333);
  EXPECT_EQ(back->camera.distortion, odd.camera.distortion);
  EXPECT_EQ(back->gcs.position_update, gcs::PositionUpdate::kAdaptive);
  EXPECT_EQ(back->gcs.precision, gcs::PrototypePrecision::kUint8);
  EXPECT_EQ(back->gcs.rounding, gcs::PrototypeRounding::kDithered);
  EXPECT_EQ(back->localizer.seed, 0xfeedbeefu);
  EXPECT_TRUE(back->id.value().empty());  // the id is the sensors.id column
}

TEST(OptionsCodecTest, UnknownKeysIgnoredMissingKeysDefaulted) {
  absl::StatusOr<engine::MapOptions> o = DecodeMapOptions(
      "from_a_newer_build=42\nplace_distance_m=0.75\n\nrevisit_skip_recent="
      "3\n");
  ASSERT_TRUE(o.ok()) << o.status();
  EXPECT_EQ(o->place_distance_m, 0.75);
  EXPECT_EQ(o->revisit_skip_recent, 3);
  const engine::MapOptions defaults;
  EXPECT_EQ(o->place_angle_rad, defaults.place_angle_rad);
  EXPECT_EQ(o->odometry.motion.min_inliers,
            defaults.odometry.motion.min_inliers);
  // A map stored before the API had a frame option speaks the image frame.
  EXPECT_EQ(o->api_frame, engine::ApiFrame::kImage);
}

TEST(OptionsCodecTest, MalformedInputIsInvalidArgument) {
  EXPECT_TRUE(
      absl::IsInvalidArgument(DecodeMapOptions("no equals sign").status()));
  EXPECT_TRUE(absl::IsInvalidArgument(
      DecodeMapOptions("place_distance_m=abc").status()));
  EXPECT_TRUE(absl::IsInvalidArgument(
      DecodeMapOptions("revisit_skip_recent=99999999999").status()));
  EXPECT_TRUE(absl::IsInvalidArgument(
      DecodeSensorConfig("preprocess.undistort=2").status()));
}

}  // namespace
}  // namespace topomap::storage
