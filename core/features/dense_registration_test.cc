#include "core/features/dense_registration.h"

#include <cmath>

#include "core/common/camera_model.h"
#include "core/common/pose2d.h"
#include "core/features/homography_motion.h"
#include "core/testing/murky_water.h"
#include "core/testing/synthetic_seabed.h"
#include "gtest/gtest.h"

namespace topomap::features {
namespace {

constexpr double kDeg = M_PI / 180.0;

// A 5.12 m square floor whose middle 4 m are sand: a faint ripple and a
// few pebbles, where SIFT finds little to match.
class DenseRegistrationTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    testing::SeabedOptions o;
    o.width_px = 1024;
    o.height_px = 1024;
    o.metres_per_pixel = 0.005;
    o.seed = 5;
    o.data_dir = TOPOMAP_OPENCV_DATA_DIR;
    o.regions.push_back(
        {testing::SeabedRegion::Kind::kSand, {2.56, 2.56}, 2.5});
    auto seabed = testing::SyntheticSeabed::Create(o);
    ASSERT_TRUE(seabed.ok()) << seabed.status();
    seabed_ = new testing::SyntheticSeabed(*std::move(seabed));
  }
  static void TearDownTestSuite() {
    delete seabed_;
    seabed_ = nullptr;
  }

  // The view through murky water, sensor noise of 2 grey levels.
  cv::Mat Murky(const Pose2d& pose, int seed) const {
    return testing::Murky(seabed_->Render(pose, camera_), 2.0, seed);
  }

  static testing::SyntheticSeabed* seabed_;
  const CameraModel camera_ = CameraModel::FromMetresPerPixel(320, 240, 0.005);
};
testing::SyntheticSeabed* DenseRegistrationTest::seabed_ = nullptr;

TEST_F(DenseRegistrationTest, TextureIsAHalfSizeUnitBandPass) {
  const DenseTexture t = MakeDenseTexture(Murky({2.56, 2.56, 0.0}, 1));
  ASSERT_FALSE(t.empty());
  EXPECT_EQ(t.factor, 2);
  EXPECT_EQ(t.image.cols, 160);
  EXPECT_EQ(t.image.rows, 120);
  EXPECT_EQ(t.image.type(), CV_8SC1);
  cv::Scalar mean, sigma;
  cv::meanStdDev(t.image, mean, sigma);
  EXPECT_NEAR(mean[0], 0.0, 1.0);
  // Unit scaling, less what the clamp at about 4 sigma takes off the
  // pebbles' heavy tail.
  EXPECT_GT(sigma[0], 0.5 * kTextureUnit);
  EXPECT_LE(sigma[0], kTextureUnit + 0.5);
}

TEST_F(DenseRegistrationTest, NoTextureForEmptyOrTinyFrames) {
  EXPECT_TRUE(MakeDenseTexture(cv::Mat()).empty());
  EXPECT_TRUE(
      MakeDenseTexture(cv::Mat(20, 30, CV_8UC1, cv::Scalar(9))).empty());
  EXPECT_TRUE(MakeDenseTexture(cv::Mat(240, 320, CV_8UC3)).empty());
}

TEST_F(DenseRegistrationTest, RegistersAStepAndATurnOverSand) {
  const Pose2d previous{2.2, 2.5, 0.4};
  // Steps of 20% and 10% of the 1.6 m footprint, turning 8 and -4 degrees.
  for (const Pose2d& delta :
       {Pose2d{0.32, 0.03, 8.0 * kDeg}, Pose2d{-0.05, 0.16, -4.0 * kDeg}}) {
    const Pose2d current = Compose(previous, delta);
    auto motion = RegisterDense(MakeDenseTexture(Murky(previous, 1)),
                                MakeDenseTexture(Murky(current, 2)));
    ASSERT_TRUE(motion.ok()) << motion.status();
    EXPECT_GE(motion->correlation, 0.35);
    const PlanarMotion m = MotionFromHomography(motion->homography, camera_);
    EXPECT_NEAR(m.delta.x, delta.x, 0.01);  // 2 px
    EXPECT_NEAR(m.delta.y, delta.y, 0.01);
    EXPECT_NEAR(m.delta.heading, delta.heading, 0.3 * kDeg);
    EXPECT_NEAR(m.scale, 1.0, 0.003);
  }
}

TEST_F(DenseRegistrationTest, MeasuresTheScaleChangeOfAnAltitudeSwell) {
  const Pose2d previous{2.4, 2.6, -0.2};
  const Pose2d current = Compose(previous, {0.25, -0.02, 3.0 * kDeg});
  // The camera 4% higher: every pixel covers 4% more floor.
  const CameraModel higher =
      CameraModel::FromMetresPerPixel(320, 240, 0.005 * 1.04);
  const cv::Mat frame =
      testing::Murky(seabed_->Render(current, higher), 0.0, 0);
  auto motion = RegisterDense(MakeDenseTexture(Murky(previous, 1)),
                              MakeDenseTexture(frame));
  ASSERT_TRUE(motion.ok()) << motion.status();
  const PlanarMotion m = MotionFromHomography(motion->homography, camera_);
  EXPECT_NEAR(m.scale, 1.04, 0.005);
  EXPECT_NEAR(m.delta.x, 0.25, 0.01);
  EXPECT_NEAR(m.delta.y, -0.02, 0.01);
  EXPECT_NEAR(m.delta.heading, 3.0 * kDeg, 0.3 * kDeg);
}

