#include "core/testing/murky_water.h"

#include <opencv2/imgproc.hpp>

namespace topomap::testing {

cv::Mat Murky(const cv::Mat& frame, double noise_sigma, int seed) {
  cv::Mat f;
  frame.convertTo(f, CV_32F, 0.5, 60.0);
  cv::GaussianBlur(f, f, cv::Size(), 1.0);
  if (noise_sigma > 0.0) {
    cv::Mat noise(f.size(), CV_32F);
    cv::RNG rng(seed);
    rng.fill(noise, cv::RNG::NORMAL, 0.0, noise_sigma);
    f += noise;
  }
  cv::Mat out;
  f.convertTo(out, CV_8U);
  return out;
}

}  // namespace topomap::testing
