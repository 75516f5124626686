#ifndef TOPOMAP_CORE_TESTING_IMAGE_ENCODING_H_
#define TOPOMAP_CORE_TESTING_IMAGE_ENCODING_H_

#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

namespace topomap::testing {

// Encodes `image` (8-bit, 1 or 3 channels) the way a vehicle would send it.
// Return an empty vector if OpenCV cannot encode it (never throws).
// Thread-safe.
std::vector<uint8_t> EncodeJpeg(const cv::Mat& image, int quality = 90);
std::vector<uint8_t> EncodePng(const cv::Mat& image);

}  // namespace topomap::testing

#endif  // TOPOMAP_CORE_TESTING_IMAGE_ENCODING_H_
