#include "core/features/visual_odometry.h"

#include <cmath>
#include <iostream>
#include <optional>

#include "core/features/sift_extractor.h"
#include "core/testing/murky_water.h"
#include "core/testing/synthetic_seabed.h"
#include "core/testing/trajectories.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace topomap::features {
namespace {

constexpr double kDeg = M_PI / 180.0;

class VisualOdometryTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    cv::setNumThreads(1);
    testing::SeabedOptions o;
    o.width_px = 2048;
    o.height_px = 2048;
    o.metres_per_pixel = 0.005;  // 10.24 m square
    o.seed = 11;
    o.data_dir = TOPOMAP_OPENCV_DATA_DIR;
    auto seabed = testing::SyntheticSeabed::Create(o);
    ASSERT_TRUE(seabed.ok()) << seabed.status();
    seabed_ = new testing::SyntheticSeabed(*std::move(seabed));
  }
  static void TearDownTestSuite() {
    delete seabed_;
    seabed_ = nullptr;
  }

  static FrameFeatures Features(const cv::Mat& frame) {
    static const SiftExtractor sift = *SiftExtractor::Create({});
    return *sift.Extract(frame);
  }

  static testing::SyntheticSeabed* seabed_;
  // 320 x 240 frames at 5 mm per pixel: a 1.6 x 1.2 m footprint.
  const CameraModel camera_ = CameraModel::FromMetresPerPixel(320, 240, 0.005);
};
testing::SyntheticSeabed* VisualOdometryTest::seabed_ = nullptr;

TEST_F(VisualOdometryTest, FirstFrameSetsTheStartPose) {
  const Pose2d start{5.0, 4.0, 0.3};
  VisualOdometry vo(camera_, {}, start);
  auto step = vo.AddFrame(Features(seabed_->Render(start, camera_)));
  ASSERT_TRUE(step.ok()) << step.status();
  EXPECT_TRUE(step->first_frame);
  EXPECT_EQ(step->pose.x, 5.0);
  EXPECT_EQ(step->pose.heading, 0.3);
  EXPECT_EQ(step->motion.delta.x, 0.0);
  EXPECT_EQ(vo.frames(), 1);
}

