#ifndef TOPOMAP_CORE_TESTING_MURKY_WATER_H_
#define TOPOMAP_CORE_TESTING_MURKY_WATER_H_

#include <opencv2/core.hpp>

namespace topomap::testing {

// A CV_8UC1 frame as murky water shows it, for the front end's unit tests
// (eval/scene/water_conditions models the water fully): the contrast
// halved around a grey of 60, forward scatter (Gaussian blur, sigma 1 px)
// and sensor noise of `noise_sigma` grey levels seeded by `seed` (0 = none).
cv::Mat Murky(const cv::Mat& frame, double noise_sigma, int seed);

}  // namespace topomap::testing

#endif  // TOPOMAP_CORE_TESTING_MURKY_WATER_H_
