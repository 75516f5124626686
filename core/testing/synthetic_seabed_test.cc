#include "core/testing/synthetic_seabed.h"

#include <opencv2/core.hpp>

#include "gtest/gtest.h"

namespace topomap::testing {
namespace {

SeabedOptions SmallOptions(uint32_t seed = 1) {
  SeabedOptions o;
  o.width_px = 1024;
  o.height_px = 768;
  o.metres_per_pixel = 0.005;
  o.seed = seed;
  o.data_dir = TOPOMAP_OPENCV_DATA_DIR;
  return o;
}

TEST(SyntheticSeabedTest, RejectsBadOptions) {
  SeabedOptions o = SmallOptions();
  o.width_px = 10;
  EXPECT_EQ(SyntheticSeabed::Create(o).status().code(),
            absl::StatusCode::kInvalidArgument);
  o = SmallOptions();
  o.data_dir.clear();
  EXPECT_EQ(SyntheticSeabed::Create(o).status().code(),
            absl::StatusCode::kInvalidArgument);
  o = SmallOptions();
  o.data_dir = "/nonexistent";
  EXPECT_EQ(SyntheticSeabed::Create(o).status().code(),
            absl::StatusCode::kNotFound);
}

TEST(SyntheticSeabedTest, DeterministicPerSeed) {
  auto a = SyntheticSeabed::Create(SmallOptions(7));
  auto b = SyntheticSeabed::Create(SmallOptions(7));
  auto c = SyntheticSeabed::Create(SmallOptions(8));
  ASSERT_TRUE(a.ok() && b.ok() && c.ok()) << a.status();
  EXPECT_EQ(cv::norm(a->mosaic(), b->mosaic(), cv::NORM_INF), 0.0);
  EXPECT_GT(
      cv::norm(a->mosaic(), c->mosaic(), cv::NORM_L1) / a->mosaic().total(),
      10.0);
}

TEST(SyntheticSeabedTest, TexturedEverywhere) {
  auto seabed = SyntheticSeabed::Create(SmallOptions());
  ASSERT_TRUE(seabed.ok()) << seabed.status();
  const cv::Mat& m = seabed->mosaic();
  ASSERT_EQ(m.cols, 1024);
  ASSERT_EQ(m.rows, 768);
  // Every 64 x 64 block must carry texture: no bare background, no flat
  // patches that would starve SIFT.
  int flat = 0;
  for (int y = 0; y + 64 <= m.rows; y += 64) {
    for (int x = 0; x + 64 <= m.cols; x += 64) {
      cv::Scalar mean, stddev;
      cv::meanStdDev(m(cv::Rect(x, y, 64, 64)), mean, stddev);
      if (stddev[0] < 8.0) ++flat;
    }
  }
  EXPECT_LE(flat, 2) << "of " << (m.cols / 64) * (m.rows / 64) << " blocks";
}

TEST(SyntheticSeabedTest, RenderAtHeadingZeroIsTheMosaicPatch) {
  auto seabed = SyntheticSeabed::Create(SmallOptions());
  ASSERT_TRUE(seabed.ok()) << seabed.status();
  const CameraModel cam = CameraModel::FromMetresPerPixel(320, 240, 0.005);
  // Image centre (160, 120) over mosaic pixel (400, 300): frame pixel p shows
  // mosaic pixel p + (240, 180).
  const Pose2d pose{400 * 0.005, 300 * 0.005, 0.0};
  const cv::Mat frame = seabed->Render(pose, cam);
  ASSERT_EQ(frame.size(), cv::Size(320, 240));
  ASSERT_EQ(frame.type(), CV_8UC1);
  const cv::Mat expected = seabed->mosaic()(cv::Rect(240, 180, 320, 240));
  EXPECT_LE(cv::norm(frame, expected, cv::NORM_INF), 1.0);
}

TEST(SyntheticSeabedTest, RenderFollowsHeadingConvention) {
  auto seabed = SyntheticSeabed::Create(SmallOptions());
  ASSERT_TRUE(seabed.ok()) << seabed.status();
  const CameraModel cam = CameraModel::FromMetresPerPixel(200, 200, 0.005);
  // Heading +90 deg: frame pixel p = c + (dx, dy) sees the world at
  // t + R(90)(dx, dy) = t + (-dy, dx). So frame(x=c+1, y=c) == mosaic
  // (u0, v0+1): the frame's x axis points down the mosaic's rows.
  const Pose2d pose{500 * 0.005, 400 * 0.005, M_PI / 2};
  const cv::Mat frame = seabed->Render(pose, cam);
  const cv::Mat& m = seabed->mosaic();
  int worst = 0;
  for (int dy = -50; dy <= 50; dy += 5) {
    for (int dx = -50; dx <= 50; dx += 5) {
      const int f = frame.at<uint8_t>(100 + dy, 100 + dx);
      const int w = m.at<uint8_t>(400 + dx, 500 - dy);
      worst = std::max(worst, std::abs(f - w));
    }
  }
  EXPECT_LE(worst, 1);
}

TEST(SyntheticSeabedTest, RenderScalesWithCameraResolution) {
  auto seabed = SyntheticSeabed::Create(SmallOptions());
  ASSERT_TRUE(seabed.ok()) << seabed.status();
  // Two mosaic pixels per frame pixel: frame pixel p -> mosaic 2p + offset.
  const CameraModel cam = CameraModel::FromMetresPerPixel(100, 100, 0.010);
  const Pose2d pose{500 * 0.005, 400 * 0.005, 0.0};
  const cv::Mat frame = seabed->Render(pose, cam);
  EXPECT_EQ(frame.at<uint8_t>(50, 50), seabed->mosaic().at<uint8_t>(400, 500));
  EXPECT_EQ(frame.at<uint8_t>(60, 70),
            seabed->mosaic().at<uint8_t>(400 + 20, 500 + 40));
}

TEST(SyntheticSeabedTest, Contains) {
  auto seabed = SyntheticSeabed::Create(SmallOptions());
  ASSERT_TRUE(seabed.ok()) << seabed.status();
  const CameraModel cam = CameraModel::FromMetresPerPixel(320, 240, 0.005);
  EXPECT_NEAR(seabed->size_m().x(), 5.12, 1e-9);
  EXPECT_TRUE(seabed->Contains({2.5, 1.9, 0.0}, cam));
  // Frame half-width is 0.8 m: x = 0.7 puts the left edge off the mosaic.
  EXPECT_FALSE(seabed->Contains({0.7, 1.9, 0.0}, cam));
  EXPECT_FALSE(seabed->Contains({4.5, 1.9, 0.0}, cam));
  // Rotated by 90 deg the half-extent along y becomes 0.8 m.
  EXPECT_TRUE(seabed->Contains({2.5, 0.7, 0.0}, cam));
  EXPECT_FALSE(seabed->Contains({2.5, 0.7, M_PI / 2}, cam));
  // Outside frames render black.
  const cv::Mat off = seabed->Render({-5.0, -5.0, 0.0}, cam);
  EXPECT_EQ(cv::countNonZero(off), 0);
}

}  // namespace
}  // namespace topomap::testing

