#include "core/features/front_end.h"

#include <opencv2/imgproc.hpp>

#include "core/features/frontend_test_util.h"
#include "gtest/gtest.h"

namespace topomap::features {
namespace {

CameraModel Camera() { return CameraModel::FromMetresPerPixel(320, 240, 0.01); }

// A 320 x 240 view of a photograph.
cv::Mat View(const std::string& name) {
  const cv::Mat photo = test::LoadGrey(name);
  if (photo.empty()) return {};
  return test::RenderFromPhoto(photo, {200, 200, 0.3}, Camera());
}

// The same view through murky water: contrast squeezed to a tenth around
// mid-grey and blurred, as a hazy, dim floor is.
cv::Mat Murky(const cv::Mat& clear) {
  cv::Mat blurred, out;
  cv::GaussianBlur(clear, blurred, cv::Size(0, 0), 1.2);
  blurred.convertTo(out, CV_8U, 0.1, 0.9 * 110);
  return out;
}

FrontEnd Make(ContrastMode mode, int min_keypoints = 100) {
  PreprocessOptions pre;
  pre.contrast = mode;
  SiftOptions sift;
  sift.min_keypoints = min_keypoints;
  auto f = FrontEnd::Create(Camera(), pre, sift);
  EXPECT_TRUE(f.ok()) << f.status();
  return *std::move(f);
}

TEST(AdaptiveFrontEndTest, AutoLeavesATexturedFrameAsItIs) {
  const cv::Mat frame = View("baboon.jpg");
  ASSERT_FALSE(frame.empty());
  auto automatic = Make(ContrastMode::kAuto).Extract(frame);
  auto off = Make(ContrastMode::kOff).Extract(frame);
  ASSERT_TRUE(automatic.ok() && off.ok());
  EXPECT_EQ(automatic->features.size(), 500);
  EXPECT_FALSE(automatic->equalized);
  EXPECT_FALSE(automatic->lowered_threshold);
  // Bit for bit what SIFT gives without any treatment.
  EXPECT_EQ(automatic->features.keypoints, off->features.keypoints);
}

TEST(AdaptiveFrontEndTest, AutoEqualisesAMurkyFrameAndKeepsTheFloor) {
  const cv::Mat clear = View("baboon.jpg");
  ASSERT_FALSE(clear.empty());
  const cv::Mat murky = Murky(clear);
  auto off = Make(ContrastMode::kOff, 0).Extract(murky);
  auto automatic = Make(ContrastMode::kAuto).Extract(murky);
  ASSERT_TRUE(off.ok() && automatic.ok());
  EXPECT_LT(off->features.size(), 100);  // raw SIFT starves here
  EXPECT_TRUE(automatic->equalized) << off->features.size() << " raw, "
                                    << automatic->features.size() << " auto";
  EXPECT_GE(automatic->features.size(), 100);
  EXPECT_GT(automatic->features.size(), 3 * off->features.size());
}

TEST(AdaptiveFrontEndTest, TheFloorLowersTheThresholdOnlyWhenNeeded) {
  const cv::Mat clear = View("baboon.jpg");
  ASSERT_FALSE(clear.empty());
  // Off: no CLAHE, so only the floor can help.
  auto without = Make(ContrastMode::kOff, 0).Extract(Murky(clear));
  auto with = Make(ContrastMode::kOff, 100).Extract(Murky(clear));
  ASSERT_TRUE(without.ok() && with.ok());
  EXPECT_GT(with->features.size(), without->features.size());
  EXPECT_GE(with->features.size(), 100);
}

TEST(AdaptiveFrontEndTest, RejectsAFrameOfTheWrongSize) {
  cv::Mat small(100, 100, CV_8UC1, cv::Scalar(0));
  EXPECT_EQ(Make(ContrastMode::kAuto).Extract(small).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace topomap::features