TEST_F(VisualOdometryTest, FailedStepKeepsPoseAndTheChainContinues) {
  const Pose2d a{5.0, 5.0, 0.0}, b{5.05, 5.0, 0.02};
  VisualOdometry vo(camera_, {}, a);
  ASSERT_TRUE(vo.AddFrame(Features(seabed_->Render(a, camera_))).ok());
  // A frame of a featureless floor: nothing to match.
  FrameFeatures empty = Features(cv::Mat(240, 320, CV_8UC1, cv::Scalar(90)));
  auto lost = vo.AddFrame(empty);
  EXPECT_EQ(lost.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(vo.failures(), 1);
  EXPECT_EQ(vo.pose().x, a.x);
  // The empty frame is now the reference, so the next real frame fails
  // too; the one after it is matched against real texture again.
  EXPECT_FALSE(vo.AddFrame(Features(seabed_->Render(a, camera_))).ok());
  auto ok = vo.AddFrame(Features(seabed_->Render(b, camera_)));
  ASSERT_TRUE(ok.ok()) << ok.status();
  EXPECT_NEAR(ok->pose.x, 5.05, 0.002);
  EXPECT_NEAR(ok->pose.heading, 0.02, 0.2 * kDeg);
  EXPECT_EQ(vo.failures(), 2);
  EXPECT_THAT(vo.inlier_history(),
              ::testing::ElementsAre(0, 0, 0, ok->inliers));
  // A frame of the wrong size is refused and is not used as reference.
  FrameFeatures wrong = empty;
  wrong.image_width = 640;
  EXPECT_EQ(vo.AddFrame(wrong).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(vo.frames(), 4);
}

TEST_F(VisualOdometryTest, ResetPoseMovesTheChain) {
  const Pose2d a{5.0, 5.0, 0.0}, b{5.04, 5.01, 0.0};
  VisualOdometry vo(camera_, {}, a);
  ASSERT_TRUE(vo.AddFrame(Features(seabed_->Render(a, camera_))).ok());
  vo.ResetPose({1.0, 1.0, M_PI / 2});
  auto step = vo.AddFrame(Features(seabed_->Render(b, camera_)));
  ASSERT_TRUE(step.ok()) << step.status();
  // Body-frame motion (+0.04, +0.01) applied at heading 90 deg.
  EXPECT_NEAR(step->pose.x, 1.0 - 0.01, 0.002);
  EXPECT_NEAR(step->pose.y, 1.0 + 0.04, 0.002);
}

// A 300-frame loop of radius 3 m (18.8 m, 6.3 cm and 1.2 deg per frame, the
// frames overlap by ~95%) over the synthetic seabed, default options
// (USAC_FAST, 500 SIFT keypoints). Measured final position error / heading
// error / max position error along the loop / min inliers per step:
//   seed 11 (this test): 0.0029 m (0.016%) / 0.18 deg / 0.0091 m / 238
//   (since the similarity model and the tracked ground scale: 0.0216 m /
//   0.94 deg / 0.041 m with the scale chained frame to frame, 0.0114 m /
//   0.94 deg / 0.036 m measured against keyframes)
//   seed 12:             0.0096 m (0.051%) / 0.18 deg / 0.0096 m / 272
//   seed 13:             0.0379 m (0.20%)  / 0.41 deg / 0.0380 m / 240
// with no failed step. The bounds cover the spread over seeds with a ~2.5x
// margin, so the test checks the odometry rather than one lucky scene:
// final error < 0.5% of the distance, heading < 1 deg, max error < 0.1 m.
TEST_F(VisualOdometryTest, LoopDriftStaysBounded) {
  const auto truth =
      testing::LoopTrajectory(seabed_->size_m() / 2.0, 3.0, 300, 1);
  VisualOdometry vo(camera_, {}, truth[0]);
  double max_error = 0.0;
  int min_inliers = 1 << 30;
  for (size_t i = 0; i < truth.size(); ++i) {
    ASSERT_TRUE(seabed_->Contains(truth[i], camera_));
    auto step = vo.AddFrame(Features(seabed_->Render(truth[i], camera_)));
    ASSERT_TRUE(step.ok()) << "frame " << i << ": " << step.status();
    max_error = std::max(max_error, Distance(step->pose, truth[i]));
    if (i > 0) min_inliers = std::min(min_inliers, step->inliers);
  }
  const double length = testing::PathLength(truth);
  const double final_error = Distance(vo.pose(), truth.back());
  const double heading_error =
      std::abs(WrapAngle(vo.pose().heading - truth.back().heading)) / kDeg;
  std::cout << "loop " << length << " m: final error " << final_error << " m ("
            << 100 * final_error / length << "%), heading " << heading_error
            << " deg, max error " << max_error << " m, min inliers "
            << min_inliers << "\n";
  EXPECT_EQ(vo.failures(), 0);
  EXPECT_LT(final_error / length, 0.005);
  EXPECT_LT(heading_error, 1.0);
  EXPECT_LT(max_error, 0.1);
  EXPECT_GE(min_inliers, 100);
}

// A 120-frame loop (steps of 10% of the footprint) flown through a swell:
// the altitude, and with it the ground scale, rises and falls by 3% over
// the loop, with no altimeter. The tracked altitude ratio is measured
// against keyframes. Measured here (seed 11): a mean error of the tracked
// ratio of 0.15% and a largest of 0.68%, 16 keyframes in 120 frames; with
// the scale chained frame to frame (every frame a keyframe) the same run
// gave 0.53% and 1.13%.
TEST_F(VisualOdometryTest, GroundScaleFollowsASwellAgainstKeyframes) {
  constexpr int kFrames = 120;
  const auto truth =
      testing::LoopTrajectory(seabed_->size_m() / 2.0, 3.0, kFrames, 1);
  VisualOdometry vo(camera_, {}, truth[0]);
  double sum_error = 0.0, max_error = 0.0;
  int keyframes = 0;
  for (int i = 0; i < kFrames; ++i) {
    const double altitude = 1.0 + 0.03 * std::sin(2.0 * M_PI * i / kFrames);
    const CameraModel at_altitude = CameraModel::FromMetresPerPixel(
        camera_.width, camera_.height, camera_.MetresPerPixel() * altitude);
    auto step = vo.AddFrame(Features(seabed_->Render(truth[i], at_altitude)));
    ASSERT_TRUE(step.ok()) << "frame " << i << ": " << step.status();
    const double error = std::abs(vo.altitude_ratio() / altitude - 1.0);
    sum_error += error;
    max_error = std::max(max_error, error);
    // A new keyframe is the reference until a later frame fits it.
    if (!vo.keyframe().has_value()) ++keyframes;
  }
  const double mean_error = sum_error / kFrames;
  std::cout << "altitude ratio: mean error " << 100 * mean_error
            << "%, largest " << 100 * max_error << "%, " << keyframes
            << " frames were the keyframe when they came\n";
  EXPECT_LT(mean_error, 0.003);
  EXPECT_LT(max_error, 0.01);
  // Keyframes are kept over several frames, not taken every frame.
  EXPECT_LT(keyframes, kFrames / 3);
}

// An odometry rebuilt from another's state (the store's checkpoint) goes
// on exactly as the original: same poses and scales, bit for bit, while a
// keyframe apart from the reference is in use.
TEST_F(VisualOdometryTest, RestoreContinuesBitForBit) {
  constexpr int kFrames = 40;
  const auto truth =
      testing::LoopTrajectory(seabed_->size_m() / 2.0, 3.0, 120, 1);
  VisualOdometry original(camera_, {}, truth[0]);
  std::optional<VisualOdometry> restored;
  bool restored_with_keyframe = false;
  for (int i = 0; i < kFrames; ++i) {
    const FrameFeatures f = Features(seabed_->Render(truth[i], camera_));
    if (!restored && i >= 10 && original.keyframe().has_value()) {
      restored.emplace(camera_, VisualOdometryOptions{}, Pose2d{});
      restored->Restore(original.pose(), original.reference(),
                        original.keyframe(), original.inlier_history(),
                        original.failures(), original.metres_per_pixel(),
                        original.keyframe_metres_per_pixel());
      restored_with_keyframe = true;
    }
    auto a = original.AddFrame(f);
    ASSERT_TRUE(a.ok()) << a.status();
    if (!restored) continue;
    auto b = restored->AddFrame(f);
    ASSERT_TRUE(b.ok()) << b.status();
    EXPECT_EQ(a->pose.x, b->pose.x) << "frame " << i;
    EXPECT_EQ(a->pose.y, b->pose.y) << "frame " << i;
    EXPECT_EQ(a->pose.heading, b->pose.heading) << "frame " << i;
    EXPECT_EQ(a->metres_per_pixel, b->metres_per_pixel) << "frame " << i;
    EXPECT_EQ(original.keyframe_metres_per_pixel(),
              restored->keyframe_metres_per_pixel());
  }
  EXPECT_TRUE(restored_with_keyframe);
  EXPECT_EQ(original.inlier_history(), restored->inlier_history());
}

// A straight run and a turn of 5 degrees a frame across sand seen through
// murky water (contrast halved, blur, noise of 3 grey levels), steps of
// 10% of the footprint: SIFT gives a few noise key points there and the
// key-point motion fails, the dense textures carry the odometry.
TEST(VisualOdometrySandTest, DenseTexturesCarryTheOdometryAcrossSand) {
  testing::SeabedOptions o;
  o.width_px = 1536;
  o.height_px = 1536;
  o.metres_per_pixel = 0.005;  // 7.68 m square, sand in the middle 6 m
  o.seed = 21;
  o.data_dir = TOPOMAP_OPENCV_DATA_DIR;
  o.regions.push_back({testing::SeabedRegion::Kind::kSand, {3.84, 3.84}, 3.6});
  auto seabed = testing::SyntheticSeabed::Create(o);
  ASSERT_TRUE(seabed.ok()) << seabed.status();
  const CameraModel camera = CameraModel::FromMetresPerPixel(320, 240, 0.005);
  const SiftExtractor sift = *SiftExtractor::Create({});
  std::vector<Pose2d> truth = {{2.2, 3.84, 0.0}};
  for (int i = 1; i < 30; ++i) {
    const double turn = i < 15 ? 0.0 : 5.0 * kDeg;
    truth.push_back(Compose(truth.back(), {0.16, 0.0, turn}));
  }
  for (bool with_texture : {true, false}) {
    VisualOdometry vo(camera, {}, truth[0]);
    int dense = 0;
    for (size_t i = 0; i < truth.size(); ++i) {
      const cv::Mat frame = testing::Murky(seabed->Render(truth[i], camera),
                                           3.0, static_cast<int>(i));
      FrameFeatures f = *sift.Extract(frame);
      if (with_texture) f.texture = MakeDenseTexture(frame);
      auto step = vo.AddFrame(std::move(f));
      if (step.ok() && step->dense) ++dense;
    }
    const double error = Distance(vo.pose(), truth.back());
    std::cout << (with_texture ? "with" : "without") << " textures: " << dense
              << " dense steps, " << vo.failures() << " failed, final error "
              << error << " m over 4.6 m\n";
    if (with_texture) {
      EXPECT_GE(dense, 10);
      EXPECT_EQ(vo.failures(), 0);
      EXPECT_LT(error, 0.05);
    } else {
      EXPECT_EQ(dense, 0);
      EXPECT_GE(vo.failures(), 10);  // the scene does starve the key points
    }
  }
}

}  // namespace
}  // namespace topomap::features