// A place laid down on an earlier pass, flown over again 18% higher and
// turned by 25 degrees: beyond RegisterDense's reach (it turns at most 10
// degrees and starts at scale 1), found near a rough guess of both.
TEST_F(DenseRegistrationTest, RegistersAnEarlierPassNearAGuess) {
  const Pose2d place{2.5, 2.5, 0.3};
  const Pose2d delta{0.21, -0.12, 25.0 * kDeg};
  const double scale = 1.18;
  const CameraModel higher =
      CameraModel::FromMetresPerPixel(320, 240, 0.005 * scale);
  const DenseTexture reference = MakeDenseTexture(Murky(place, 1));
  const DenseTexture current = MakeDenseTexture(
      testing::Murky(seabed_->Render(Compose(place, delta), higher), 2.0, 3));
  EXPECT_FALSE(RegisterDense(reference, current).ok());
  // The guess 3 degrees and 5% off, as a tracked vehicle's would be.
  auto motion = RegisterDenseNear(reference, current, 22.0 * kDeg, 1.12);
  ASSERT_TRUE(motion.ok()) << motion.status();
  const PlanarMotion m = MotionFromHomography(motion->homography, camera_);
  EXPECT_NEAR(m.delta.x, delta.x, 0.01);
  EXPECT_NEAR(m.delta.y, delta.y, 0.01);
  EXPECT_NEAR(m.delta.heading, delta.heading, 0.3 * kDeg);
  EXPECT_NEAR(m.scale, scale, 0.01);
  // Bad guesses are refused before any work.
  EXPECT_EQ(RegisterDenseNear(reference, current, NAN, 1.0).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(RegisterDenseNear(reference, current, 0.0, 0.0).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// Sand seen again through noise that dominates its faint texture: each
// frame's own sensor noise keeps ECC's correlation of the right motion
// under 0.35, but the phase correlation still peaks far above what frames
// that do not overlap give, and ECC only polishes that start.
TEST_F(DenseRegistrationTest, RegistersNoisySandOnAStrongStart) {
  const Pose2d place{2.5, 2.4, 0.2};
  const Pose2d delta{0.04, -0.03, 1.0 * kDeg};
  auto noisy = [&](const Pose2d& pose, int seed) {
    return MakeDenseTexture(
        testing::Murky(seabed_->Render(pose, camera_), 8.0, seed));
  };
  const DenseTexture reference = noisy(place, 11);
  auto motion = RegisterDenseNear(reference, noisy(Compose(place, delta), 12),
                                  delta.heading, 1.0);
  ASSERT_TRUE(motion.ok()) << motion.status();
  EXPECT_LT(motion->correlation, 0.35);  // below the plain bound
  EXPECT_GE(motion->peak, 0.4);
  const PlanarMotion m = MotionFromHomography(motion->homography, camera_);
  EXPECT_NEAR(m.delta.x, delta.x, 0.01);
  EXPECT_NEAR(m.delta.y, delta.y, 0.01);
  EXPECT_NEAR(m.delta.heading, delta.heading, 0.3 * kDeg);
  // Sand 1.6 m away, through the same water: nothing.
  EXPECT_EQ(RegisterDenseNear(reference, noisy({0.9, 2.5, 0.2}, 13), 0.0, 1.0)
                .status()
                .code(),
            absl::StatusCode::kNotFound);
}

TEST_F(DenseRegistrationTest, FramesThatDoNotOverlapAreNotFound) {
  auto motion = RegisterDense(MakeDenseTexture(Murky({1.5, 2.5, 0.0}, 1)),
                              MakeDenseTexture(Murky({3.5, 2.5, 0.0}, 2)));
  EXPECT_EQ(motion.status().code(), absl::StatusCode::kNotFound)
      << motion.status();
}

TEST_F(DenseRegistrationTest, PureNoiseIsNotFound) {
  cv::Mat a(240, 320, CV_8UC1), b(240, 320, CV_8UC1);
  cv::RNG rng(7);
  rng.fill(a, cv::RNG::NORMAL, 128.0, 3.0);
  rng.fill(b, cv::RNG::NORMAL, 128.0, 3.0);
  auto motion = RegisterDense(MakeDenseTexture(a), MakeDenseTexture(b));
  EXPECT_EQ(motion.status().code(), absl::StatusCode::kNotFound)
      << motion.status();
}

TEST_F(DenseRegistrationTest, SameTexturesGiveTheSameBits) {
  const DenseTexture a = MakeDenseTexture(Murky({2.4, 2.4, 0.1}, 1));
  const DenseTexture b =
      MakeDenseTexture(Murky(Compose({2.4, 2.4, 0.1}, {0.3, 0.0, 0.1}), 2));
  auto first = RegisterDense(a, b);
  auto second = RegisterDense(a, b);
  ASSERT_TRUE(first.ok()) << first.status();
  ASSERT_TRUE(second.ok()) << second.status();
  EXPECT_EQ(first->homography, second->homography);
  EXPECT_EQ(first->correlation, second->correlation);
}

TEST_F(DenseRegistrationTest, MismatchedTexturesAreInvalid) {
  const DenseTexture a = MakeDenseTexture(Murky({2.4, 2.4, 0.0}, 1));
  const DenseTexture half =
      MakeDenseTexture(cv::Mat(120, 160, CV_8UC1, cv::Scalar(0)));
  EXPECT_EQ(RegisterDense(a, half).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(RegisterDense(a, DenseTexture()).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace topomap::features