namespace topomap::testing {
namespace {

// A sand region replaces the photographs with a faint ripple around mid
// grey; a dark one scales them down; outside both the mosaic is untouched.
TEST(SyntheticSeabedRegionsTest, SandIsFaintDarkIsDimOutsideUntouched) {
  auto plain = SyntheticSeabed::Create(SmallOptions());
  SeabedOptions o = SmallOptions();
  o.regions = {{SeabedRegion::Kind::kSand, {1.0, 1.0}, 0.6},
               {SeabedRegion::Kind::kDark, {3.5, 2.5}, 0.5}};
  auto regions = SyntheticSeabed::Create(o);
  ASSERT_TRUE(plain.ok()) << plain.status();
  ASSERT_TRUE(regions.ok()) << regions.status();
  const cv::Mat& a = plain->mosaic();
  const cv::Mat& b = regions->mosaic();
  // The sand's core (inside the feathered edge): 120 px of radius * 0.8.
  const cv::Rect sand(200 - 60, 200 - 60, 120, 120);
  cv::Scalar mean, stddev;
  cv::meanStdDev(b(sand), mean, stddev);
  EXPECT_NEAR(mean[0], 120.0, 2.0);
  EXPECT_GT(stddev[0], 0.5);
  EXPECT_LT(stddev[0], 3.0);
  cv::meanStdDev(a(sand), mean, stddev);
  EXPECT_GT(stddev[0], 20.0);  // the photographs it replaced
  // The dark patch's core: 0.3 of the brightness.
  const cv::Rect dark(700 - 50, 500 - 50, 100, 100);
  EXPECT_NEAR(cv::mean(b(dark))[0], 0.3 * cv::mean(a(dark))[0], 2.0);
  // Far from both: byte for byte the plain mosaic.
  const cv::Rect away(0, 620, 500, 148);
  EXPECT_EQ(cv::norm(a(away), b(away), cv::NORM_INF), 0.0);
  // Regions are part of the seed's mosaic: built again, the same bytes.
  auto again = SyntheticSeabed::Create(o);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(cv::norm(b, again->mosaic(), cv::NORM_INF), 0.0);
}

TEST(SyntheticSeabedRegionsTest, RejectsBadRegions) {
  SeabedOptions o = SmallOptions();
  o.regions = {{SeabedRegion::Kind::kSand, {1.0, 1.0}, 0.0}};
  EXPECT_EQ(SyntheticSeabed::Create(o).status().code(),
            absl::StatusCode::kInvalidArgument);
  o = SmallOptions();
  o.dark_gain = 0.0;
  EXPECT_EQ(SyntheticSeabed::Create(o).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace topomap::testing
