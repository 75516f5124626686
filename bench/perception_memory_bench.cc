// Peak resident memory of perceiving one encoded frame (the image gate,
// decoding, the front end's CLAHE and SIFT), per pixel of the frame:
//
//   perception_memory_bench SIZE [header]
//
// SIZE x SIZE camera; a textured frame (blurred noise), or with `header` a
// 32 x 32 JPEG whose header declares SIZE x SIZE (the attack of issue 14
// item 6: the decoder fills the missing data with grey). The peak is the
// process's VmHWM after Perceive, with the peak reset (clear_refs 5) just
// before it, minus VmRSS at that moment. One size per process, so freed
// memory the allocator keeps does not hide the next size's peak.
#include <fstream>
#include <iostream>
#include <opencv2/imgproc.hpp>
#include <string>

#include "core/common/camera_model.h"
#include "core/engine/engine_types.h"
#include "core/engine/perception.h"
#include "core/features/allocator_tuning.h"
#include "core/testing/image_encoding.h"

namespace {

int64_t StatusKb(const std::string& key) {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind(key + ":", 0) == 0)
      return std::stoll(line.substr(key.size() + 1));
  }
  return -1;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace topomap;
  features::TuneAllocatorForFrames();  // as topomapd does
  cv::setNumThreads(1);
  if (argc < 2) {
    std::cerr << "usage: perception_memory_bench SIZE [header]\n";
    return 2;
  }
  const int n = std::stoi(argv[1]);
  const bool header = argc > 2 && std::string(argv[2]) == "header";
  std::vector<uint8_t> jpeg;
  if (header) {
    jpeg = testing::EncodeJpeg(cv::Mat(32, 32, CV_8UC1, cv::Scalar(90)), 90);
    for (size_t i = 2; i + 8 < jpeg.size(); ++i) {
      if (jpeg[i] == 0xFF && jpeg[i + 1] == 0xC0) {
        jpeg[i + 5] = n >> 8;
        jpeg[i + 6] = n & 0xFF;
        jpeg[i + 7] = n >> 8;
        jpeg[i + 8] = n & 0xFF;
        break;
      }
    }
  } else {
    cv::Mat noise(n, n, CV_8UC1);
    cv::randu(noise, 0, 255);
    cv::GaussianBlur(noise, noise, cv::Size(0, 0), 2.0);
    jpeg = testing::EncodeJpeg(noise, 90);
  }
  engine::SensorConfig config = engine::SensorConfig::Camera(
      SensorId("cam"), CameraModel::FromMetresPerPixel(n, n, 0.001));
  features::ImageGateOptions gate;
  gate.max_width = gate.max_height = 65535;
  auto pipeline = engine::SensorPipeline::Create(config, gate, 4096);
  if (!pipeline.ok()) {
    std::cerr << pipeline.status() << "\n";
    return 1;
  }
  engine::SensorObservation obs;
  obs.sensor = SensorId("cam");
  obs.image = std::move(jpeg);

  std::ofstream("/proc/self/clear_refs") << "5";
  const int64_t before_kb = StatusKb("VmRSS");
  auto p = (*pipeline)->Perceive(obs);
  const int64_t peak_kb = StatusKb("VmHWM");
  if (!p.ok()) std::cerr << "perceive: " << p.status() << "\n";
  const double px = double(n) * n;
  std::cout << n << "x" << n << (header ? " header" : " textured")
            << ": encoded " << obs.image.size() << " B, peak +"
            << (peak_kb - before_kb) / 1024
            << " MiB = " << (peak_kb - before_kb) * 1024.0 / px << " B/px, "
            << (p.ok() ? p->features.descriptors.rows() : -1) << " keypoints\n";
  return 0;
}
