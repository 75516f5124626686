#include "eval/scene/water_conditions.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

namespace topomap::eval {
namespace {

// A textured floor: a checkerboard of 8 px squares with a gradient.
cv::Mat Floor() {
  cv::Mat f(120, 160, CV_8UC1);
  for (int y = 0; y < f.rows; ++y) {
    for (int x = 0; x < f.cols; ++x) {
      f.at<uint8_t>(y, x) = ((x / 8 + y / 8) % 2 ? 180 : 60) + x / 4;
    }
  }
  return f;
}

double Contrast(const cv::Mat& bgr) {
  cv::Mat grey;
  cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
  cv::Scalar mean, sd;
  cv::meanStdDev(grey, mean, sd);
  return sd[0];
}

TEST(WaterConditionsTest, ClearWaterKeepsTheFloor) {
  const cv::Mat floor = Floor();
  const cv::Mat out = ApplyWater(floor, WaterConditions::Level(0), 1.6, 0, 1);
  ASSERT_EQ(out.type(), CV_8UC3);
  ASSERT_EQ(out.size(), floor.size());
  cv::Mat green;
  cv::extractChannel(out, green, 1);
  cv::Mat diff;
  cv::absdiff(green, floor, diff);
  // Level 0 is sensor noise of 2 grey levels and nothing else on green.
  EXPECT_LT(cv::mean(diff)[0], 3.0);
}

TEST(WaterConditionsTest, HigherLevelsLoseContrastAndRed) {
  const cv::Mat floor = Floor();
  double previous = 1e9;
  for (int level = 0; level <= 4; ++level) {
    WaterConditions w = WaterConditions::Level(level);
    w.noise_sigma = 0;  // measure the water, not the noise
    const cv::Mat out = ApplyWater(floor, w, 1.6, 3, 1);
    const double c = Contrast(out);
    EXPECT_LT(c, previous) << "level " << level;
    previous = c;
    const cv::Scalar m = cv::mean(out);
    EXPECT_LT(m[2], m[1]) << "red is absorbed first, level " << level;
  }
}

TEST(WaterConditionsTest, TheLampMakesAHotSpotThatMoves) {
  const cv::Mat flat(120, 160, CV_8UC1, cv::Scalar(128));
  WaterConditions w;
  w.noise_sigma = 0;
  w.spot_strength = 0.8;
  w.spot_wobble_px = 10;
  const cv::Mat a = ApplyWater(flat, w, 1.6, 0, 1);
  const cv::Mat b = ApplyWater(flat, w, 1.6, 5, 1);
  cv::Mat ga, gb;
  cv::cvtColor(a, ga, cv::COLOR_BGR2GRAY);
  cv::cvtColor(b, gb, cv::COLOR_BGR2GRAY);
  EXPECT_GT(ga.at<uint8_t>(60, 80), ga.at<uint8_t>(0, 0) + 40);
  EXPECT_GT(cv::norm(ga, gb, cv::NORM_L1), 0.0);
  // The same frame index gives the same image.
  EXPECT_EQ(cv::norm(a, ApplyWater(flat, w, 1.6, 0, 1), cv::NORM_L1), 0.0);
}

}  // namespace
}  // namespace topomap::eval
