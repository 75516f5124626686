#include "core/testing/image_encoding.h"

#include <opencv2/imgcodecs.hpp>

namespace topomap::testing {
namespace {

std::vector<uint8_t> Encode(const char* ext, const cv::Mat& image,
                            const std::vector<int>& params) {
  std::vector<uint8_t> out;
  try {
    if (image.empty() || !cv::imencode(ext, image, out, params)) out.clear();
  } catch (const cv::Exception&) {
    out.clear();
  }
  return out;
}

}  // namespace

std::vector<uint8_t> EncodeJpeg(const cv::Mat& image, int quality) {
  return Encode(".jpg", image, {cv::IMWRITE_JPEG_QUALITY, quality});
}

std::vector<uint8_t> EncodePng(const cv::Mat& image) {
  return Encode(".png", image, {});
}

}  // namespace topomap::testing
