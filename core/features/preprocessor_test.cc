#include "core/features/preprocessor.h"

#include <opencv2/imgproc.hpp>

#include "core/features/frontend_test_util.h"
#include "gtest/gtest.h"

namespace topomap::features {
namespace {

CameraModel DistortedCamera() {
  CameraModel cam = CameraModel::FromMetresPerPixel(320, 240, 0.005);
  cam.fx = cam.fy = 320;
  cam.distortion = {-0.3, 0.0, 0.0, 0.0, 0.0};  // barrel, k1 only
  return cam;
}

// Where an ideal pixel appears in the distorted image (k1-only model).
cv::Point2d Distort(const CameraModel& cam, cv::Point2d ideal) {
  const double x = (ideal.x - cam.cx) / cam.fx, y = (ideal.y - cam.cy) / cam.fy;
  const double f = 1 + cam.distortion[0] * (x * x + y * y);
  return {cam.cx + cam.fx * x * f, cam.cy + cam.fy * y * f};
}

cv::Point2d Centroid(const cv::Mat& img) {
  const cv::Moments m = cv::moments(img);
  return {m.m10 / m.m00, m.m01 / m.m00};
}

TEST(PreprocessorTest, UndistortionMovesPointsBackToTheirIdealPlace) {
  const CameraModel cam = DistortedCamera();
  auto pre = Preprocessor::Create(cam, {.undistort = true});
  ASSERT_TRUE(pre.ok()) << pre.status();
  EXPECT_TRUE(pre->undistorts());
  for (const cv::Point2d ideal :
       {cv::Point2d(260, 200), cv::Point2d(40, 50), cv::Point2d(160, 120)}) {
    const cv::Point2d seen = Distort(cam, ideal);
    cv::Mat frame(cam.height, cam.width, CV_8UC1, cv::Scalar(0));
    // A small bright disc at the distorted position, sub-pixel placed.
    cv::circle(frame, cv::Point(seen * 16.0), 3 * 16, cv::Scalar(255),
               cv::FILLED, cv::LINE_AA, 4);
    auto out = pre->Apply(frame);
    ASSERT_TRUE(out.ok());
    const cv::Point2d got = Centroid(*out);
    EXPECT_NEAR(got.x, ideal.x, 0.5) << "ideal " << ideal << " seen " << seen;
    EXPECT_NEAR(got.y, ideal.y, 0.5) << "ideal " << ideal << " seen " << seen;
    if (cv::norm(seen - ideal) > 3.0) {
      EXPECT_GT(cv::norm(Centroid(frame) - got), 3.0);  // it really moved
    }
  }
}

TEST(PreprocessorTest, NoStepsOrNoDistortionIsIdentity) {
  const cv::Mat photo = test::LoadGrey("aero1.jpg")(cv::Rect(0, 0, 320, 240));
  CameraModel plain = CameraModel::FromMetresPerPixel(320, 240, 0.005);
  auto pre = Preprocessor::Create(plain, {.undistort = true});
  ASSERT_TRUE(pre.ok());
  EXPECT_FALSE(pre->undistorts());
  auto out = pre->Apply(photo);
  ASSERT_TRUE(out.ok());
  EXPECT_EQ(cv::norm(*out, photo, cv::NORM_INF), 0.0);
}

TEST(PreprocessorTest, ClaheRaisesContrastOfADimFrame) {
  const CameraModel cam = CameraModel::FromMetresPerPixel(320, 240, 0.005);
  cv::Mat dim;
  test::LoadGrey("fruits.jpg")(cv::Rect(50, 50, 320, 240))
      .convertTo(dim, CV_8U, 0.15, 20);  // murky: grey levels 20..58
  auto pre = Preprocessor::Create(cam, {.contrast = ContrastMode::kOn});
  ASSERT_TRUE(pre.ok());
  auto out = pre->Apply(dim);
  ASSERT_TRUE(out.ok());
  cv::Scalar m0, s0, m1, s1;
  cv::meanStdDev(dim, m0, s0);
  cv::meanStdDev(*out, m1, s1);
  // Measured 7.4 -> 12.1 with the default clip limit of 2.
  EXPECT_GT(s1[0], 1.5 * s0[0]) << s0[0] << " -> " << s1[0];
  double lo0, hi0, lo1, hi1;
  cv::minMaxLoc(dim, &lo0, &hi0);
  cv::minMaxLoc(*out, &lo1, &hi1);
  EXPECT_GT(hi1 - lo1, 1.5 * (hi0 - lo0));
}

TEST(PreprocessorTest, RejectsBadInput) {
  const CameraModel cam = CameraModel::FromMetresPerPixel(320, 240, 0.005);
  auto pre = Preprocessor::Create(cam, {});
  ASSERT_TRUE(pre.ok());
  EXPECT_EQ(pre->Apply(cv::Mat(100, 100, CV_8UC1)).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(pre->Apply(cv::Mat(240, 320, CV_8UC3)).status().code(),
            absl::StatusCode::kInvalidArgument);
  PreprocessOptions bad;
  bad.clahe_tile_grid = 0;
  EXPECT_FALSE(Preprocessor::Create(cam, bad).ok());
  CameraModel broken = cam;
  broken.fx = 0;
  EXPECT_FALSE(Preprocessor::Create(broken, {}).ok());
}

}  // namespace
}  // namespace topomap::features
