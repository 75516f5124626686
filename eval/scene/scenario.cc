#include "eval/scene/scenario.h"

#include <cmath>
#include <numbers>
#include <opencv2/core.hpp>

#include "absl/strings/str_cat.h"
#include "core/testing/image_encoding.h"
#include "core/testing/trajectories.h"

namespace topomap::eval {
namespace {

constexpr double kMpp = 0.005;  // at the nominal altitude, main camera

// Altitude along a track: a slow swell of the given relative amplitude.
std::vector<double> Altitudes(int n, double variation, double phase) {
  std::vector<double> a(n);
  for (int i = 0; i < n; ++i) {
    a[i] = kNominalAltitudeM *
           (1.0 +
            variation * std::sin(2.0 * std::numbers::pi * i / 240.0 + phase));
  }
  return a;
}

}  // namespace

Scenario::Scenario(Options o, testing::SyntheticSeabed seabed)
    : options_(std::move(o)),
      seabed_(std::move(seabed)),
      water_(WaterConditions::Level(options_.level)) {}

absl::StatusOr<std::unique_ptr<Scenario>> Scenario::Create(const Options& o) {
  if (o.image_width != 320 && o.image_width != 640) {
    return absl::InvalidArgumentError("image_width must be 320 or 640");
  }
  if (o.frames_per_loop < 8 || o.loops < 1) {
    return absl::InvalidArgumentError("frames_per_loop >= 8 and loops >= 1");
  }
  testing::SeabedOptions so;
  so.width_px = so.height_px = o.seabed_px;
  so.metres_per_pixel = kMpp;
  so.seed = o.seed;
  so.data_dir = o.data_dir;
  auto seabed = testing::SyntheticSeabed::Create(so);
  if (!seabed.ok()) return seabed.status();
  std::unique_ptr<Scenario> s(new Scenario(o, *std::move(seabed)));

  const double side = o.seabed_px * kMpp;
  const Eigen::Vector2d centre(side / 2, side / 2);
  // Keep every frame's footprint on the seabed: the image diagonal at the
  // highest altitude, with margin.
  const double half_diag = 0.5 * std::hypot(320.0, 240.0) * kMpp * 1.3;
  const double variation = s->water_.altitude_variation;
  switch (o.path) {
    case Path::kLoop3: {
      const double r = std::min(1.5, side / 2 - half_diag - 0.2);
      VehicleTrack t{
          "auv-1",
          testing::LoopTrajectory(centre, r, o.frames_per_loop, o.loops),
          {}};
      t.altitudes_m = Altitudes(t.frames(), variation, 0.0);
      s->vehicles_.push_back(std::move(t));
      break;
    }
    case Path::kLawnmower: {
      const double margin = half_diag + 0.2;
      // Four lanes 0.8 m apart: a third of the footprint overlaps.
      const double lane = std::min(4.0, side - 2 * margin);
      VehicleTrack t{
          "auv-1",
          testing::LawnmowerTrajectory({margin, margin}, lane, 0.8, 4, 0.03),
          {}};
      t.altitudes_m = Altitudes(t.frames(), variation, 0.0);
      s->vehicles_.push_back(std::move(t));
      break;
    }
    case Path::kCrossing: {
      // Loops whose centres sit on a ring of half their radius: every loop
      // passes near every other one's centre, so the vehicles cross each
      // other's paths twice per loop.
      const double r = std::min(1.2, (side / 2 - half_diag - 0.2) / 1.5);
      const int n = std::max(1, o.vehicles);
      for (int v = 0; v < n; ++v) {
        const double a = 2.0 * std::numbers::pi * v / n;
        const Eigen::Vector2d c =
            centre + 0.5 * r * Eigen::Vector2d(std::cos(a), std::sin(a));
        VehicleTrack t{
            absl::StrCat("auv-", v + 1),
            testing::LoopTrajectory(c, r, o.frames_per_loop, o.loops),
            {}};
        t.altitudes_m = Altitudes(t.frames(), variation, v * 1.7);
        s->vehicles_.push_back(std::move(t));
      }
      break;
    }
  }
  for (const VehicleTrack& t : s->vehicles_) {
    for (const Pose2d& p : t.poses) {
      if (!s->seabed_.Contains(p, s->MainCamera())) {
        return absl::InternalError("a frame's footprint leaves the seabed");
      }
    }
  }
  return s;
}

CameraModel Scenario::MainCamera() const {
  CameraModel c = CameraModel::FromMetresPerPixel(
      options_.image_width, options_.image_width * 3 / 4, 0.0);
  // Ground sampling from the altitude: 5 mm per pixel at 1.6 m for 320 px;
  // a 640 px camera has twice the focal length over the same footprint.
  c.fx = c.fy = kNominalAltitudeM / kMpp * options_.image_width / 320.0;
  c.metres_per_pixel = 0.0;
  c.altitude_m = kNominalAltitudeM;
  return c;
}

CameraModel Scenario::SecondCamera() const {
  CameraModel c = MainCamera();
  c.width /= 2;
  c.height /= 2;
  c.cx /= 2;
  c.cy /= 2;
  c.fx /= 2;
  c.fy /= 2;
  return c;
}

SensorFrame Scenario::MainFrame(int vehicle, int index) const {
  return Render(vehicle, index, MainCamera(), water_, 90, 11);
}

SensorFrame Scenario::SecondFrame(int vehicle, int index) const {
  WaterConditions w = water_;
  w.noise_sigma = 2.0 * std::max(2.0, w.noise_sigma);
  return Render(vehicle, index, SecondCamera(), w, 70, 23);
}

SensorFrame Scenario::Render(int vehicle, int index, const CameraModel& camera,
                             const WaterConditions& water, int jpeg_quality,
                             uint64_t seed) const {
  const VehicleTrack& t = vehicles_.at(vehicle);
  const double altitude = t.altitudes_m.at(index);
  CameraModel at = camera;
  at.altitude_m = altitude;
  cv::Mat floor = seabed_.Render(t.poses.at(index), at);
  const uint64_t frame_seed = seed + 1000003ULL * (vehicle + 1) + options_.seed;
  cv::Mat colour = ApplyWater(floor, water, altitude, index, frame_seed);
  SensorFrame f;
  f.jpeg = testing::EncodeJpeg(colour, jpeg_quality);
  cv::RNG rng(frame_seed * 31 + index);
  f.altimeter_m = altitude * (1.0 + rng.gaussian(water.altimeter_sigma));
  return f;
}

}  // namespace topomap::eval
