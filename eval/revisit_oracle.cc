#include "eval/revisit_oracle.h"

#include <limits>
#include <map>
#include <opencv2/imgcodecs.hpp>

#include "core/features/dense_registration.h"
#include "core/features/homography_motion.h"

namespace topomap::eval {
namespace {

features::DenseTexture TextureOf(const SensorFrame& frame) {
  const cv::Mat grey =
      cv::imdecode(cv::Mat(1, static_cast<int>(frame.jpeg.size()), CV_8UC1,
                           const_cast<uint8_t*>(frame.jpeg.data())),
                   cv::IMREAD_GRAYSCALE);
  return features::MakeDenseTexture(grey);
}

}  // namespace

absl::StatusOr<std::vector<bool>> SeeableRevisits(const Scenario& scenario,
                                                  int vehicle) {
  if (vehicle < 0 || vehicle >= static_cast<int>(scenario.vehicles().size())) {
    return absl::InvalidArgumentError("no such vehicle");
  }
  const VehicleTrack& t = scenario.vehicles()[vehicle];
  const CameraModel camera = scenario.MainCamera();
  std::vector<int> first;
  for (int i = 0; i < t.frames(); ++i) {
    if (t.pass[i] == 0) first.push_back(i);
  }
  std::map<int, features::DenseTexture> textures;  // of first-pass frames
  std::vector<bool> seeable(t.frames(), false);
  for (int i = 0; i < t.frames(); ++i) {
    if (t.pass[i] <= 0 || first.empty()) continue;
    int nearest = first[0];
    double best = std::numeric_limits<double>::infinity();
    for (int j : first) {
      const double d = Distance(t.poses[i], t.poses[j]);
      if (d < best) best = d, nearest = j;
    }
    auto it = textures.find(nearest);
    if (it == textures.end()) {
      it =
          textures
              .emplace(nearest, TextureOf(scenario.MainFrame(vehicle, nearest)))
              .first;
    }
    const features::DenseTexture current =
        TextureOf(scenario.MainFrame(vehicle, i));
    if (it->second.empty() || current.empty()) continue;
    const Pose2d truth = Between(t.poses[nearest], t.poses[i]);
    auto dense =
        features::RegisterDenseNear(it->second, current, truth.heading,
                                    t.altitudes_m[i] / t.altitudes_m[nearest]);
    if (!dense.ok()) continue;
    CameraModel at_reference = camera;
    at_reference.metres_per_pixel = t.altitudes_m[nearest] / camera.fx;
    const features::PlanarMotion motion =
        features::MotionFromHomography(dense->homography, at_reference);
    seeable[i] = Distance(motion.delta, truth) <= kOracleToleranceM;
  }
  return seeable;
}

}  // namespace topomap::eval
