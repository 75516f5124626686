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

// The survey flown `flights` times: the lanes of LawnmowerTrajectory, then
// between two flights a straight transit from the last lane's end back to
// the first lane's start. Consecutive poses stay at most `step_m` apart
// (a turn in place at each corner, as at the lanes' own corners), so the
// odometry never loses the previous frame.
void SurveyTrack(const Eigen::Vector2d& origin, double lane_length_m, int lanes,
                 double step_m, int flights, VehicleTrack* t) {
  constexpr double kLaneSpacingM = 0.8;
  const std::vector<Pose2d> survey = testing::LawnmowerTrajectory(
      origin, lane_length_m, kLaneSpacingM, lanes, step_m);
  // The lanes head 0 or pi and the legs joining them pi/2: a lane begins
  // wherever the heading leaves pi/2.
  std::vector<int> lane_of(survey.size());
  int lane = 0;
  for (size_t i = 0; i < survey.size(); ++i) {
    const bool on_lane = std::abs(std::sin(survey[i].heading)) < 0.5;
    if (on_lane && i > 0 && lane_of[i - 1] < 0) ++lane;
    lane_of[i] = on_lane ? lane : -1;
  }
  const Pose2d end = survey.back();
  const Eigen::Vector2d home = origin - Eigen::Vector2d(end.x, end.y);
  const int transit_steps =
      std::max(1, static_cast<int>(std::lround(home.norm() / step_m)));
  const double transit_heading = std::atan2(home.y(), home.x());
  for (int flight = 0; flight < flights; ++flight) {
    if (flight > 0) {
      // Both ends excluded: the last lane's end is already in the track and
      // the first lane's start begins the next flight.
      for (int k = 1; k < transit_steps; ++k) {
        const Eigen::Vector2d p =
            Eigen::Vector2d(end.x, end.y) + home * (double(k) / transit_steps);
        t->poses.push_back({p.x(), p.y(), WrapAngle(transit_heading)});
        t->pass.push_back(-1);
        t->lane.push_back(-1);
      }
    }
    for (size_t i = 0; i < survey.size(); ++i) {
      t->poses.push_back(survey[i]);
      t->pass.push_back(flight);
      t->lane.push_back(lane_of[i]);
    }
  }
}

// Labels of a loop path: one pass per circle, no lanes.
void LabelLoops(int frames_per_loop, VehicleTrack* t) {
  for (int i = 0; i < t->frames(); ++i) {
    t->pass.push_back(i / frames_per_loop);
    t->lane.push_back(-1);
  }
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
  // Consecutive survey frames must overlap well, also across a corner's
  // quarter turn (the footprint is 1.6 m x 1.2 m).
  if (!(o.step_m > 0.0 && o.step_m <= 0.3) || !(o.lane_length_m > 0.0)) {
    return absl::InvalidArgumentError(
        "step_m must be in (0, 0.3] and lane_length_m > 0");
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
      VehicleTrack t;
      t.id = "auv-1";
      t.poses = testing::LoopTrajectory(centre, r, o.frames_per_loop, o.loops);
      t.altitudes_m = Altitudes(t.frames(), variation, 0.0);
      LabelLoops(o.frames_per_loop, &t);
      s->vehicles_.push_back(std::move(t));
      break;
    }
    case Path::kLawnmower: {
      const double margin = half_diag + 0.2;
      // Four lanes 0.8 m apart: a third of the footprint overlaps.
      const double lane = std::min(o.lane_length_m, side - 2 * margin);
      VehicleTrack t;
      t.id = "auv-1";
      SurveyTrack({margin, margin}, lane, 4, o.step_m, o.loops, &t);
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
        VehicleTrack t;
        t.id = absl::StrCat("auv-", v + 1);
        t.poses = testing::LoopTrajectory(c, r, o.frames_per_loop, o.loops);
        t.altitudes_m = Altitudes(t.frames(), variation, v * 1.7);
        LabelLoops(o.frames_per_loop, &t);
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
