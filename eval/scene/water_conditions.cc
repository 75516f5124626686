#include "eval/scene/water_conditions.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <opencv2/imgproc.hpp>

namespace topomap::eval {
namespace {

// Diffuse absorption per metre, B, G, R: coastal water loses red within a
// few metres and keeps blue-green (Jerlov type 1-3 waters).
constexpr std::array<double, 3> kAbsorption = {0.05, 0.07, 0.35};
// Colour of the backscatter veil relative to its brightness, B, G, R.
constexpr std::array<double, 3> kVeilColour = {1.0, 0.85, 0.45};

}  // namespace

WaterConditions WaterConditions::Level(int level) {
  level = std::clamp(level, 0, 4);
  WaterConditions w;
  // Each row: noise, blur, spot, wobble, depth, ambient, turbidity,
  // backscatter, altitude variation, altimeter error.
  constexpr double kTable[5][10] = {
      {2.0, 0.0, 0.00, 0.0, 0.0, 0.0, 0.00, 0.0, 0.00, 0.000},
      {4.0, 0.6, 0.30, 2.0, 5.0, 0.3, 0.10, 10.0, 0.05, 0.005},
      {8.0, 1.0, 0.50, 4.0, 10.0, 0.2, 0.30, 25.0, 0.10, 0.010},
      {12.0, 1.5, 0.70, 6.0, 20.0, 0.1, 0.60, 40.0, 0.15, 0.015},
      {18.0, 2.2, 0.85, 8.0, 30.0, 0.05, 1.00, 60.0, 0.20, 0.020},
  };
  const double* r = kTable[level];
  w.noise_sigma = r[0];
  w.blur_sigma_px = r[1];
  w.spot_strength = r[2];
  w.spot_wobble_px = r[3];
  w.depth_m = r[4];
  w.ambient = r[5];
  w.turbidity = r[6];
  w.backscatter = r[7];
  w.altitude_variation = r[8];
  w.altimeter_sigma = r[9];
  return w;
}

cv::Mat ApplyWater(const cv::Mat& floor, const WaterConditions& water,
                   double altitude_m, int64_t frame_index, uint64_t seed) {
  CV_Assert(floor.type() == CV_8UC1);
  cv::Mat reflectance;
  floor.convertTo(reflectance, CV_32F, 1.0 / 255.0);
  if (water.blur_sigma_px > 0.0) {
    cv::GaussianBlur(reflectance, reflectance, cv::Size(), water.blur_sigma_px);
  }

  // The lamp: a Gaussian hot spot whose aim wanders with the vehicle's
  // motion, normalised to 1 at its centre.
  cv::Mat spot(floor.size(), CV_32F, cv::Scalar(1.0));
  if (water.spot_strength > 0.0) {
    const double phase = 0.37 * static_cast<double>(frame_index);
    const double cx = floor.cols / 2.0 + water.spot_wobble_px * std::sin(phase);
    const double cy =
        floor.rows / 2.0 + water.spot_wobble_px * std::cos(1.3 * phase);
    const double corner2 =
        (floor.cols * floor.cols + floor.rows * floor.rows) / 4.0;
    // At the corners the light falls to (1 - strength).
    const double k =
        -std::log(std::max(1e-3, 1.0 - water.spot_strength)) / corner2;
    for (int y = 0; y < floor.rows; ++y) {
      float* row = spot.ptr<float>(y);
      for (int x = 0; x < floor.cols; ++x) {
        const double d2 = (x - cx) * (x - cx) + (y - cy) * (y - cy);
        row[x] = static_cast<float>(std::exp(-k * d2));
      }
    }
  }

  const double t = std::exp(-water.turbidity * altitude_m);
  cv::RNG rng(seed * 0x9E3779B97F4A7C15ULL +
              static_cast<uint64_t>(frame_index));
  std::array<cv::Mat, 3> channels;
  for (int c = 0; c < 3; ++c) {
    const double lamp = std::exp(-kAbsorption[c] * 2.0 * altitude_m);
    const double sky =
        water.ambient * std::exp(-kAbsorption[c] * water.depth_m);
    // Exposure is set so the clear-water, even-light frame keeps its
    // brightness: the camera's auto-gain normalises by the green channel.
    const double gain =
        1.0 / (std::exp(-kAbsorption[1] * 2.0 * altitude_m) +
               water.ambient * std::exp(-kAbsorption[1] * water.depth_m));
    cv::Mat light =
        spot * static_cast<float>(lamp * gain) + static_cast<float>(sky * gain);
    cv::Mat channel = reflectance.mul(light) * static_cast<float>(255.0 * t);
    channel +=
        static_cast<float>(water.backscatter * kVeilColour[c] * (1.0 - t));
    if (water.noise_sigma > 0.0) {
      cv::Mat noise(floor.size(), CV_32F);
      rng.fill(noise, cv::RNG::NORMAL, 0.0, water.noise_sigma);
      channel += noise;
    }
    channel.convertTo(channels[c], CV_8U);  // saturates to [0, 255]
  }
  cv::Mat bgr;
  cv::merge(channels.data(), 3, bgr);
  return bgr;
}

}  // namespace topomap::eval
